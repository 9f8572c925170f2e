#!/usr/bin/env bash
# Screenshot of a canopus recording in the Rerun web viewer (loopback only):
#   scripts/rerun_screenshot.sh REC.rrd OUT.png [WAIT_S]
# Needs the viewer of the pinned version on PATH (`pip install rerun-sdk==0.36.3`), node/npm
# and /usr/bin/chromium. Not part of CI. Regenerate the README picture with:
#   cargo run --release -- synth --size-m 120 --poses 40 --no-scans --seed 2 -o /tmp/shot/world
#   cargo run --release -- simulate --world /tmp/shot/world --detector lidar -o /tmp/shot/out --rrd /tmp/shot/sim.rrd
#   scripts/rerun_screenshot.sh /tmp/shot/sim.rrd assets/screenshots/rerun.png
#   (then pngquant/convert to keep it under 500 KB if needed)
set -euo pipefail
rrd=${1:?usage: rerun_screenshot.sh REC.rrd OUT.png [WAIT_S]}
out=${2:?usage: rerun_screenshot.sh REC.rrd OUT.png [WAIT_S]}
wait_s=${3:-30}
here=$(cd "$(dirname "$0")" && pwd)
export NODE_DIR=${NODE_DIR:-/tmp/canopus-playwright}
if [ ! -d "$NODE_DIR/node_modules/playwright-core" ]; then
  mkdir -p "$NODE_DIR"
  (cd "$NODE_DIR" && npm install --silent playwright-core@1)
fi
web_port=${WEB_PORT:-9090}
grpc_port=${GRPC_PORT:-9876}
log=$(mktemp)
rerun --serve-web --bind 127.0.0.1 --web-viewer-port "$web_port" --port "$grpc_port" "$rrd" >"$log" 2>&1 &
server=$!
stop() {
  # The `rerun` of pip is a wrapper: stop the real server (its child) as well, by pid.
  for c in $(pgrep -P "$server" || true); do kill "$c" 2>/dev/null || true; done
  kill "$server" 2>/dev/null || true
  rm -f "$log"
}
trap stop EXIT
for _ in $(seq 1 60); do
  grep -q "$web_port" "$log" && break
  sleep 1
done
proxy="rerun+http://127.0.0.1:${grpc_port}/proxy"
url="http://127.0.0.1:${web_port}/?url=$(node -e 'console.log(encodeURIComponent(process.argv[1]))' "$proxy")"
node "$here/rerun_screenshot.mjs" "$url" "$out" "$wait_s"
