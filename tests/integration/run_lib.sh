# Sourced by the integration scripts.
#
# formation_run CMD...: runs `formation run` (or a drop-in: netns_run.sh,
# podman_run.sh). A run that ended degraded (exit code 3: its summary.json
# says why in verdict_reasons) is the test's to judge by its own figures, and
# passes on; any other failure ends the test with the run's exit code.
formation_run() {
  local rc=0
  "$@" || rc=$?
  if [[ $rc -eq 3 ]]; then
    echo "(the run ended degraded: see its summary.json verdict_reasons)"
    return 0
  fi
  return "$rc"
}

# free_port: prints a TCP port on 127.0.0.1 that is free now (for a view's --port).
# with_leader_holds SRC_DIR OUT STREAM...: writes to OUT the paper scenario with
# the decentralized hold on at 3 Tc for each STREAM, leader_input and/or
# leader_camera (limits.<STREAM>_timeout: 0.03, off by default); fails if the
# scenario has no limits line to put them in.
with_leader_holds() {
  local src=$1 out=$2 fields="" s
  shift 2
  for s in "$@"; do fields+="${s}_timeout: 0.03 "; done
  sed "s/^limits { /limits { $fields/" "$src/deploy/scenarios/paper_simulation.pbtxt" > "$out"
  grep -qF "limits { $fields" "$out" || { echo "$out: no limits line to put the holds in" >&2; return 2; }
}

# paper_first SRC_DIR OUT SECONDS: writes to OUT the paper scenario cut to its
# first SECONDS (a duration like 28.0); fails if the scenario's duration line is
# not the one to cut.
paper_first() {
  local src=$1 out=$2 seconds=$3
  sed "s/^duration: 40.0 /duration: $seconds /" "$src/deploy/scenarios/paper_simulation.pbtxt" > "$out"
  grep -q "^duration: $seconds " "$out" || { echo "$out: no duration line to cut" >&2; return 2; }
}

free_port() {
  /usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

# poll_view_state PORT PID FILE [PERIOD]: while process PID lives, appends the
# view's /state.json on PORT to FILE every PERIOD s (default 0.2), one document
# a line (none while the view does not answer).
poll_view_state() {
  local port=$1 pid=$2 file=$3 period=${4:-0.2}
  : > "$file"
  while kill -0 "$pid" 2> /dev/null; do
    curl -sf "http://127.0.0.1:$port/state.json" >> "$file" 2> /dev/null && echo >> "$file" || true
    sleep "$period"
  done
}
