#!/usr/bin/env python3
"""The top of every segmented tree of a LAS/LAZ cloud: for each value > 0 of a per-point tree-id
attribute (an extra-bytes dimension such as lidR's `treeID`), the highest point's easting,
northing and height. A truth for crowns that canopus did not make.

Usage: las_tree_tops.py CLOUD.laz OUT.csv [--id treeID]   (needs laspy with lazrs)
"""
import argparse
import os
import sys

import laspy
import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cloud")
    ap.add_argument("out")
    ap.add_argument("--id", default="treeID", help="the per-point tree id dimension")
    a = ap.parse_args()
    las = laspy.read(a.cloud)
    names = list(las.point_format.dimension_names)
    if a.id not in names:
        sys.exit(f"{a.cloud}: no dimension '{a.id}' (it has {', '.join(names)})")
    tid = np.asarray(las[a.id], dtype=float)
    x, y, z = np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)
    ids = np.unique(tid[np.isfinite(tid) & (tid > 0)])
    rows = []
    for t in ids:
        m = np.flatnonzero(tid == t)
        k = m[np.argmax(z[m])]
        rows.append((x[k], y[k], z[k]))
    tmp = a.out + ".tmp"
    np.savetxt(tmp, np.array(rows).reshape(-1, 3), delimiter=",", header="easting,northing,height_m",
               comments="", fmt="%.3f")
    os.replace(tmp, a.out)
    print(f"{a.out}: {len(rows)} tree tops from '{a.id}'", file=sys.stderr)


if __name__ == "__main__":
    main()
