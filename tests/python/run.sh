#!/usr/bin/env bash
# Checks the contract from outside Rust: starts `rfa up` on a loopback port
# the system chooses and runs tests/python/protocol_client.py against it with the Python
# `eclipse-zenoh` package (installed into a venv under target/, pinned to the
# zenoh crate's version).
set -euo pipefail
cd "$(dirname "$0")/../.."
TARGET=${CARGO_TARGET_DIR:-target}
RFA=${RFA:-$TARGET/release/rfa}
# A venv of its own: what it holds never depends on which script ran first.
VENV=$TARGET/py-zenoh
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
"$VENV/bin/python" -c 'import zenoh' 2>/dev/null || "$VENV/bin/pip" install -q eclipse-zenoh==1.10.2
. tests/python/endpoint.sh
"$RFA" up --listen "tcp/127.0.0.1:0" --config cell-config 2>$TARGET/py-client-cell.log &
CELL=$!
trap 'kill -INT $CELL 2>/dev/null; wait $CELL 2>/dev/null || true' EXIT
ENDPOINT=$(reported_endpoint "$TARGET/py-client-cell.log" $CELL)
# Bounded: a hung client fails the check instead of holding CI.
timeout 600 "$VENV/bin/python" tests/python/protocol_client.py "$ENDPOINT" rfa-lab
