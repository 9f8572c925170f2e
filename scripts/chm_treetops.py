#!/usr/bin/env python3
"""Treetops of a canopy height model by a variable-window local-maximum filter, as the
ForestTools R package documents its `vwf` (a cell is a treetop when it is the highest within a
circle of radius `a * height + b` metres and at least `min_height` tall; its example uses
a = 0.06, b = 0.5, min_height = 2). An independent truth for crowns on a CHM's grid: numpy
only, none of canopus's code.

    chm_treetops.py CHM.tif OUT.csv [--a 0.06] [--b 0.5] [--min-height 2]

OUT.csv: easting,northing,height_m (pixel centres, the GeoTIFF's own CRS).
"""
import argparse
import csv

import numpy as np
import tifffile


def georef(tif):
    page = tif.pages[0]
    sx, sy, _ = page.tags["ModelPixelScaleTag"].value
    _, _, _, x0, y0, _ = page.tags["ModelTiepointTag"].value[:6]
    return x0, y0, sx, sy


def treetops(h, px, a, b, min_height):
    rows, cols = h.shape
    tall = np.where(np.isfinite(h) & (h >= min_height), h, -np.inf)
    out = []
    taken = np.zeros(h.shape, bool)
    for r, c in zip(*np.nonzero(np.isfinite(tall) & (tall > -np.inf))):
        v = tall[r, c]
        rad = (a * v + b) / px
        k = int(np.floor(rad))
        r0, r1, c0, c1 = max(0, r - k), min(rows, r + k + 1), max(0, c - k), min(cols, c + k + 1)
        yy, xx = np.mgrid[r0:r1, c0:c1]
        disc = (yy - r) ** 2 + (xx - c) ** 2 <= rad * rad
        win = tall[r0:r1, c0:c1][disc]
        if v < win.max():
            continue
        # A plateau of equal heights gives one top: the first cell met.
        if taken[r0:r1, c0:c1][disc & (tall[r0:r1, c0:c1] == v)].any():
            continue
        taken[r, c] = True
        out.append((r, c, float(v)))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("chm")
    ap.add_argument("out")
    ap.add_argument("--a", type=float, default=0.06)
    ap.add_argument("--b", type=float, default=0.5)
    ap.add_argument("--min-height", type=float, default=2.0)
    args = ap.parse_args()
    with tifffile.TiffFile(args.chm) as tif:
        h = tif.asarray().astype(np.float64)
        x0, y0, sx, sy = georef(tif)
    h[h < -1e30] = np.nan
    tops = treetops(h, sx, args.a, args.b, args.min_height)
    with open(args.out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["easting", "northing", "height_m"])
        for r, c, v in tops:
            w.writerow([f"{x0 + (c + 0.5) * sx:.3f}", f"{y0 - (r + 0.5) * sy:.3f}", f"{v:.2f}"])
    print(f"{len(tops)} treetops >= {args.min_height} m written to {args.out}")


if __name__ == "__main__":
    main()
