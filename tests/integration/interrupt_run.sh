#!/usr/bin/env bash
# A run told to stop (SIGTERM to the launcher alone, as a service manager or
# `podman stop` sends it) ends in order: every process of the run is stopped,
# the launcher exits 130, and what was recorded is summarised as far as it
# went (summary.json: verdict "interrupted", interrupted_at, a lossless
# record of that part). MODE testbed (label netns, root): the same through
# deploy/testbed/netns_run.sh, whose network namespaces must go too. MODE
# reproduce: `formation reproduce --runtime lockstep` stops its trial's run,
# exits 130 naming the trial, and writes no report. MODE hosts: the leader's
# launcher of a run started over DDS (--host 0, host 2 never comes) stopped
# before the start: host 1's launcher is told, and stops its processes at once.
# Usage: interrupt_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR [launcher|testbed|reproduce|hosts]
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4 mode=${5:-launcher}
scenario=$src/deploy/scenarios/paper_simulation.pbtxt
run_id=$(printf '7e57%04x' "$domain")
tag=i$domain
rm -rf "$out"
mkdir -p "$out"
# await_line FILE PATTERN PID: until FILE has a line matching PATTERN (grep -E),
# PID has exited, or 60 s have passed.
await_line() {
  for _ in $(seq 600); do
    grep -qE "$2" "$1" 2>/dev/null && return
    kill -0 "$3" 2>/dev/null || return
    sleep 0.1
  done
}
# Past the run's start: a progress line at t >= 3 s.
into_run='t = *[3-9]\.[0-9]* s of'
if [[ $mode == reproduce ]]; then
  "$bin/formation" reproduce --out "$out/run" --trials 3 --runtime lockstep --domain "$domain" --no-figures \
    >"$out/run.log" 2>&1 &
  pid=$!
  await_line "$out/run.log" "trial 1 of 3 \(lockstep\) done" "$pid"
  sleep 1  # into the second trial's run
  kill -TERM "$pid"
  rc=0
  wait "$pid" || rc=$?
  left=$(pgrep -fc -- "--domain $domain " || true)
  cat "$out/run.log"
  /usr/bin/python3 - "$out" "$rc" "$left" <<'PY'
import os, sys
out, rc, left = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
log = open(f"{out}/run.log").read()
checks = [(rc == 130, f"formation reproduce exits 130 (exit code {rc})"),
          (left == 0, f"no process of its trial's run is left ({left} found)"),
          ("interrupted (SIGINT or SIGTERM) in trial 2 of 3" in log, "the message names the trial it stopped in"),
          (not os.path.exists(f"{out}/run/report.md"), "no report is written from the trials it did not finish")]
for ok, what in checks:
    print(("PASS " if ok else "FAIL ") + what)
sys.exit(0 if all(ok for ok, _ in checks) else 1)
PY
  exit
fi
if [[ $mode == hosts ]]; then
  "$bin/formation" run "$scenario" --host 1 --domain "$domain" --run-id "$run_id" --out "$out/host1" \
    >"$out/host1.log" 2>&1 &
  host1=$!
  "$bin/formation" run "$scenario" --host 0 --domain "$domain" --run-id "$run_id" --out "$out/run" \
    >"$out/run.log" 2>&1 &
  pid=$!
  for _ in $(seq 600); do
    [[ -n $(ls "$out/run/start" 2>/dev/null) ]] && break  # its processes are starting
    sleep 0.1
  done
  sleep 2
  kill -TERM "$pid"
  rc=0 host_rc=0
  wait "$pid" || rc=$?
  told=$SECONDS
  wait "$host1" || host_rc=$?
  host_after=$((SECONDS - told))
  left=$(pgrep -fc -- "--run $run_id" || true)
  cat "$out/run.log" "$out/host1.log"
  /usr/bin/python3 - "$out" "$rc" "$host_rc" "$host_after" "$left" <<'PY'
import os, sys
out, rc, host_rc, host_after, left = sys.argv[1], *map(int, sys.argv[2:6])
log, host_log = open(f"{out}/run.log").read(), open(f"{out}/host1.log").read()
checks = [(rc == 130, f"the leader's launcher exits 130 (exit code {rc})"),
          ("before the run's start" in log and "discovery: interrupted after" in log,
           "it says it was interrupted before the start, in discovery"),
          (host_rc != 0 and "its launcher was interrupted (SIGINT or SIGTERM) before the start" in host_log,
           f"host 1's launcher is told why (exit code {host_rc})"),
          (host_after <= 5, f"host 1's launcher ended {host_after} s after the leader's (at most 5)"),
          (left == 0, f"no process of the run is left on either host ({left} found)"),
          (not os.path.exists(f"{out}/run/summary.json"), "no summary of a run that never started")]
for ok, what in checks:
    print(("PASS " if ok else "FAIL ") + what)
sys.exit(0 if all(ok for ok, _ in checks) else 1)
PY
  exit
fi
if [[ $mode == testbed ]]; then
  TESTBED_TAG=$tag FORMATION_BIN=$bin "$src/deploy/testbed/netns_run.sh" "$scenario" --time-scale 1 \
    --domain "$domain" --run-id "$run_id" --out "$out/run" >"$out/run.log" 2>&1 &
else
  "$bin/formation" run "$scenario" --time-scale 1 --domain "$domain" --run-id "$run_id" --out "$out/run" \
    >"$out/run.log" 2>&1 &
fi
pid=$!
await_line "$out/run.log" "$into_run" "$pid"
signalled=$SECONDS
kill -TERM "$pid"
rc=0
wait "$pid" || rc=$?
stopped_after=$((SECONDS - signalled))
left=$(pgrep -fc -- "--run $run_id" || true)
namespaces=$(ip netns list 2>/dev/null | grep -c "^fm$tag-" || true)
cat "$out/run.log"
if [[ $mode == launcher ]]; then
  # Killed outright (SIGKILL, the OOM killer): no launcher to stop them, so the processes must stop themselves.
  killed_id=$(printf '7e58%04x' "$domain")
  "$bin/formation" run "$scenario" --time-scale 1 --domain "$domain" --run-id "$killed_id" --out "$out/killed" \
    >"$out/killed.log" 2>&1 &
  pid=$!
  await_line "$out/killed.log" "$into_run" "$pid"
  kill -KILL "$pid"
  wait "$pid" || true
  for _ in $(seq 100); do
    pgrep -f -- "--run $killed_id" >/dev/null || break
    sleep 0.1
  done
  pgrep -fc -- "--run $killed_id" >"$out/killed_left" || true
  pkill -KILL -f -- "--run $killed_id" || true
fi

/usr/bin/python3 - "$out" "$rc" "$stopped_after" "$left" "$namespaces" "$mode" <<'PY'
import json, os, sys
out, rc, stopped_after, left, namespaces, mode = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
failed = []
def check(ok, what):
    print(("PASS " if ok else "FAIL ") + what)
    if not ok:
        failed.append(what)

check(rc == 130, f"the launcher exits 130 (exit code {rc})")
check(stopped_after <= 15, f"it stopped within {stopped_after} s of the signal (at most 15)")
check(left == 0, f"no process of the run is left ({left} found)")
if mode == "testbed":
    check(namespaces == 0, f"the testbed's network namespaces are gone ({namespaces} left)")
path = f"{out}/run/summary.json"
check(os.path.exists(path), "summary.json is written")
if os.path.exists(path):
    s = json.load(open(path))
    at = s.get("interrupted_at")
    check(s.get("verdict") == "interrupted", f"verdict {s.get('verdict')!r} (interrupted)")
    check(at is not None and 2.0 <= at < 40.0, f"interrupted_at {at} s: inside the 40 s run, past its start")
    reasons = s.get("verdict_reasons", [])
    check(bool(reasons) and reasons[0].startswith("interrupted at t = "),
          "the first reason says when it was interrupted: " + (reasons[0] if reasons else "none"))
    check(s.get("record_complete") is True, "the record holds every sample the processes published before the stop")
    # Figures over the part run: the steps due then, not the scenario's.
    check(at is not None and abs(s.get("steps_expected", 0) / 2 - at / s["tc"]) <= 2,
          f"steps_expected {s.get('steps_expected')} covers the {at} s run (2 followers)")
    # A loaded machine may miss frames; those of steps the run never reached are not counted.
    steps_run = s.get("steps_expected", 0) // 2
    cams = [r for r in reasons[1:] if r.startswith("vision")]
    check(all(f" of {steps_run} frames" in r for r in cams),
          f"a camera is judged against the {steps_run} steps that ran: " + ("; ".join(cams) if cams else "none short"))
if mode == "launcher":
    log = open(f"{out}/killed.log").read()
    killed_left = int(open(f"{out}/killed_left").read())
    check(killed_left == 0, f"SIGKILL: the launcher's processes stop with it ({killed_left} left after 10 s)")
    check(os.path.getsize(f"{out}/killed/record.pb") > 0 if os.path.exists(f"{out}/killed/record.pb") else False,
          "SIGKILL: the record of the part that ran is on disk")
sys.exit(1 if failed else 0)
PY
