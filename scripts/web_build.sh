#!/usr/bin/env bash
# Builds the web app (README "Web build"): the `canopus` binary for wasm32 with the `gui`
# feature only (no CLI, no Rerun), its JS glue from wasm-bindgen, and web/index.html, into OUT.
#   1. install what is missing: the wasm32 target, wasm-bindgen-cli equal to the pinned crate;
#   2. cargo build --bin canopus --target wasm32-unknown-unknown --no-default-features --features gui,cli;
#   3. wasm-bindgen --target web -> OUT/canopus.js + OUT/canopus_bg.wasm; copy web/index.html.
# Usage: scripts/web_build.sh [OUT]   (default target/web; CANOPUS_WEB_PROFILE=dev|release, default dev: its dependencies are optimised (opt-level 3) and it shares the lib build)
# Serve OUT with any static server, e.g. python3 -m http.server --bind 127.0.0.1 8080 --directory OUT
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-target/web}"
PROFILE="${CANOPUS_WEB_PROFILE:-dev}"
TARGET=wasm32-unknown-unknown
export PATH="$HOME/.cargo/bin:$PATH"
# wasm-bindgen's CLI must equal the `wasm-bindgen` crate in Cargo.lock (pinned with = in Cargo.toml).
BINDGEN=$(grep -A1 '^name = "wasm-bindgen"$' Cargo.lock | sed -n 's/^version = "\(.*\)"$/\1/p')

lap_start=$(date +%s)
lap() { local now; now=$(date +%s); echo "web_build: $1: $((now - lap_start)) s"; lap_start=$now; }

rustup target list --installed | grep -qx "$TARGET" || rustup target add "$TARGET"
lap "rustup target $TARGET"
if [ "$(wasm-bindgen --version 2>/dev/null)" != "wasm-bindgen $BINDGEN" ]; then
  # Not --locked: its lockfile pins a webpki-roots the registry here does not serve.
  cargo install wasm-bindgen-cli --version "$BINDGEN"
fi
lap "wasm-bindgen-cli $BINDGEN"

cargo build --bin canopus --target "$TARGET" --no-default-features --features gui,cli --profile "$PROFILE"
dir=$([ "$PROFILE" = dev ] && echo debug || echo "$PROFILE")
wasm="${CARGO_TARGET_DIR:-target}/$TARGET/$dir/canopus.wasm"
lap "cargo build ($PROFILE)"

mkdir -p "$OUT"
wasm-bindgen --target web --no-typescript --out-dir "$OUT" --out-name canopus "$wasm"
cp web/index.html "$OUT/index.html"
lap "wasm-bindgen"
echo "web_build: $OUT: $(du -k "$OUT/canopus_bg.wasm" | cut -f1) KB wasm, $(du -k "$OUT/canopus.js" | cut -f1) KB js"
