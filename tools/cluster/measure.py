#!/usr/bin/env python3
"""Measures a distributed conversion against the single-machine one (the
evidence table of docs/distributed.md).

    measure.py SCENE.las --work DIR [--subsets 1,4,16] [--pointao PATH] [--local-workers 2] [--no-dask]

For each subset count: plan, the subsets one after another (each with every
core), the merge; then the same through dask_convert.py on a LocalCluster
(one thread a worker). Each merged dataset's export is compared byte for
byte with the single-machine dataset's, and their metadata field by field
(the root page's CRC aside). Prints a Markdown table and writes every report
to DIR/measure.json.
"""

import argparse
import filecmp
import json
import os
import shutil
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import dask_convert  # noqa: E402


def run(cmd):
    t = time.monotonic()
    out = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True).stdout
    return json.loads(out) if out.strip().startswith("{") else {}, time.monotonic() - t


def metadata(ds):
    with open(os.path.join(ds, "metadata.json")) as f:
        m = json.load(f)
    if m.get("hierarchy_pages"):
        m["hierarchy_pages"]["root"]["crc"] = None
    m["settings"]["threads"] = None
    return m


def same(pointao, single, merged, work):
    a, b = os.path.join(work, "single.las"), os.path.join(work, "merged.las")
    if not os.path.exists(a):
        run([pointao, "export", single, "-o", a])
    run([pointao, "export", merged, "--force", "-o", b])
    equal = filecmp.cmp(a, b, shallow=False) and metadata(single) == metadata(merged)
    os.remove(b)
    return equal


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scene")
    p.add_argument("--work", required=True)
    p.add_argument("--subsets", default="1,4,16")
    p.add_argument("--pointao", default="target/release/pointao")
    p.add_argument("--local-workers", type=int, default=2)
    p.add_argument("--no-dask", action="store_true")
    a = p.parse_args()
    pointao = os.path.abspath(a.pointao)
    os.makedirs(a.work, exist_ok=True)
    single = os.path.join(a.work, "single")
    shutil.rmtree(single, ignore_errors=True)
    conv, single_wall = run([pointao, "convert", "--json", a.scene, "-o", single])
    results = {"single": conv, "single_wall": single_wall, "runs": []}
    rows = [f"| single-machine `convert` | 1 | {single_wall:.1f} | {conv['seconds']:.1f} | "
            f"{conv['peak_rss_bytes'] / 2**20:.0f} | – | – | reference |"]
    for n in [int(x) for x in a.subsets.split(",")]:
        plan = os.path.join(a.work, f"plan-{n}.json")
        planned, plan_wall = run([pointao, "plan", "--json", "--force", a.scene, "-o", plan, "--subsets", str(n)])
        subsets = []
        t = time.monotonic()
        for i in range(n):
            part = os.path.join(a.work, f"part-{n}-{i}")
            shutil.rmtree(part, ignore_errors=True)
            r, _ = run([pointao, "convert", "--json", "--plan", plan, "--subset", str(i), "-o", part])
            subsets.append(r)
        subsets_wall = time.monotonic() - t
        merged_ds = os.path.join(a.work, f"merged-{n}")
        shutil.rmtree(merged_ds, ignore_errors=True)
        parts = [os.path.join(a.work, f"part-{n}-{i}") for i in range(n)]
        merged, merge_wall = run([pointao, "merge", "--json", "--plan", plan, "-o", merged_ds, *parts])
        equal = same(pointao, single, merged_ds, a.work)
        for part in parts:
            shutil.rmtree(part)
        shutil.rmtree(merged_ds)
        secs = [s["seconds"] for s in subsets]
        rss = max(s["peak_rss_bytes"] for s in subsets) / 2**20
        total = plan_wall + subsets_wall + merge_wall
        rows.append(
            f"| sequential | {n} | {total:.1f} | plan {plan_wall:.1f}, subsets {min(secs):.1f}–{max(secs):.1f} "
            f"(sum {sum(secs):.1f}), merge {merge_wall:.1f} | {rss:.0f} | {merged['seconds']:.2f} | "
            f"{merged['bytes_read'] / 2**20:.1f} | {'equal' if equal else 'DIFFERENT'} |"
        )
        run_report = {"subsets": n, "mode": "sequential", "plan": planned, "plan_wall": plan_wall,
                      "subset_reports": subsets, "subsets_wall": subsets_wall, "merge": merged,
                      "merge_wall": merge_wall, "equal": equal}
        results["runs"].append(run_report)
        if a.no_dask:
            continue
        out = os.path.join(a.work, f"dask-{n}")
        shutil.rmtree(out, ignore_errors=True)
        argv = [a.scene, "-o", out, "--subsets", str(n), "--local-workers", str(a.local_workers),
                "--pointao", pointao, "--threads", "1"]
        r = dask_convert.convert(dask_convert.parse_args(argv))
        equal = same(pointao, single, out, a.work)
        shutil.rmtree(out)
        secs = [s["seconds"] for s in r["subset_reports"]]
        rss = max(s["peak_rss_bytes"] for s in r["subset_reports"]) / 2**20
        rows.append(
            f"| Dask LocalCluster, {a.local_workers} workers × 1 thread | {n} | {r['seconds']:.1f} | "
            f"plan {r['plan_seconds']:.1f}, subsets {min(secs):.1f}–{max(secs):.1f} (all {r['subsets_seconds']:.1f}), "
            f"merge {r['merge_seconds']:.1f} | {rss:.0f} | {r['merge']['seconds']:.2f} | "
            f"{r['merge']['bytes_read'] / 2**20:.1f} | {'equal' if equal else 'DIFFERENT'} |"
        )
        results["runs"].append({"subsets": n, "mode": "dask", "report": r, "equal": equal})
    with open(os.path.join(a.work, "measure.json"), "w") as f:
        json.dump(results, f, indent=2)
    print("| run | subsets | wall s | phases s | peak RSS MiB (largest subset) | merge s | merge read MiB | vs single |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
