#!/usr/bin/env bash
# Runs two canopus binaries on the real data in ../shared/data (crowns, chm, stems, index,
# localize with a prior and without) and compares every output byte for byte: a change
# that is meant to keep behaviour (a refactor) must leave them identical.
#
#   scripts/same_outputs.sh OLD_BINARY NEW_BINARY [DATA_DIR]
#
# Prints one line per output (same / DIFFERENT) and exits non-zero when any differs.
set -euo pipefail
old=$(realpath "$1")
new=$(realpath "$2")
data=$(realpath "${3:-../shared/data}")
work=$(mktemp -d)
trap '[ -n "${KEEP:-}" ] || rm -rf "$work"' EXIT; echo "outputs in $work"

# Each job: a name and the arguments, with OUT standing for the output folder and IN for the
# data folder. Later jobs read earlier outputs (OUT/...) of the same binary.
jobs=(
  "osbs_crowns|crowns IN/DeepForest/OSBS_029.tif -o OUT/osbs.csv"
  "kootenay_ortho_crowns|crowns IN/ForestTools/kootenayOrtho.tif -o OUT/koot_rgb.csv"
  "kootenay_chm_crowns|crowns IN/ForestTools/kootenayCHM.tif --source chm -o OUT/koot_chm.geojson"
  "spanner_als_chm|chm IN/spanner/ALS_Clip.laz -o OUT/als_chm.tif"
  "spanner_als_crowns|crowns OUT/als_chm.tif --source chm -o OUT/als.csv"
  "spanner_mls_stems|stems IN/spanner/MLS_Clip.laz -o OUT/mls.csv"
  "treels_pine_stems|stems IN/TreeLS/pine_plot.laz -o OUT/pine.csv"
  "osbs_index|index OUT/osbs.csv -o OUT/osbs.idx"
  "wildplaces_run|run --map-frames 0..834 --run IN/WildPlaces/V04 --frames 834..900 -o OUT/run"
)
# Fixes print JSON on stdout; its time (`ms`) is not behaviour and is dropped.
fixes=(
  "spanner_fix_consensus|localize --map OUT/als.csv --stems OUT/mls_robot.csv --prior PRIOR"
  "spanner_fix_thesis|localize --map OUT/als.csv --stems OUT/mls_robot.csv --prior PRIOR --mode thesis"
  "spanner_fix_global|localize --map OUT/als.csv --stems OUT/mls_robot.csv --global"
  "osbs_fix_consensus|localize --map OUT/osbs.csv --stems OUT/osbs_robot.csv --prior OSBS_PRIOR"
  "osbs_fix_thesis|localize --map OUT/osbs.csv --stems OUT/osbs_robot.csv --prior OSBS_PRIOR --mode thesis"
  "osbs_fix_global|localize --map OUT/osbs.idx --stems OUT/osbs_robot.csv --global"
)

run_all() {
  local bin=$1 out=$2
  mkdir -p "$out"
  for j in "${jobs[@]}"; do
    local args=${j#*|}
    args=${args//OUT/$out}
    args=${args//IN/$data}
    # shellcheck disable=SC2086
    "$bin" $args > "$out/${j%%|*}.log" 2>&1 || { echo "${j%%|*}: $bin failed" >&2; cat "$out/${j%%|*}.log" >&2; exit 1; }
  done
  # The MLS stems are in the map's CRS: moved to a robot frame at their centroid (c), and a
  # prior 4 m east and 3 m south of it.
  local c prior osbs_prior
  c=$(awk -F, 'NR > 1 { e += $1; n += $2; k++ } END { printf "%.3f %.3f", e / k, n / k }' "$out/mls.csv")
  awk -F, -v c="$c" 'BEGIN { split(c, o, " ") } NR == 1 { print; next } { $1 -= o[1]; $2 -= o[2]; print }' OFS=, \
    "$out/mls.csv" > "$out/mls_robot.csv"
  prior=$(echo "$c" | awk '{ printf "%.3f,%.3f", $1 + 4, $2 - 3 }')
  # A robot's view of the OSBS map: the trees within 18 m of the map's centre, turned 30 deg
  # about it, every fourth dropped; the prior 5 m off.
  c=$(awk -F, 'NR > 1 { e += $1; n += $2; k++ } END { printf "%.3f %.3f", e / k, n / k }' "$out/osbs.csv")
  awk -F, -v c="$c" 'BEGIN { split(c, o, " "); a = 30 * atan2(0, -1) / 180; print "x,y" }
    NR > 1 { x = $1 - o[1]; y = $2 - o[2]
             if (x * x + y * y < 324 && NR % 4 != 0) printf "%.4f,%.4f\n", cos(a) * x + sin(a) * y, -sin(a) * x + cos(a) * y }' \
    "$out/osbs.csv" > "$out/osbs_robot.csv"
  osbs_prior=$(echo "$c" | awk '{ printf "%.3f,%.3f", $1 + 3, $2 + 4 }')
  for f in "${fixes[@]}"; do
    local args=${f#*|}
    args=${args//OUT/$out}
    args=${args//OSBS_PRIOR/$osbs_prior}
    args=${args//PRIOR/$prior}
    # shellcheck disable=SC2086
    "$bin" $args 2>/dev/null | sed -E 's/"ms":[-0-9.e]+,?//' > "$out/${f%%|*}.json" || true
  done

  # The run's track without its time column (`ms`); its summary holds times too.
  awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "ms") m = i } { $m = ""; print }' OFS=, \
    "$out/run/track.csv" > "$out/run_track.csv"
  cp "$out/run/submaps.csv" "$out/run_submaps.csv"
}

run_all "$old" "$work/old"
run_all "$new" "$work/new"
status=0
for f in "$work/old"/*; do
  [ -f "$f" ] || continue
  name=$(basename "$f")
  case $name in *.log) continue ;; esac
  if cmp -s "$f" "$work/new/$name"; then
    echo "same       $name ($(wc -c < "$f") bytes)"
  else
    echo "DIFFERENT  $name"
    status=1
  fi
done
exit $status
