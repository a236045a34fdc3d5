#!/usr/bin/env python3
"""Checks a COPC file with an independent reader (laspy's CopcReader, lazrs).

    pip install laspy lazrs
    python3 tools/check_copc.py OUT.copc.laz [--points N]

Opens the file as COPC, queries every node, and checks that the points it
gets match the header's count (and N, if given) and lie inside the header's
bounds, that the first VLR is the COPC info VLR, and that the header bounds
are the points' own. Prints one line; exits 1 on a mismatch. A developer
tool: the test suite does not depend on Python.
"""
import argparse
import sys

import laspy
import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path")
    ap.add_argument("--points", type=int, help="expected point count")
    a = ap.parse_args()
    problems = []
    with laspy.CopcReader.open(a.path) as r:
        h = r.header
        first = h.vlrs[0]
        if (first.user_id, first.record_id) != ("copc", 1):
            problems.append(f"first VLR is {first.user_id}/{first.record_id}, not copc/1")
        pts = r.query()
        n = len(pts)
        if n != h.point_count:
            problems.append(f"query gave {n} points, header says {h.point_count}")
        if a.points is not None and n != a.points:
            problems.append(f"{n} points, expected {a.points}")
        if n:
            xyz = np.stack([pts.x, pts.y, pts.z], axis=1)
            lo, hi = xyz.min(axis=0), xyz.max(axis=0)
            tol = np.asarray(h.scales) / 2
            if np.any(np.abs(lo - h.mins) > tol) or np.any(np.abs(hi - h.maxs) > tol):
                problems.append(f"points span {lo}..{hi}, header bounds {h.mins}..{h.maxs}")
        print(
            f"{a.path}: COPC, LAS {h.version}, point format {h.point_format.id}, {n} points, "
            f"bounds {[float(v) for v in h.mins]}..{[float(v) for v in h.maxs]}: " + ("; ".join(problems) if problems else "ok")
        )
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
