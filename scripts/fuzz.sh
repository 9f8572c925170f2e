#!/usr/bin/env bash
# Fuzzes one reader for SECONDS with libFuzzer (cargo fuzz), from the seeds of
# scripts/fuzz_seeds.py, and prints the figures of the fuzz table: corpus size, time run,
# executions, crashes. A crashing input is kept in fuzz/artifacts/TARGET/.
#
#   scripts/fuzz.sh TARGET SECONDS      targets: geotiff cloud maps index labels presets bag
#
# FUZZ_SEED=N fixes libFuzzer's random seed (CI's smoke uses 1, so it replays one sequence);
# FUZZ_RUNS=0 only runs the seeds.
#
# Needs cargo-fuzz (`cargo install cargo-fuzz`) and a nightly toolchain, or stable with
# RUSTC_BOOTSTRAP=1 (libFuzzer's -Z flags); the sanitizer is off so no sanitizer runtime is needed.
set -euo pipefail
target=${1:?usage: scripts/fuzz.sh TARGET SECONDS}
secs=${2:?usage: scripts/fuzz.sh TARGET SECONDS}
cd "$(dirname "$0")/.."
toolchain=()
if rustup toolchain list 2>/dev/null | grep -q '^nightly'; then toolchain=(+nightly); else export RUSTC_BOOTSTRAP=1; fi
[ -d "fuzz/corpus/$target" ] || python3 scripts/fuzz_seeds.py >/dev/null
seeds=$(ls "fuzz/corpus/$target" | wc -l)
mkdir -p "fuzz/artifacts/$target"
log=$(mktemp)
set +e
(cd fuzz && cargo "${toolchain[@]}" fuzz run --sanitizer none -O "$target" "corpus/$target" -- \
  -max_total_time="$secs" -seed="${FUZZ_SEED:-0}" ${FUZZ_RUNS:+-runs=$FUZZ_RUNS} -timeout=1 -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1) >"$log" 2>&1
rc=$?
set -e
runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
crashes=$(ls "fuzz/artifacts/$target" | wc -l)
echo "target=$target seeds=$seeds corpus=$(ls "fuzz/corpus/$target" | wc -l) seconds=$secs executions=${runs:-0} artifacts=$crashes rc=$rc"
if [ "$rc" -ne 0 ]; then grep -E 'panicked|ERROR|SUMMARY|Test unit written' "$log" | head -20; exit 1; fi
