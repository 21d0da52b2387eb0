#!/usr/bin/env bash
# Makes docs/viewer.png: the Rerun web viewer (headless Chromium, software
# WebGL) showing a live grasp streamed by `rfa run`. Installs what it needs:
# rerun-sdk (venv under target/), Debian's chromium, npm playwright-core.
# Everything binds to 127.0.0.1.
set -euo pipefail
cd "$(dirname "$0")/.."
TARGET=${CARGO_TARGET_DIR:-target}
RFA=${RFA:-$TARGET/release/rfa}
VENV=$TARGET/py-rerun
OUT=${1:-docs/viewer.png}
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
[ -x "$VENV/bin/rerun" ] || "$VENV/bin/pip" install -q rerun-sdk==0.36.3
[ -x /usr/bin/chromium ] || { apt-get update -q && apt-get install -y -q chromium; }
PW=$TARGET/screenshot
[ -d "$PW/node_modules/playwright-core" ] || { mkdir -p "$PW" && (cd "$PW" && npm init -y >/dev/null && npm install -q playwright-core@1); }
export RERUN_ANALYTICS=0
port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
GRPC=$(port); WEB=$(port)
# In its own process group: the `rerun` entry point starts the real server as
# a child, and the whole group must go when the script ends.
setsid "$VENV/bin/rerun" --serve-web --bind 127.0.0.1 --port "$GRPC" --web-viewer-port "$WEB" --server-memory-limit 1GiB >"$TARGET/viewer.log" 2>&1 &
VIEWER=$!
trap 'kill -- -$VIEWER 2>/dev/null || true' EXIT
URL_GRPC="rerun+http://127.0.0.1:$GRPC/proxy"
for _ in $(seq 1 100); do (exec 3<>/dev/tcp/127.0.0.1/$WEB) 2>/dev/null && break; sleep 0.1; done
"$RFA" run --trials 3 --listen tcp/127.0.0.1:0 --rerun connect "$URL_GRPC" --config cell-config >/dev/null 2>"$TARGET/screenshot-run.log"
PLAYWRIGHT_DIR=$(cd "$PW" && pwd) node scripts/screenshot.mjs "http://127.0.0.1:$WEB/?url=${URL_GRPC/+/%2B}" "$OUT" "${WAIT_MS:-25000}"
