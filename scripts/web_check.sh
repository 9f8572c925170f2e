#!/usr/bin/env bash
# The web build, checked in a real browser:
#   1. install what is missing: the wasm32 target, wasm-bindgen-cli 0.2.130, trunk 0.21.14,
#      npm playwright-core (into a cache folder, nothing in the repo);
#   2. trunk build --release --offline (web/ -> web/dist/);
#   3. serve web/dist on 127.0.0.1 (python3 -m http.server), load it in headless Chromium,
#      run the demo world, drop a GeoTIFF (when one is given or OSBS_029 is in ../shared/data),
#      take screenshots (web_check.mjs);
#   4. fail on a panic or error in the page, or on a screenshot of (nearly) one colour.
# Usage: scripts/web_check.sh [OUT_DIR] [GEOTIFF]     (default OUT_DIR target/web-check)
# Prints the seconds each step took.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-target/web-check}"
TIF="${2:-../shared/data/DeepForest/OSBS_029.tif}"
PW_DIR="${CANOPUS_PW_DIR:-/tmp/canopus-web-node}"
PLAYWRIGHT_VERSION=1.66.0
MIN_COLOURS=64
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
export PATH="$HOME/.cargo/bin:$PATH"

lap_start=$(date +%s)
lap() { local now; now=$(date +%s); echo "web_check: $1: $((now - lap_start)) s"; lap_start=$now; }

# 1. Tools.
rustup target list --installed | grep -qx wasm32-unknown-unknown || rustup target add wasm32-unknown-unknown
lap "wasm32 target"
if [ "$(wasm-bindgen --version 2>/dev/null)" != "wasm-bindgen 0.2.130" ]; then
  cargo install wasm-bindgen-cli --version 0.2.130 # not --locked: its lockfile pins a crate missing here
fi
lap "wasm-bindgen-cli 0.2.130"
if [ "$(trunk --version 2>/dev/null)" != "trunk 0.21.14" ]; then
  cargo install trunk --version 0.21.14 --locked
fi
lap "trunk 0.21.14"
if [ ! -f "$PW_DIR/node_modules/playwright-core/package.json" ] ||
  ! grep -q "\"version\": \"$PLAYWRIGHT_VERSION\"" "$PW_DIR/node_modules/playwright-core/package.json"; then
  mkdir -p "$PW_DIR"
  npm install --prefix "$PW_DIR" --no-audit --no-fund --silent "playwright-core@$PLAYWRIGHT_VERSION"
fi
lap "playwright-core $PLAYWRIGHT_VERSION"

# 2. Build.
(cd web && trunk build --release --offline)
wasm=$(ls web/dist/*.wasm)
echo "web_check: $(du -k "$wasm" | cut -f1) KB $wasm"
lap "trunk build --release"

# 3. Serve and load.
PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
python3 -m http.server --bind 127.0.0.1 --directory web/dist "$PORT" >"$OUT/http.log" 2>&1 &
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
PW_DIR="$PW_DIR" node scripts/web_check.mjs "http://127.0.0.1:$PORT/index.html" "$OUT" "${drop[@]}"
lap "browser check"

# 4. Screenshots must show something.
for png in "$OUT"/web_*.png; do
  colours=$(convert "$png" -format %k info:)
  echo "web_check: $png: $colours colours"
  if [ "$colours" -lt "$MIN_COLOURS" ]; then
    echo "web_check: FAILED: $png is blank ($colours colours < $MIN_COLOURS)" >&2
    exit 1
  fi
done
echo "web_check: ok"
