#!/usr/bin/env bash
# Potree's frame against pointao's at the same view and budget, in turn, on
# one machine: docs/benchmarks.md's "Against Potree's frame" table.
#
# Each round runs Potree 2 (../shared/peers/potree-web: potree-core in
# headless Chromium, WebGL through ANGLE on Mesa llvmpipe, EDL on) on the
# PotreeConverter output, takes the camera it framed, then times pointao's
# settled frame at that camera (`bench render --shading edl`, 1280x720) with
# compute splats and quads, on Vulkan (lavapipe) and on GL (llvmpipe, the
# rasterizer Potree's WebGL runs on). Each figure is a median of its
# process's frames; the rounds alternate the four so that a busy spell on a
# shared machine falls on all of them.
#
# usage: tools/potree_frame_vs.sh POTREE_OCTREE POINTAO_DATASET [ROUNDS] [BUDGET]
#   PW (default ./pw) is the peer's set-up folder (pw/web, pw/driver: see the
#   peer's README); POINTAO defaults to target/release/pointao.
set -euo pipefail
potree_octree=$(realpath "$1")
dataset=$2
rounds=${3:-3}
budget=${4:-1000000}
pw=$(realpath "${PW:-pw}")
pointao=${POINTAO:-target/release/pointao}
work=$(mktemp -d)
port=8765

(cd "$pw/web" && WEB_ROOT=. python3 serve.py $port "$potree_octree" > "$work/serve.log" 2>&1) &
server=$!
trap 'kill $server 2>/dev/null || true' EXIT
sleep 1

# pointao's settled figures of one run: frame ms, CPU ms a frame, points, holes.
settled() {
    python3 -c '
import json, sys
d = json.load(sys.stdin)
for p in d["paths"]:
    s = p["settled"]
    print("%-8s %-7s frame %7.1f ms  cpu %7.1f ms  points %8d  holes %.2f %%" % (
        sys.argv[1], p["splat"], p["settled_median_frame_ms"], s["cpu_ms"], p["settled_points_drawn"], 100 * s["holes"]))
' "$1"
}

for round in $(seq 1 "$rounds"); do
    echo "== round $round ($(uptime | sed 's/.*load/load/'))"
    out="$work/potree$round"
    (cd "$pw/driver" && node bench.mjs --gl llvmpipe --budgets "$budget" --views overview --edl 1 --frames 20 \
        --port $port --out "$out" > "$out.log" 2>&1)
    python3 - "$out" "$work/path.json" <<'EOF'
import glob, json, sys
out, path = sys.argv[1], sys.argv[2]
row = json.loads(open(out + "/summary.jsonl").read().splitlines()[-1])
print("potree   webgl   frame %7.1f ms  (p95 %.1f)   points %8d" % (row["int_med"], row["int_p95"], row["pts"]))
cam = json.load(open(glob.glob(out + "/*.json")[0]))["camera"]
key = {"eye": cam["position"], "target": cam["target"]}
json.dump({"fov": cam["fov"], "keyframes": [key, key]}, open(path, "w"))
EOF
    for backend in vulkan gl; do
        WGPU_BACKEND=$backend "$pointao" bench render "$dataset" --path "$work/path.json" --frames 2 \
            --point-budget "$budget" --size 1280x720 --shading edl --splats compute,quad --json 2>/dev/null |
            settled "$backend"
    done
done
echo "camera: $(cat "$work/path.json")"
