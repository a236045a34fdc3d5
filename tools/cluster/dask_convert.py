#!/usr/bin/env python3
"""Distributed `pointao` conversion on a Dask cluster.

Plans the conversion here (`pointao plan`), runs one Dask task a subset
(`pointao convert --plan --subset`, the binary on a worker), lets Dask retry
a failed task or one whose worker died, merges the parts here (`pointao
merge`), and prints one summary line (with --json, the whole report).

    dask_convert.py INPUT... -o OUT --subsets N [--local-workers K | --scheduler tcp://HOST:PORT]
                    [--pointao PATH] [--work DIR] [--retries R] [--threads T] [convert options]

The inputs, the work folder (plan and parts) and OUT must be at the same
paths on this machine and every worker (shared storage), or URLs of object
storage (s3://bucket/…, gs://…, az://…; inputs also https://…), which every
machine reaches with the same credentials (AWS_*, GOOGLE_*, AZURE_*). Options this script
does not know (--memory-limit, --sampling, --max-leaf-points, ...) go to
`pointao plan`, which fixes them for every subset. Needs only the standard
library and `dask[distributed]`; see docs/distributed.md.
"""

import argparse
import json
import os
import subprocess
import sys
import time


def parse_args(argv):
    p = argparse.ArgumentParser(
        description="Convert LAS/LAZ tiles into a pointao dataset on a Dask cluster, one task a subset.",
        epilog="Other options (--memory-limit, --sampling, --max-leaf-points, ...) are passed to `pointao plan`.",
    )
    p.add_argument("inputs", nargs="+", help="LAS/LAZ files or folders, at the same path on every worker")
    p.add_argument("-o", "--output", required=True, help="the dataset folder to write")
    p.add_argument("--subsets", type=int, required=True, help="subsets the conversion is split into (one task each)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://HOST:PORT)")
    where.add_argument(
        "--local-workers", type=int, default=None, help="start a LocalCluster of K worker processes here (default 2)"
    )
    p.add_argument("--pointao", default=os.environ.get("POINTAO", "pointao"), help="the pointao binary on every machine")
    p.add_argument("--work", help="folder for the plan and the parts (default: OUTPUT.work beside the output)")
    p.add_argument("--retries", type=int, default=2, help="times Dask reruns a failed subset task (default 2)")
    p.add_argument("--threads", type=int, help="threads each subset uses (default: the worker's cores)")
    p.add_argument("--force", action="store_true", help="replace an existing output dataset")
    p.add_argument("--keep-parts", action="store_true", help="keep the plan and parts after the merge")
    p.add_argument(
        "--count-tasks",
        type=int,
        default=1,
        help="split the plan's count pass into M tasks by input file (default 1: the plan counts alone)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    args, settings = p.parse_known_args(argv)
    if args.subsets < 1:
        p.error("--subsets must be at least 1")
    if any(not s.startswith("-") for s in settings[:1]):
        p.error(f"unexpected argument {settings[0]!r}")
    args.settings = settings
    # Absolute paths: the workers run elsewhere, from other working folders. URLs stay as they are.
    args.inputs = [located(i) for i in args.inputs]
    args.output = located(args.output)
    args.work = located(args.work or args.output.rstrip("/") + ".work")
    if args.scheduler is None and args.local_workers is None:
        args.local_workers = 2
    return args


def is_url(path):
    """Whether `path` is a URL (s3://bucket/key, https://host/a.las) rather than a path."""
    scheme, sep, _ = path.partition("://")
    return bool(sep) and scheme.isalnum()


def located(path):
    """A path made absolute, or a URL as it is."""
    return path if is_url(path) else os.path.abspath(path)


def inside(folder, name):
    """`name` inside the folder `folder`, a path or a URL."""
    return folder.rstrip("/") + "/" + name if is_url(folder) else os.path.join(folder, name)


def part_path(work, index):
    return inside(work, f"part-{index:05d}")


def subset_command(pointao, plan, index, work, threads=None):
    """The command a task runs: subset `index` of the plan into its part (--force: a part of an older plan goes)."""
    cmd = [pointao, "convert", "--json", "--force", "--plan", plan, "--subset", str(index)]
    if threads:
        cmd += ["--threads", str(threads)]
    return cmd + ["-o", part_path(work, index)]


def run_pointao(cmd):
    """Runs pointao; its JSON report, or an error carrying its one-line message."""
    started = time.monotonic()
    done = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if done.returncode != 0:
        line = done.stderr.strip().splitlines()[-1:] or [f"exit status {done.returncode}"]
        raise RuntimeError(f"{' '.join(cmd[:2])} failed: {line[0]}")
    report = json.loads(done.stdout)
    report["task_seconds"] = time.monotonic() - started
    return report


def run_subset(cmd):
    """The Dask task: one subset on whichever worker runs it, and where it ran."""
    import socket

    report = run_pointao(cmd)
    report["host"] = socket.gethostname()
    return report


def connect(args):
    from dask.distributed import Client, LocalCluster

    if args.scheduler:
        return Client(args.scheduler), None
    # One thread a worker process: each task is one pointao process using the cores itself.
    cluster = LocalCluster(n_workers=args.local_workers, threads_per_worker=1, processes=True, dashboard_address=":0")
    return Client(cluster), cluster


def convert(args):
    """Plan, subsets on the cluster, merge: the report."""
    from dask.distributed import as_completed

    started = time.monotonic()
    if not is_url(args.work):
        os.makedirs(args.work, exist_ok=True)
    plan = inside(args.work, "plan.json")
    # --force: a plan with the same inputs and settings is the same bytes, so complete parts of it are kept.
    plan_cmd = [args.pointao, "plan", "--json", "--force", *args.inputs, "-o", plan, "--subsets", str(args.subsets)]
    client, cluster = connect(args)
    try:
        counted = None
        if args.count_tasks > 1:
            # The count pass split by input file: a task a share, then the plan made from the shares' counts.
            t = time.monotonic()
            m = args.count_tasks
            files = [inside(args.work, f"counts-{k:05d}.json") for k in range(m)]
            share = [args.pointao, "plan", "--json", "--force", *args.inputs]
            futures = [
                client.submit(run_subset, share + ["--count-share", f"{k}/{m}", "-o", f] + args.settings,
                              key=f"pointao-count-{k}-{m}-{time.time_ns()}", retries=args.retries)
                for k, f in enumerate(files)
            ]
            counted = {"reports": client.gather(futures), "seconds": time.monotonic() - t}
            plan_cmd += ["--counts", *files]
        planned = run_pointao(plan_cmd + args.settings)
        if counted:
            planned["count_tasks"] = counted
        if __name__ != "__main__":
            # Workers elsewhere need not have this file: ship the task function by value.
            import cloudpickle

            cloudpickle.register_pickle_by_value(sys.modules[__name__])
        print(f"dask dashboard: {client.dashboard_link}", file=sys.stderr)
        t = time.monotonic()
        cmds = [subset_command(args.pointao, plan, i, args.work, args.threads) for i in range(args.subsets)]
        futures = [
            client.submit(run_subset, cmd, key=f"pointao-subset-{i}-{planned['plan_hash']}", retries=args.retries)
            for i, cmd in enumerate(cmds)
        ]
        subsets = [None] * args.subsets
        for done, future in enumerate(as_completed(futures), 1):
            report = future.result()
            subsets[report["subset"]["index"]] = report
            print(f"\rsubsets done: {done}/{args.subsets}", end="", file=sys.stderr, flush=True)
        print(file=sys.stderr)
        subsets_seconds = time.monotonic() - t
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    merge_cmd = [args.pointao, "merge", "--json", "--plan", plan, "-o", args.output]
    merge_cmd += [part_path(args.work, i) for i in range(args.subsets)]
    if args.force:
        merge_cmd.append("--force")
    if not args.keep_parts:
        # The merge removes each part it merged once the dataset is complete (only a part's own files).
        merge_cmd.append("--remove-parts")
    merged = run_pointao(merge_cmd)
    if not args.keep_parts and not is_url(args.work):
        import shutil

        shutil.rmtree(args.work)
    report = {
        "output": args.output,
        "subsets": args.subsets,
        "points": merged["points"],
        "seconds": time.monotonic() - started,
        "plan_seconds": planned["task_seconds"] + planned.get("count_tasks", {}).get("seconds", 0),
        "subsets_seconds": subsets_seconds,
        "merge_seconds": merged["task_seconds"],
        "plan": planned,
        "subset_reports": subsets,
        "merge": merged,
    }
    return report


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    report = convert(args)
    subsets, planned, merged = report["subset_reports"], report["plan"], report["merge"]
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        slowest = max(s["seconds"] for s in subsets)
        peak = max(s["peak_rss_bytes"] or 0 for s in subsets) / 2**20
        kept = sum(1 for s in subsets if s["kept"])
        print(
            f"converted {merged['points']:,} points in {args.subsets} subsets in {report['seconds']:.1f} s "
            f"(plan {planned['task_seconds']:.1f} s, subsets {report['subsets_seconds']:.1f} s, slowest {slowest:.1f} s, "
            f"peak RSS {peak:.0f} MiB, {kept} kept; merge {merged['task_seconds']:.1f} s, "
            f"{merged['bytes_read'] / 2**20:.1f} MiB read): {args.output}"
        )
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (RuntimeError, OSError) as e:
        print(f"dask_convert: {e}", file=sys.stderr)
        sys.exit(1)
