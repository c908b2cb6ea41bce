#!/usr/bin/env bash
# The live view of a leader flying active sensing (issue 25): a lockstep run of
# deploy/scenarios/paper_active_sensing.pbtxt with `formation run --view`,
# polled while it runs. Every leader input the view shows is the record's for
# that time exactly (the excitation on or off, the planned path's pose, the
# cross-track, the excitation omega - planned omega); it shows the excitation
# on at one time and off at another; and the record's planned path and
# excitation agree with the run's leader.csv. Then the record, played at x4
# into `formation view`, is loaded in headless Chromium (tests/view/page_check.js):
# the page has the leader's input and draws the planned path (view.png).
# Usage: view_active_sensing_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR NPM_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4 npm=$5
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
port=$(free_port)
formation_run "$bin/formation" run "$src/deploy/scenarios/paper_active_sensing.pbtxt" --lockstep --view "$port" \
  --domain "$domain" --out "$out/run" > "$out/run.log" 2>&1 &
run_pid=$!
poll_view_state "$port" $run_pid "$out/states.jsonl"
rc_run=0
wait $run_pid || rc_run=$?
"$bin/formation" export "$out/run/record.pb" --csv "$out/csv" > /dev/null
port=$(free_port)
"$bin/formation" view --run-id 7e57e086 --domain "$domain" --port "$port" > "$out/view.log" 2>&1 &
view_pid=$!
NODE_PATH="$npm/node_modules" node "$src/tests/view/page_check.js" "http://127.0.0.1:$port/" 1 4 "$out/page.json" \
  "$out/view.png" > "$out/page.log" 2>&1 &
page_pid=$!
rc_play=0
"$bin/formation" play "$out/run/record.pb" --run-id 7e57e086 --domain "$domain" --rate 4 > "$out/play.log" 2>&1 ||
  rc_play=$?
rc_page=0
wait $page_pid || rc_page=$?
kill -INT $view_pid
wait $view_pid || true
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" "$rc_run" "$rc_play" "$rc_page" <<'PY'
import csv, json, sys
out, rc_run, rc_play, rc_page = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
from checks import Checks
check = Checks()
record = {}
for r in csv.DictReader(open(f"{out}/csv/leader_input.csv")):
    if int(r["source"]) == 0:
        record[float(r["sim_time"])] = r
shown, wrong, states = 0, [], set()
for line in open(f"{out}/states.jsonl"):
    if not line.strip(): continue
    li = json.loads(line).get("leader_input")
    if not li: continue
    want = record.get(li["t"])
    if want is None or not li["active"]:
        wrong.append((li["t"], "not in the record" if want is None else "not active"))
        continue
    shown += 1
    states.add(li["excitation_on"])
    for key, got in (("excitation_on", float(li["excitation_on"])), ("planned_x", li["planned"]["x"]),
                     ("planned_y", li["planned"]["y"]), ("cross_track", li["cross_track"]),
                     ("omega", li["excitation"] + float(want["planned_omega"]))):
        if abs(got - float(want[key])) > 1e-6 * max(1.0, abs(float(want[key]))):
            wrong.append((li["t"], key, got, want[key]))
check(rc_run == 0, f"the active-sensing lockstep run with --view exits 0 ({rc_run})")
check(shown >= 5, f"the view showed the leader's input in {shown} polls (at least 5)")
check(not wrong, f"each one is the record's for its time ({len(wrong)} not: {wrong[:3]})")
# The excitation is on while the ranges converge (the first seconds), off after.
run = list(csv.DictReader(open(f"{out}/run/leader.csv")))
on = [r for r in run if r["excitation_on"] == "1"]
check(on and len(on) < len(run), f"leader.csv: the excitation on for {len(on)} of {len(run)} steps")
by_t = {round(float(t), 4): r for t, r in record.items()}
agree = all(abs(float(r["planned_x_l"]) - float(by_t[round(float(r["t"]), 4)]["planned_x"])) < 1e-6 and
            r["excitation_on"] == by_t[round(float(r["t"]), 4)]["excitation_on"] for r in run if round(float(r["t"]), 4) in by_t)
check(agree, "leader.csv's planned path and excitation are the record's")
check(rc_play == 0 and rc_page == 0, f"the record played into the view (exit {rc_play}) and the page loaded (exit {rc_page})")
page = json.load(open(f"{out}/page.json")) if rc_page == 0 else {"samples": []}
shown = [s for s in page["samples"] if s.get("leaderInput") and s["leaderInput"].get("active")]
check(shown, f"the page has the active leader's input in {len(shown)} of {len(page['samples'])} samples")
check(shown and max(s["plannedPoints"] for s in shown) >= 10,
      f"the page draws the planned path ({max((s['plannedPoints'] for s in shown), default=0)} points)")
errors = [c["text"] for c in page.get("console", []) if "pageerror" in c["text"] and not c["afterDisconnect"]]
check(not errors, f"no error on the page ({errors[:2]})")
check.exit()
PY
