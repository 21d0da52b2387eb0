# Sourced by the checks that start `rfa up` on port 0 (the system chooses a
# free port: none picked, released and bound again).
#
# reported_endpoint LOG PID: waits up to 60 s for the process PID to say in
# its stderr LOG which endpoint it listens on ("... listening on
# tcp/127.0.0.1:41773; ..."), prints it; fails when PID exits or is silent.
reported_endpoint() {
  local log=$1 pid=$2 ep
  for _ in $(seq 600); do
    ep=$(sed -n 's/.*listening on \([^ ;,]*\).*/\1/p' "$log" 2>/dev/null | head -n 1)
    if [ -n "$ep" ]; then echo "$ep"; return 0; fi
    kill -0 "$pid" 2>/dev/null || { echo "the cell (pid $pid) exited before listening; its log $log:" >&2; cat "$log" >&2; return 1; }
    sleep 0.1
  done
  echo "the cell (pid $pid) did not say where it listens within 60 s; its log $log:" >&2
  cat "$log" >&2
  return 1
}
