#!/usr/bin/env bash
# The web build, checked in a real browser (run by .ci/run; fails on any problem):
#   1. scripts/web_build.sh OUT/site (installs the wasm32 target and wasm-bindgen-cli if missing);
#   2. npm playwright-core into a cache folder outside the repo, if missing;
#   3. serve OUT/site on 127.0.0.1 (python3 -m http.server), load it in headless Chromium with
#      software WebGL, screenshot the app, click "Demo world", wait for the world and its
#      simulation to run in the page, screenshot again, drop OSBS_029.tif on the page (when
#      ../shared/data has it; required under CI=true) and screenshot its crowns, then drop the
#      track.csv and submaps.csv of a 60 m `canopus demo` run (made here with the native
#      binary) and screenshot the Simulation view playing it (web_check.mjs);
#   4. fail on a panic or an error in the page, or a screenshot with < 64 distinct colours
#      (counted by scripts/png_colours.py, Python's standard library only).
# Usage: scripts/web_check.sh [OUT_DIR] [GEOTIFF]   (default target/web-check). Prints seconds per step.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-target/web-check}"
TIF="${2:-../shared/data/DeepForest/OSBS_029.tif}"
PW_DIR="${CANOPUS_PW_DIR:-/tmp/canopus-playwright}"
PLAYWRIGHT_VERSION=1.66.0
MIN_COLOURS=64
# Centres of the "Demo world" button and the "Overhead" tab in a 1280x800 page (web_check.mjs).
export DEMO_X="${DEMO_X:-615}" DEMO_Y="${DEMO_Y:-12}" OVERHEAD_X="${OVERHEAD_X:-170}" OVERHEAD_Y="${OVERHEAD_Y:-12}"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
rm -f "$OUT"/web_*.png

lap_start=$(date +%s)
lap() { local now; now=$(date +%s); echo "web_check: $1: $((now - lap_start)) s"; lap_start=$now; }

# 1. Build.
scripts/web_build.sh "$OUT/site"
lap "web build"

# 2. playwright-core (drives the system Chromium; downloads no browser).
if [ ! -f "$PW_DIR/node_modules/playwright-core/package.json" ] ||
  ! grep -q "\"version\": \"$PLAYWRIGHT_VERSION\"" "$PW_DIR/node_modules/playwright-core/package.json"; then
  mkdir -p "$PW_DIR"
  npm install --prefix "$PW_DIR" --no-audit --no-fund --silent "playwright-core@$PLAYWRIGHT_VERSION"
fi
lap "playwright-core $PLAYWRIGHT_VERSION"

# 3. Serve and load.
PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
python3 -m http.server --bind 127.0.0.1 --directory "$OUT/site" "$PORT" >"$OUT/http.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true' EXIT
for _ in $(seq 50); do
  curl -fsS -o /dev/null "http://127.0.0.1:$PORT/index.html" 2>/dev/null && break
  sleep 0.2
done
drop=()
if [ -f "$TIF" ]; then
  drop=("$TIF")
elif [ "${CI:-}" = "true" ]; then
  echo "web_check: CI=true but $TIF is missing" >&2
  exit 1
else
  echo "web_check: NOTICE: $TIF not found; skipping the dropped-GeoTIFF step"
fi
# A run to drop: the orthophoto track of a short demo, by the native dev binary the tests build
# (`cargo test --no-run` with the test command's features: `cargo run` would unify the
# dependencies' features without the dev-dependencies and rebuild about 200 crates).
cargo test --quiet --no-run --test demo_run >"$OUT/demo-build.log" 2>&1 ||
  { cat "$OUT/demo-build.log" >&2; echo "web_check: FAILED: building canopus" >&2; exit 1; }
TARGET_DIR=$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')
"$TARGET_DIR/debug/canopus" demo --length 60 --out "$OUT/demo-run" >"$OUT/demo-run.log" 2>&1 ||
  { cat "$OUT/demo-run.log" >&2; echo "web_check: FAILED: canopus demo" >&2; exit 1; }
lap "a 60 m demo run to drop"
RUN_DIR="$OUT/demo-run/consensus_orthophoto_crowns" PW_DIR="$PW_DIR" node scripts/web_check.mjs "http://127.0.0.1:$PORT/index.html" "$OUT" "${drop[@]}"
lap "browser check"

# 4. Screenshots must show the app, not a blank canvas or the loading text.
shots=("$OUT"/web_*.png)
[ -f "${shots[0]}" ] || { echo "web_check: FAILED: no screenshot in $OUT" >&2; exit 1; }
for png in "${shots[@]}"; do
  colours=$(python3 scripts/png_colours.py "$png")
  echo "web_check: $png: $colours colours"
  if [ "$colours" -lt "$MIN_COLOURS" ]; then
    echo "web_check: FAILED: $png is blank ($colours colours < $MIN_COLOURS)" >&2
    exit 1
  fi
done
echo "web_check: ok"
