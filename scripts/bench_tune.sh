#!/usr/bin/env bash
# The crown tuner on real imagery (BENCHMARKS.md, "Crowns fitted to labels"):
#   1. OSBS_029: `canopus tune crowns` on its 61 boxes, budget 200: wall time, the start's and
#      the winner's F1 on both folds.
#   2. Kootenay (ForestTools): truth = the CHM's treetops by ForestTools' documented variable
#      window (scripts/chm_treetops.py, numpy only); the tuner sees the west half's only; the
#      defaults and the fitted preset are scored on the east half, for the orthophoto, with the
#      CHM pipeline's own score beside them.
# Usage: scripts/bench_tune.sh [CANOPUS] [PYTHON]  (a python with numpy, tifffile, imagecodecs)
set -euo pipefail
CANOPUS=${1:-target/release/canopus}
PY=${2:-python3}
DATA=${CANOPUS_DATA:-../shared/data}
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT

echo "== OSBS_029, budget 200"
t0=$(date +%s.%N)
"$CANOPUS" tune crowns "$DATA/DeepForest/OSBS_029.tif" --labels "$DATA/DeepForest/OSBS_029.csv" -o "$OUT/osbs.json" | tail -5
echo "wall $(echo "$(date +%s.%N) - $t0" | bc) s"

echo "== Kootenay: CHM treetops as truth, west half to tune, east half to score"
"$PY" scripts/chm_treetops.py "$DATA/ForestTools/kootenayCHM.tif" "$OUT/tops.csv"
# The image spans easting 439689 .. 439832.5: the midline at 439760.75.
MID=439760.75
awk -F, -v m=$MID 'NR==1 || $1 < m' "$OUT/tops.csv" > "$OUT/west.csv"
awk -F, -v m=$MID 'NR==1 || $1 >= m' "$OUT/tops.csv" > "$OUT/east.csv"
echo "treetops: $(($(wc -l < "$OUT/west.csv") - 1)) west, $(($(wc -l < "$OUT/east.csv") - 1)) east"
east_f1() { # MAP.csv -> F1 on the east half
  awk -F, -v m=$MID 'NR==1 || $1 >= m' "$1" > "$1.east"
  "$CANOPUS" eval crowns --pred "$1.east" --truth "$OUT/east.csv" --max-dist 1.5
}
ORTHO="$DATA/ForestTools/kootenayOrtho.tif"
"$CANOPUS" tune crowns "$ORTHO" --labels "$OUT/west.csv" -o "$OUT/koot.json" | tail -5
"$CANOPUS" crowns "$ORTHO" -o "$OUT/rgb_default.csv" > /dev/null
"$CANOPUS" crowns "$ORTHO" --params "$OUT/koot.json" -o "$OUT/rgb_tuned.csv" > /dev/null
"$CANOPUS" crowns "$DATA/ForestTools/kootenayCHM.tif" --source chm -o "$OUT/chm_default.csv" > /dev/null
echo "RGB defaults, east half:  $(east_f1 "$OUT/rgb_default.csv")"
echo "RGB fitted, east half:    $(east_f1 "$OUT/rgb_tuned.csv")"
echo "CHM defaults, east half:  $(east_f1 "$OUT/chm_default.csv")"
