#!/usr/bin/env python3
"""Writes small seed inputs for the fuzz targets into fuzz/corpus/<target>/ (ignored by git):
GeoTIFF crops of the committed fixture in every layout the reader supports, small LAS/LAZ,
PLY and text clouds, maps in CSV and GeoJSON, stem CSVs, an index, hand labels, the presets and small ROS 2 bags.

    python3 scripts/fuzz_seeds.py [CANOPUS_BINARY]   (needs numpy, tifffile, laspy[lazrs]; the binary,
    by default release/ or debug/ of $CARGO_TARGET_DIR or target/, writes the index seed)
"""
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile

import laspy
import numpy as np
import tifffile

ROOT = pathlib.Path(__file__).resolve().parent.parent
CORPUS = ROOT / "fuzz" / "corpus"
FIXTURES = ROOT / "tests" / "fixtures"
GEO_TAGS = (33550, 33922, 34735, 34736, 34737, 42113)


def folder(name):
    d = CORPUS / name
    d.mkdir(parents=True, exist_ok=True)
    return d


def geotiffs():
    d = folder("geotiff")
    with tifffile.TiffFile(FIXTURES / "plot_ortho.tif") as t:
        page = t.pages[0]
        img = page.asarray()
        tags = [(tg.code, tg.dtype, tg.count, tg.value, True) for tg in page.tags.values() if tg.code in GEO_TAGS]
    crop = img[:24, :24]
    for comp in [None, "lzw", "deflate", "packbits"]:
        for tile in [None, (16, 16)]:
            name = f"rgb_{comp or 'raw'}_{'tiled' if tile else 'strip'}.tif"
            tifffile.imwrite(d / name, crop, compression=comp, tile=tile, extratags=tags, photometric="rgb")
    grey = crop[..., 0].astype(np.float32)
    tifffile.imwrite(d / "chm_f32.tif", grey, compression="deflate", extratags=tags)
    tifffile.imwrite(d / "planar.tif", np.moveaxis(crop, -1, 0), planarconfig="separate", extratags=tags)


def clouds():
    d = folder("cloud")
    rng = np.random.default_rng(1)
    xyz = rng.uniform(0, 10, (40, 3))
    for fmt, version in [(0, "1.2"), (1, "1.2"), (3, "1.2"), (6, "1.4")]:
        for ext in ["las", "laz"]:
            h = laspy.LasHeader(point_format=fmt, version=version)
            h.scales, h.offsets = [0.001] * 3, [0.0] * 3
            las = laspy.LasData(h)
            las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
            las.write(d / f"f{fmt}.{ext}")
    (d / "text.xyz").write_text("".join(f"{x:.3f} {y:.3f} {z:.3f}\n" for x, y, z in xyz[:10]))
    ply = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n"
    (d / "a.ply").write_text(ply)


def maps():
    d = folder("maps")
    shutil.copy(FIXTURES / "plot_trees.csv", d / "trees.csv")
    (d / "stems.csv").write_text("x,y,radius_m\n1.0,2.0,0.2\n-3.5,4.0,0.15\n")
    feat = {"type": "Feature", "geometry": {"type": "Point", "coordinates": [-81.99, 29.69]},
            "properties": {"easting": 404207.0, "northing": 3285154.0, "epsg": 32617}}
    (d / "map.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [feat]}))


def index(canopus):
    d = folder("index")
    subprocess.run([canopus, "index", str(FIXTURES / "plot_trees.csv"), "-o", str(d / "plot.idx")], check=True,
                   capture_output=True)


def labels():
    d = folder("labels")
    (d / "mixed.csv").write_text("kind,x,y,radius_m\nstem,404210.125,3285150.500,0.150\ncrown,404215.000,3285160.250,1.500\n"
                                 "background,404220.000,3285170.000,1.000\n")
    (d / "blank_lines.csv").write_text("kind,x,y,radius_m\n\nstem, -1.5e3 ,2,0.2\n\n")
    (d / "header_only.csv").write_text("kind,x,y,radius_m\n")


def bags():
    """Small ROS 2 bags by scripts/make_bag.py: Wild-Places tree clouds of a few frames (when
    ../shared/data is there)."""
    d = folder("bag")
    v04 = ROOT.parent / "shared" / "data" / "WildPlaces" / "V04"
    if not v04.is_dir():
        print("NOTICE: no Wild-Places data; the bag target starts from no seeds")
        return
    for frames in ("0..3", "800..802"):
        out = d / f"v04_{frames.replace('..', '_')}.mcap"
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run([sys.executable, str(ROOT / "scripts" / "make_bag.py"), "wildplaces", str(v04), str(out),
                            "--odometry-csv", str(pathlib.Path(tmp) / "odom.csv"), "--frames", frames],
                           check=True, capture_output=True)


def presets():
    d = folder("presets")
    for p in (ROOT / "presets").glob("*.json"):
        shutil.copy(p, d / p.name)


if __name__ == "__main__":
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR") or ROOT / "target")
    built = [target / d / "canopus" for d in ("release", "debug")]
    canopus = sys.argv[1] if len(sys.argv) > 1 else str(next((b for b in built if b.exists()), built[0]))
    geotiffs()
    clouds()
    maps()
    index(canopus)
    labels()
    presets()
    bags()
    for t in sorted(CORPUS.iterdir()):
        print(t.name, len(list(t.iterdir())), "seeds")
