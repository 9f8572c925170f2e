#!/usr/bin/env bash
# One task of a job array of deploy/slurm/map_region.sh: one pass of one tile, the tile being
# the array index (canopus reads SLURM_ARRAY_TASK_ID through `--index env`).
#
#   sbatch --array=0-N tile.sbatch PASS MANIFEST OUT [canopus map options]
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=01:00:00
set -euo pipefail
pass=$1; manifest=$2; out=$3; shift 3
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-2}
exec "${CANOPUS:-canopus}" map --manifest "$manifest" --index env --pass "$pass" -o "$out" "$@"
