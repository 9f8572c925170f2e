#!/usr/bin/env bash
# Maps a region on Slurm: three job arrays, one task per tile (the passes grey, sums and
# crowns; each array starts when the one before has finished without error), then one merge
# job. Submits and prints the job ids; `squeue --me` follows them.
#
#   deploy/slurm/map_region.sh MANIFEST OUT REGION [canopus map options, e.g. --params P.json]
#
# MANIFEST is a STAC ItemCollection or a CSV of tiles, OUT the folder of the parts, REGION the
# merged map (.gpkg, .geojson or .csv; its global index is written beside it as .idx). Every
# node must see these paths and a canopus binary: set CANOPUS (default: canopus from PATH).
# Options for sbatch go in SBATCH_* variables or in SBATCH_EXTRA (e.g.
# SBATCH_EXTRA="--partition=cpu --account=forest"); MAX_PARALLEL caps the running tasks of
# each array (default 200). A task's log is OUT/logs/<pass>-<array job>_<tile index>.log.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 MANIFEST OUT REGION [canopus map options]" >&2
  exit 2
fi
manifest=$(realpath "$1"); out=$(realpath -m "$2"); region=$(realpath -m "$3"); shift 3
canopus=${CANOPUS:-canopus}
here=$(dirname "$(realpath "$0")")
mkdir -p "$out/logs"
# Fails here, before anything is queued, when a tile is unreadable or off the region's grid.
n=$("$canopus" map --manifest "$manifest" --count -o "$out")
last=$((n - 1))
# shellcheck disable=SC2086 # SBATCH_EXTRA holds several options
submit() { sbatch --parsable ${SBATCH_EXTRA:-} "$@"; }
dep=()
for pass in grey sums crowns; do
  id=$(submit "${dep[@]}" --array="0-$last%${MAX_PARALLEL:-200}" --job-name="canopus-$pass" \
    --output="$out/logs/$pass-%A_%a.log" --export=ALL,CANOPUS="$canopus" \
    "$here/tile.sbatch" "$pass" "$manifest" "$out" "$@")
  echo "pass $pass: job array $id ($n tasks)"
  dep=(--dependency="afterok:$id")
done
id=$(submit "${dep[@]}" --job-name=canopus-merge --output="$out/logs/merge-%j.log" \
  --wrap="'$canopus' merge '$out' -o '$region' --manifest '$manifest'")
echo "merge: job $id -> $region"
