#!/usr/bin/env bash
# Makes the pictures of docs/monitoring.md from a real run of the current
# build: the Rerun web viewer (headless Chromium, software WebGL) fed live
#   - by `rfa run` (the default job): docs/monitoring-cell.png (the whole
#     layout) and docs/monitoring-grasp.png (the two robots' close-ups);
#   - by `rfa campaign`: docs/monitoring-campaign.png.
# Installs what it needs: rerun-sdk (venv under target/), Debian's chromium,
# npm playwright-core. Everything binds to 127.0.0.1.
# Usage: scripts/screenshot.sh [OUT_DIR]   (default docs/; WAIT_MS per picture)
set -euo pipefail
cd "$(dirname "$0")/.."
TARGET=${CARGO_TARGET_DIR:-target}
RFA=${RFA:-$TARGET/release/rfa}
VENV=$TARGET/py-rerun
OUT=${1:-docs}
WAIT_MS=${WAIT_MS:-120000}
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
[ -x "$VENV/bin/rerun" ] || "$VENV/bin/pip" install -q rerun-sdk==0.36.3
[ -x /usr/bin/chromium ] || { apt-get update -q && apt-get install -y -q chromium; }
PW=$TARGET/screenshot
[ -d "$PW/node_modules/playwright-core" ] || { mkdir -p "$PW" && (cd "$PW" && npm init -y >/dev/null && npm install -q playwright-core@1); }
export RERUN_ANALYTICS=0
# Fewer, larger chunks: the software-rendered viewer ingests a recording of
# many small chunks too slowly for the pictures to show every trial.
export RERUN_FLUSH_TICK_SECS=${RERUN_FLUSH_TICK_SECS:-1}
export PLAYWRIGHT_DIR
PLAYWRIGHT_DIR=$(cd "$PW" && pwd)
port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
VIEWER=
trap '[ -n "$VIEWER" ] && kill -- -$VIEWER 2>/dev/null || true' EXIT

# shoot NAME COMMAND... -- PICTURES...: a viewer of its own, COMMAND streams
# into it (its --rerun connect URL is appended), then the pictures.
shoot() {
  local name=$1; shift
  local cmd=()
  while [ "$1" != "--" ]; do cmd+=("$1"); shift; done
  shift
  local grpc web
  grpc=$(port); web=$(port)
  # In its own process group: the `rerun` entry point starts the real
  # server as a child, and the whole group must go.
  setsid "$VENV/bin/rerun" --serve-web --bind 127.0.0.1 --port "$grpc" --web-viewer-port "$web" \
    --server-memory-limit 1GiB >"$TARGET/viewer-$name.log" 2>&1 &
  VIEWER=$!
  for _ in $(seq 1 100); do (exec 3<>/dev/tcp/127.0.0.1/"$web") 2>/dev/null && break; sleep 0.1; done
  local url="rerun+http://127.0.0.1:$grpc/proxy"
  timeout 900 "${cmd[@]}" --rerun connect "$url" >/dev/null 2>"$TARGET/screenshot-$name.log"
  node scripts/screenshot.mjs "http://127.0.0.1:$web/?url=${url/+/%2B}" "$WAIT_MS" "$@"
  kill -- -"$VIEWER" 2>/dev/null || true
  VIEWER=
}

shoot cell "$RFA" run --trials 8 --listen tcp/127.0.0.1:0 --config cell-config -- \
  "$OUT/monitoring-cell.png" "$OUT/monitoring-grasp.png" "0,520,960,480"
shoot campaign "$RFA" campaign --trials 4 --config cell-config -- "$OUT/monitoring-campaign.png"
