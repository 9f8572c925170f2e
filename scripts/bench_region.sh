#!/usr/bin/env bash
# Benchmark of deploy/dask/map_region.py: a generated orthophoto (`canopus synth`, SIZE_M wide)
# cut into SIDE x SIDE GeoTIFF tiles with GDAL, mapped on a Dask LocalCluster of 1, 2 and 4
# workers, against one `canopus crowns` over the mosaic (the whole image on every core).
# Prints the wall time of each and the trees found.
#
#   scripts/bench_region.sh [SIZE_M=800] [SIDE=8]      (needs gdal_translate and dask's distributed)
set -euo pipefail
size=${1:-800}; side=${2:-8}
root=$(cd "$(dirname "$0")/.." && pwd)
canopus=${CANOPUS:-$root/target/release/canopus}
python=${PYTHON:-python3}
d=$(mktemp -d)
trap 'rm -rf "$d"' EXIT
"$canopus" synth --no-scans --size-m "$size" --seed 7 -o "$d/world" >/dev/null
ortho=$d/world/ortho.tif
read -r w h < <(gdalinfo "$ortho" | awk -F'[ ,]+' '/^Size is/ {print $3, $4}')
tw=$(( (w + side - 1) / side )); th=$(( (h + side - 1) / side ))
mkdir -p "$d/tiles"
echo "path,id" > "$d/tiles.csv"
for ((ty = 0; ty < side; ty++)); do
  for ((tx = 0; tx < side; tx++)); do
    x0=$((tx * tw)); y0=$((ty * th))
    cw=$(( x0 + tw > w ? w - x0 : tw )); ch=$(( y0 + th > h ? h - y0 : th ))
    gdal_translate -q -srcwin "$x0" "$y0" "$cw" "$ch" "$ortho" "$d/tiles/r${ty}c${tx}.tif"
    echo "$d/tiles/r${ty}c${tx}.tif,r${ty}c${tx}" >> "$d/tiles.csv"
  done
done
echo "region: ${w} x ${h} px ($size m), $((side * side)) tiles of ${tw} x ${th} px, $(nproc) cores"
t0=$(date +%s.%N)
"$canopus" crowns "$ortho" -o "$d/whole.csv" >/dev/null 2>&1
t1=$(date +%s.%N)
printf '| run | wall s | trees |\n|---|---|---|\n'
printf '| canopus crowns over the mosaic | %.2f | %d |\n' "$(echo "$t1 - $t0" | bc)" "$(tail -n +2 "$d/whole.csv" | wc -l)"
for workers in 1 2 4; do
  rm -rf "$d/parts"
  json=$("$python" "$root/deploy/dask/map_region.py" --manifest "$d/tiles.csv" --out "$d/parts" \
    --region "$d/region.csv" --workers "$workers" --canopus "$canopus" | tail -1)
  total=$("$python" -c 'import json, sys; print(json.loads(sys.argv[1])["seconds"]["total"])' "$json")
  printf '| dask, %d worker(s) | %.2f | %d |\n' "$workers" "$total" "$(tail -n +2 "$d/region.csv" | wc -l)"
done
