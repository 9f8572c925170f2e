#!/usr/bin/env python3
"""Maps a region on a Dask cluster: `canopus map` once per tile and pass, then `canopus merge`.

    python deploy/dask/map_region.py --manifest tiles.json --out parts/ --region region.gpkg \
        [--workers 4 | --scheduler tcp://HOST:8786] [--canopus PATH] [--params preset.json]

With --workers N it starts a LocalCluster of N single-threaded workers on this machine; with
--scheduler it uses an existing cluster, whose workers must see the same files and a canopus
binary (--canopus) at the same path. The three passes run one after another, each as one task
per tile (an RGB region needs the region's statistics of the first two passes before the
crowns; a CHM region's first two passes do nothing). A task that fails stops the run with the
tile and canopus's own error message. Each canopus process runs on one thread
(RAYON_NUM_THREADS=1), so the workers are the parallelism. Prints one JSON line with the
wall time of each pass and of the whole run.
"""

import argparse
import json
import os
import subprocess
import sys
import time

from dask.distributed import Client, LocalCluster

PASSES = ("grey", "sums", "crowns")


def run_tile(canopus, manifest, out, index, pass_name, extra):
    """One tile's pass; returns canopus's output, or raises with its error message."""
    cmd = [canopus, "map", "--manifest", manifest, "--index", str(index), "--pass", pass_name, "-o", out, *extra]
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if p.returncode != 0:
        raise RuntimeError(f"tile {index}, pass {pass_name}: {p.stderr.strip()}")
    return p.stdout


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manifest", required=True, help="STAC ItemCollection (.json) or CSV of tiles")
    ap.add_argument("--out", required=True, help="folder of the parts and the passes' statistics")
    ap.add_argument("--region", required=True, help="the merged map (.gpkg, .geojson or .csv); its .idx beside it")
    ap.add_argument("--workers", type=int, default=4, help="LocalCluster workers (default 4)")
    ap.add_argument("--scheduler", help="address of an existing Dask scheduler (instead of a LocalCluster)")
    ap.add_argument("--canopus", default="canopus", help="the canopus binary (default: from PATH)")
    ap.add_argument("--params", help="crown parameters or preset JSON, passed to every tile")
    a = ap.parse_args()
    manifest, out = os.path.abspath(a.manifest), os.path.abspath(a.out)
    extra = ["--params", os.path.abspath(a.params)] if a.params else []

    count = subprocess.run([a.canopus, "map", "--manifest", manifest, "--count", "-o", out],
                           capture_output=True, text=True)
    if count.returncode != 0:
        sys.exit(f"map_region: {count.stderr.strip()}")
    n = int(count.stdout.strip())

    t0 = time.monotonic()
    times = {}
    if a.scheduler:
        client, cluster = Client(a.scheduler), None
    else:
        cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        for pass_name in PASSES:
            t = time.monotonic()
            futures = client.map(run_tile, [a.canopus] * n, [manifest] * n, [out] * n, range(n),
                                 [pass_name] * n, [extra] * n, pure=False)
            try:
                client.gather(futures)
            except RuntimeError as e:
                sys.exit(f"map_region: {e}")
            times[pass_name] = round(time.monotonic() - t, 3)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    t = time.monotonic()
    merge = subprocess.run([a.canopus, "merge", out, "-o", os.path.abspath(a.region), "--manifest", manifest],
                           capture_output=True, text=True)
    if merge.returncode != 0:
        sys.exit(f"map_region: {merge.stderr.strip()}")
    times["merge"] = round(time.monotonic() - t, 3)
    times["total"] = round(time.monotonic() - t0, 3)
    print(json.dumps({"tiles": n, "workers": None if a.scheduler else a.workers, "seconds": times}))


if __name__ == "__main__":
    main()
