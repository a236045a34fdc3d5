#!/usr/bin/env bash
# Time to first frame and to a settled view of one dataset (or COPC file),
# from disk and over HTTP from `pointao serve` on this machine: the same
# view (`render --streamed`: frames drawn as the viewer draws them, never
# waiting for a load), RUNS runs each, the median. Over HTTP twice: with an
# empty range cache (every byte from the server) and with the cache the
# previous run filled.
#
#   tools/remote_bench.sh DATASET [RUNS] [SIZE]
#
# DATASET is a dataset folder or a .copc.laz file; BIN (default
# target/release/pointao) is the binary measured.
set -euo pipefail

dataset=${1:?usage: tools/remote_bench.sh DATASET [RUNS] [SIZE]}
runs=${2:-5}
size=${3:-640x360}
bin=${BIN:-target/release/pointao}
port=${PORT:-8765}

dir=$(cd "$(dirname "$dataset")" && pwd)
name=$(basename "$dataset")
scratch=$(mktemp -d)
"$bin" serve "$dir" --bind "127.0.0.1:$port" >/dev/null &
server=$!
trap 'kill $server; rm -rf "$scratch"' EXIT
sleep 0.5

# One run: prints "first_frame_ms settled_ms bytes_fetched".
run() {
    "$bin" render "$1" --streamed --json --size "$size" -o "$scratch/frame.png" "${@:2}" |
        python3 -c 'import json,sys; v=json.load(sys.stdin); print(v["first_frame_ms"], v["settled_ms"], v.get("remote_bytes_fetched", 0))'
}

median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}'; }

report() {
    local label=$1 file=$2
    printf '| %s | %.0f | %.0f | %.0f |\n' "$label" \
        "$(cut -d' ' -f1 "$file" | median)" "$(cut -d' ' -f2 "$file" | median)" \
        "$(cut -d' ' -f3 "$file" | median)"
}

url="http://127.0.0.1:$port/$name"
for _ in $(seq "$runs"); do
    run "$dataset" >>"$scratch/disk"
    rm -rf "$scratch/cache"
    run "$url" --cache-dir "$scratch/cache" >>"$scratch/http"
    run "$url" --cache-dir "$scratch/cache" >>"$scratch/cached"
done

echo "$name, $size, median of $runs runs ($("$bin" --version))"
echo
echo '| source | first frame (ms) | settled (ms) | bytes fetched |'
echo '|---|---|---|---|'
report "disk" "$scratch/disk"
report "HTTP, empty cache" "$scratch/http"
report "HTTP, cache filled" "$scratch/cached"
