#!/usr/bin/env bash
# The crown tuner on real imagery (BENCHMARKS.md, "Crowns fitted to labels"):
#   1. OSBS_029: `canopus tune crowns` on its 61 boxes, budget 200: wall time, the start's and
#      the winner's F1 on both folds.
#   2. Kootenay (ForestTools): truth = the CHM's treetops by ForestTools' documented variable
#      window (scripts/chm_treetops.py, numpy only); the tuner sees the west half's only; the
#      defaults and the fitted preset are scored on the east half, for the orthophoto, with the
#      CHM pipeline's own score beside them; then at budget 80 without and with the CHM's
#      height as a feature of the canopy classifier (`--height`).
#   3. The CHM pipeline tuned on the same west half (`--source chm`), scored on the east half,
#      with the tuner's local-maximum baseline on its own held-out fold.
#   4. MixedConifer.laz (lidR): its CHM by `canopus chm`, truth = the top of each of lidR's
#      segmented trees (scripts/las_tree_tops.py, laspy); the CHM pipeline tuned on the west
#      half's trees, scored on the east half's.
# Usage: scripts/bench_tune.sh [CANOPUS] [PYTHON]  (a python with numpy, tifffile, imagecodecs, laspy)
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
# The orthophoto with its CHM beside it: the classifier also reads the height (budget 80).
for with in colour height; do
  h=()
  [ "$with" = height ] && h=(--height "$DATA/ForestTools/kootenayCHM.tif")
  "$CANOPUS" tune crowns "$ORTHO" "${h[@]}" --budget 80 --labels "$OUT/west.csv" -o "$OUT/koot80.json" > /dev/null
  "$CANOPUS" crowns "$ORTHO" "${h[@]}" --params "$OUT/koot80.json" -o "$OUT/rgb80.csv" > /dev/null
  echo "RGB fitted, budget 80, $with: $(east_f1 "$OUT/rgb80.csv")"
done
"$CANOPUS" tune crowns "$DATA/ForestTools/kootenayCHM.tif" --source chm --labels "$OUT/west.csv" -o "$OUT/kchm.json" | tail -6
"$CANOPUS" crowns "$DATA/ForestTools/kootenayCHM.tif" --params "$OUT/kchm.json" -o "$OUT/chm_tuned.csv" > /dev/null
echo "CHM fitted, east half:    $(east_f1 "$OUT/chm_tuned.csv")"

echo "== MixedConifer (lidR): its 206 segmented trees as truth, west half to tune, east half to score"
"$CANOPUS" chm "$DATA/lidR/MixedConifer.laz" -o "$OUT/mc.tif"
"$PY" scripts/las_tree_tops.py "$DATA/lidR/MixedConifer.laz" "$OUT/mc_tops.csv"
# The CHM spans easting 481260 .. 481350: the midline at 481305.
MCMID=481305
awk -F, -v m=$MCMID 'NR==1 || $1 < m' "$OUT/mc_tops.csv" > "$OUT/mc_west.csv"
awk -F, -v m=$MCMID 'NR==1 || $1 >= m' "$OUT/mc_tops.csv" > "$OUT/mc_east.csv"
mc_east_f1() {
  awk -F, -v m=$MCMID 'NR==1 || $1 >= m' "$1" > "$1.east"
  "$CANOPUS" eval crowns --pred "$1.east" --truth "$OUT/mc_east.csv" --max-dist 1.5
}
t0=$(date +%s.%N)
"$CANOPUS" tune crowns "$OUT/mc.tif" --source chm --labels "$OUT/mc_west.csv" -o "$OUT/mc.json" | tail -6
echo "wall $(echo "$(date +%s.%N) - $t0" | bc) s"
"$CANOPUS" crowns "$OUT/mc.tif" --source chm -o "$OUT/mc_default.csv" > /dev/null
"$CANOPUS" crowns "$OUT/mc.tif" --params "$OUT/mc.json" -o "$OUT/mc_tuned.csv" > /dev/null
echo "CHM defaults, east half:  $(mc_east_f1 "$OUT/mc_default.csv")"
echo "CHM fitted, east half:    $(mc_east_f1 "$OUT/mc_tuned.csv")"
