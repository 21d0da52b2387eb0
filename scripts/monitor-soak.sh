#!/usr/bin/env bash
# The monitor's memory stays bounded on long runs (#17): one `rfa run` of
# TRIALS trials (default 1000) of the default job recorded to a file, the
# process's resident memory sampled every second, against a run of a tenth
# as many trials. Passes when the long run's peak is under 1.5x the short
# run's (recording memory that grew with the trials would be ~10x).
# Not in CI: the long run takes about ten minutes on two cores.
# Usage: scripts/monitor-soak.sh [TRIALS]
set -euo pipefail
cd "$(dirname "$0")/.."
TARGET=${CARGO_TARGET_DIR:-target}
RFA=${RFA:-$TARGET/release/rfa}
TRIALS=${1:-1000}
OUT=$TARGET/monitor-soak
mkdir -p "$OUT"

# peak_kib TRIALS: runs the job, prints the largest RSS seen (KiB).
peak_kib() {
  local n=$1 rrd="$OUT/soak-$1.rrd" peak=0
  rm -f "$rrd"
  "$RFA" run --trials "$n" --listen tcp/127.0.0.1:0 --rerun save "$rrd" --config cell-config \
    --journal "$OUT/journal-$n.jsonl" >/dev/null 2>"$OUT/run-$n.log" &
  local pid=$!
  while kill -0 "$pid" 2>/dev/null; do
    local rss
    rss=$(awk '/^VmRSS/ {print $2}' "/proc/$pid/status" 2>/dev/null || echo 0)
    [ "${rss:-0}" -gt "$peak" ] && peak=$rss
    sleep 1
  done
  wait "$pid"
  echo "$peak"
}

short=$(peak_kib $((TRIALS / 10)))
long=$(peak_kib "$TRIALS")
echo "peak resident memory: $((TRIALS / 10)) trials ${short} KiB, $TRIALS trials ${long} KiB"
if [ "$long" -gt $((short * 3 / 2)) ]; then
  echo "monitor soak: memory grew with the run (over 1.5x)" >&2
  exit 1
fi
echo "monitor soak: ok"
