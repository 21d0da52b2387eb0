#!/usr/bin/env bash
# Checks a recording saved by `rfa run` with the Rerun CLI of the SDK's
# version: `rerun rrd verify` passes, and `rerun rrd print` shows the
# entity tree of docs/monitoring.md with every archetype kind.
set -euo pipefail
cd "$(dirname "$0")/../.."
TARGET=${CARGO_TARGET_DIR:-target}
RFA=${RFA:-$TARGET/release/rfa}
# A venv of its own: what it holds never depends on which script ran first.
VENV=$TARGET/py-rerun
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
[ -x "$VENV/bin/rerun" ] || "$VENV/bin/pip" install -q rerun-sdk==0.36.3
# Every step is bounded, and a cell left running by a failed step is stopped.
UP=
trap '[ -n "$UP" ] && { kill -INT $UP 2>/dev/null; wait $UP 2>/dev/null || true; }' EXIT
export RERUN_ANALYTICS=0
"$VENV/bin/rerun" analytics disable >/dev/null 2>&1 || true
RRD=$TARGET/recording-check.rrd
rm -f "$RRD"
timeout 600 "$RFA" run --trials 3 --listen tcp/127.0.0.1:0 --rerun save "$RRD" --config cell-config >/dev/null 2>"$TARGET/recording-check.log"
"$VENV/bin/rerun" rrd verify "$RRD"
PRINTED=$("$VENV/bin/rerun" rrd print "$RRD" 2>&1)
fail=0
for want in \
  "/cell/robot-a/gripper - .*Transform3D:translation" \
  "/cell/robot-a/gripper/part - .*Transform3D:quaternion" \
  "/cell/robot-a/gripper/fingers - .*Points3D:positions" \
  "/cell/robot-a/gripper/part/edges - .*LineStrips3D:strips" \
  "/cell/robot-a/gripper/part/sheet - .*Mesh3D:vertex_positions" \
  "/cell/robot-a/gripper/contacts/points - .*Points3D:positions" \
  "/cell/robot-a/gripper/contacts/normals - .*Arrows3D:vectors" \
  "/plans/plate/candidates - .*LineStrips3D:strips" \
  "/plans/plate/chosen - .*LineStrips3D:labels" \
  "/plans/plate/chosen - .*LineStrips3D:strips" \
  "/trials/robot-a/final_part_pose - .*Transform3D:translation" \
  "/trials/robot-a/final_contacts - .*Points3D:positions" \
  "/errors/robot-a/after/x_mm - .*Scalars:scalars" \
  "/errors/robot-b/final_mm - .*Scalars:scalars" \
  "/errors/robot-a/final_mm - .*SeriesPoints:colors" \
  "/errors/assembly_mm - .*Scalars:scalars" \
  "/cell/scene/robot-a/base - .*Boxes3D:half_sizes" \
  "/cell/robot-a/arm - .*LineStrips3D:strips" \
  "/cell/robot-a/gripper/nominal - .*Transform3D:translation" \
  "/cell/robot-a/gripper/magnified/edges - .*LineStrips3D:strips" \
  "/status/job - .*TextDocument:text" \
  "/view/.*/EyeControls3D - .*EyeControls3D:position" \
  "/log/sequencer - .*TextLog:text" \
  "/cell/robot-a/gripper/finger_0/body - .*Cylinders3D:radii" \
  "/errors/robot-a/spread/after_x_mm - .*Scalars:scalars" \
  "/viewport - .*ViewportBlueprint"; do
  if ! grep -Eq -- "$want" <<<"$PRINTED"; then
    echo "recording lacks: $want" >&2
    fail=1
  fi
done
# Ctrl-C closes the recording properly: `rfa up` recording a job, then
# SIGINT; with a next file every trial (`[monitor] trials_per_file = 1`),
# each of the job's two files verifies and shows the cell.
RRD2=$TARGET/recording-ctrl-c.rrd
rm -f "$TARGET"/recording-ctrl-c*.rrd
CONFIG=$TARGET/recording-config
rm -rf "$CONFIG"
cp -r cell-config "$CONFIG"
sed -i 's/^trials_per_file = .*/trials_per_file = 1/' "$CONFIG/cell.toml"
. tests/python/endpoint.sh
"$RFA" up --listen "tcp/127.0.0.1:0" --rerun save "$RRD2" --config "$CONFIG" 2>"$TARGET/recording-up.log" &
UP=$!
ENDPOINT=$(reported_endpoint "$TARGET/recording-up.log" $UP)
timeout 600 "$RFA" job --connect "$ENDPOINT" --trials 2 --json --config "$CONFIG" >/dev/null 2>>"$TARGET/recording-up.log"
kill -INT $UP
timeout 120 tail --pid=$UP -f /dev/null
wait $UP
UP=
for f in "$RRD2" "$TARGET/recording-ctrl-c-2.rrd"; do
  "$VENV/bin/rerun" rrd verify "$f" || { echo "$f (closed by Ctrl-C, or by the next file) fails verification" >&2; fail=1; }
  printed=$("$VENV/bin/rerun" rrd print "$f" 2>&1 || true)
  for want in "/cell/scene/robot-a/base - .*Boxes3D:half_sizes" "/viewport - .*ViewportBlueprint" \
    "/cell/robot-a/gripper/part/edges - .*LineStrips3D:strips" "/trials/robot-a/final_part_pose - .*Transform3D:translation"; do
    grep -Eq -- "$want" <<<"$printed" || { echo "$f lacks: $want" >&2; fail=1; }
  done
done
[ $fail -eq 0 ] && echo "recording check: ok"
exit $fail
