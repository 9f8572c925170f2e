#!/usr/bin/env python3
"""Writes the tiny committed fixtures of tests/fixtures with independent writers (tifffile,
laspy with lazrs), so the readers and the whole chain run in every test build, with or
without ../shared/data:

- plot_trees.csv: the plot's eight trees (easting, northing, crown radius, stem radius), UTM
  17N (EPSG:32617), the truth both fixtures are drawn from;
- plot_ortho.tif: a 0.2 m RGB orthophoto of the plot (Deflate, tiled, GeoKeys with
  EPSG:32617): sunlit domed crowns on brown ground;
- plot_tls.laz: a ground scan of the plot (LAS 1.4, point format 6, EPSG:32617 in a WKT
  VLR): a gently sloping ground and the eight stems from 0 to 4 m, in the map's frame.

    python3 scripts/make_fixtures.py tests/fixtures

The output is deterministic (seeded); run it again only to change the fixtures.
"""
import sys
from pathlib import Path

import laspy
import numpy as np
import tifffile

EPSG = 32617
WEST, NORTH = 404200.0, 3285160.0  # the plot's north-west corner
SIZE_M = 40.0
GSD_M = 0.2
# (east of WEST, south of NORTH, crown radius, stem radius), metres
TREES = [
    (7.0, 6.0, 2.6, 0.18), (18.5, 5.0, 3.0, 0.22), (31.0, 8.5, 2.4, 0.16),
    (10.0, 18.0, 2.8, 0.20), (24.0, 16.5, 2.5, 0.25), (34.0, 22.0, 2.2, 0.15),
    (6.5, 31.0, 3.1, 0.24), (21.0, 32.5, 2.7, 0.19),
]


def write_truth(out: Path) -> None:
    rows = ["easting,northing,crown_radius_m,stem_radius_m,epsg"]
    for dx, dy, rc, rs in TREES:
        rows.append(f"{WEST + dx:.3f},{NORTH - dy:.3f},{rc},{rs},{EPSG}")
    (out / "plot_trees.csv").write_text("\n".join(rows) + "\n")


def write_ortho(out: Path, rng: np.random.Generator) -> None:
    n = int(SIZE_M / GSD_M)
    y, x = (np.mgrid[0:n, 0:n] + 0.5) * GSD_M
    rgb = np.empty((n, n, 3))
    rgb[:] = (120.0, 100.0, 72.0)
    for dx, dy, rc, _ in TREES:
        d = np.hypot(x - dx, y - dy) / rc
        dome = np.clip(1.0 - d * d, 0.0, None)
        inside = d < 1.0
        shade = 0.55 + 0.45 * np.sqrt(dome)
        rgb[inside] = np.stack([45 * shade, 150 * shade, 40 * shade], axis=-1)[inside]
    rgb += rng.normal(0.0, 3.0, rgb.shape)
    img = np.clip(rgb, 0, 255).astype(np.uint8)
    keys = [1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, EPSG]
    tags = [
        (33550, "d", 3, (GSD_M, GSD_M, 0.0), False),
        (33922, "d", 6, (0, 0, 0, WEST, NORTH, 0), False),
        (34735, "H", len(keys), keys, False),
    ]
    tifffile.imwrite(out / "plot_ortho.tif", img, photometric="rgb", tile=(64, 64),
                     compression="zlib", extratags=tags)


def write_scan(out: Path, rng: np.random.Generator) -> None:
    g = np.arange(0.25, SIZE_M, 0.5)
    gx, gy = np.meshgrid(g, g)
    gx, gy = gx.ravel(), gy.ravel()
    ground = lambda px, py: 0.02 * px + 0.01 * py
    pts = [np.stack([gx, gy, ground(gx, gy) + rng.normal(0, 0.02, gx.size)], axis=1)]
    cls = [np.full(gx.size, 2, np.uint8)]
    for dx, dy, _, rs in TREES:
        # The scanner sees the half of the stem facing the plot's centre.
        facing = np.arctan2(SIZE_M / 2 - dy, SIZE_M / 2 - dx)
        a = facing + np.linspace(-1.4, 1.4, 36)
        h = np.arange(0.0, 4.0, 0.05)
        aa, hh = np.meshgrid(a, h)
        aa, hh = aa.ravel(), hh.ravel()
        r = rs + rng.normal(0, 0.004, aa.size)
        sx, sy = dx + r * np.cos(aa), dy + r * np.sin(aa)
        pts.append(np.stack([sx, sy, ground(dx, dy) + hh], axis=1))
        cls.append(np.ones(aa.size, np.uint8))
    p = np.concatenate(pts)
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = [0.001, 0.001, 0.001]
    header.offsets = [WEST, NORTH - SIZE_M, 0.0]
    _add_wkt(header)
    las = laspy.LasData(header)
    las.x, las.y, las.z = WEST + p[:, 0], NORTH - p[:, 1], 100.0 + p[:, 2]
    las.classification = np.concatenate(cls)
    las.write(out / "plot_tls.laz")


WKT_32617 = (
    'PROJCS["WGS 84 / UTM zone 17N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,'
    '298.257223563]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],'
    'PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],'
    'PARAMETER["central_meridian",-81],PARAMETER["scale_factor",0.9996],'
    'PARAMETER["false_easting",500000],PARAMETER["false_northing",0],UNIT["metre",1],'
    'AUTHORITY["EPSG","32617"]]'
)


def _add_wkt(header: laspy.LasHeader) -> None:
    header.vlrs.append(laspy.VLR("LASF_Projection", 2112, "OGC WKT", WKT_32617.encode() + b"\0"))
    header.global_encoding.wkt = True


def main() -> None:
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "tests/fixtures")
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(7)
    write_truth(out)
    write_ortho(out, rng)
    write_scan(out, rng)


if __name__ == "__main__":
    main()
