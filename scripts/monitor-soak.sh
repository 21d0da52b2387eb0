#!/usr/bin/env bash
# The monitor's memory stays bounded on long runs (#17): one `rfa run` of
# TRIALS trials (default 1000) of the default job recorded to files
# (`[monitor] trials_per_file` of cell.toml: a next file every 100 trials),
# the process's resident memory sampled every second. Passes when the peak
# over the run's second half is within 10 % (plus 4 MiB) of the peak over
# its first half: memory that grew with the trials would keep climbing.
# Then every file written must pass `rerun rrd verify`.
# Not in CI: 1000 trials take about ten minutes on two cores.
# Usage: scripts/monitor-soak.sh [TRIALS]
set -euo pipefail
cd "$(dirname "$0")/.."
TARGET=${CARGO_TARGET_DIR:-target}
RFA=${RFA:-$TARGET/release/rfa}
TRIALS=${1:-1000}
OUT=$TARGET/monitor-soak
rm -rf "$OUT"
mkdir -p "$OUT"
VENV=$TARGET/py-rerun
[ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"
[ -x "$VENV/bin/rerun" ] || "$VENV/bin/pip" install -q rerun-sdk==0.36.3
export RERUN_ANALYTICS=0

"$RFA" run --trials "$TRIALS" --listen tcp/127.0.0.1:0 --rerun save "$OUT/soak.rrd" --config cell-config \
  --journal "$OUT/journal.jsonl" >/dev/null 2>"$OUT/run.log" &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
: >"$OUT/rss.txt"
while kill -0 "$pid" 2>/dev/null; do
  awk '/^VmRSS/ {print $2}' "/proc/$pid/status" 2>/dev/null >>"$OUT/rss.txt" || true
  sleep 1
done
wait "$pid"
trap - EXIT
# peaks of the first and the second half of the samples (KiB)
read -r first second < <(awk '{ v[NR] = $1 } END {
  h = int(NR / 2); a = 0; b = 0
  for (i = 1; i <= NR; i++) { if (i <= h) { if (v[i] > a) a = v[i] } else if (v[i] > b) b = v[i] }
  print a, b }' "$OUT/rss.txt")
files=$(ls "$OUT"/soak*.rrd | wc -l)
echo "$TRIALS trials in $files files: peak resident memory ${first} KiB over the first half, ${second} KiB over the second"
for f in "$OUT"/soak*.rrd; do
  "$VENV/bin/rerun" rrd verify "$f" >/dev/null 2>"$OUT/verify.log" || { echo "monitor soak: $f does not verify" >&2; cat "$OUT/verify.log" >&2; exit 1; }
done
if [ "$second" -gt $((first * 11 / 10 + 4096)) ]; then
  echo "monitor soak: memory grew over the run (second half's peak over 1.1x the first's + 4 MiB)" >&2
  exit 1
fi
echo "monitor soak: ok (every file verifies)"
