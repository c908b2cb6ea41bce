#!/usr/bin/env bash
# formation play into formation_view: a lockstep run of the paper's simulation
# is recorded; the view joins the played run by its id (formation view) and,
# polled while the record plays at x4, shows every robot at exactly the pose
# the record has for that robot and time; a file that is no record is
# refused naming it; and `formation run --view` on the port the view holds is
# refused before any process starts, naming the port.
# Usage: view_play_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
formation_run "$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --lockstep --run-id 7e57e001 \
  --domain "$domain" --out "$out/run" > "$out/run.log" 2>&1
"$bin/formation" export "$out/run/record.pb" --csv "$out/csv" > /dev/null
port=$(free_port)
play_id=7e57e002
"$bin/formation" view --run-id $play_id --domain "$domain" --port "$port" > "$out/view.log" 2>&1 &
view_pid=$!
for _ in $(seq 1 100); do curl -sf "http://127.0.0.1:$port/state.json" > /dev/null 2>&1 && break; sleep 0.1; done
rc_taken=0
"$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --view "$port" --domain "$domain" \
  --out "$out/taken" > "$out/taken.log" 2>&1 || rc_taken=$?
"$bin/formation" play "$out/run/record.pb" --run-id $play_id --domain "$domain" --rate 4 > "$out/play.log" 2>&1 &
play_pid=$!
poll_view_state "$port" $play_pid "$out/states.jsonl"
rc_play=0
wait $play_pid || rc_play=$?
kill -INT $view_pid
wait $view_pid || true
head -c 1000 /dev/urandom > "$out/garbage.pb"
rc_garbage=0
"$bin/formation" play "$out/garbage.pb" --domain "$domain" --wait 0 > "$out/garbage.log" 2>&1 || rc_garbage=$?
cat "$out/play.log" "$out/garbage.log"
/usr/bin/python3 - "$out" "$rc_play" "$rc_garbage" "$rc_taken" "$port" <<'PY'
import csv, json, os, sys
out, rc_play, rc_garbage, rc_taken, port = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
fails = []
def check(ok, what):
    print(("PASS " if ok else "FAIL ") + what)
    if not ok: fails.append(what)
record = {(int(r["robot"]), float(r["sim_time"])): (float(r["x"]), float(r["y"]), float(r["theta"]))
          for r in csv.DictReader(open(f"{out}/csv/pose.csv"))}
shown, worst, missing, times = 0, 0.0, 0, set()
for line in open(f"{out}/states.jsonl"):
    if not line.strip(): continue
    for r in json.loads(line)["robots"]:
        want = record.get((r["id"], r["t"]))
        if want is None:
            missing += 1
            continue
        shown += 1
        times.add(r["t"])
        worst = max(worst, abs(r["x"] - want[0]), abs(r["y"] - want[1]), abs(r["theta"] - want[2]))
check(rc_play == 0, f"formation play exits 0 ({rc_play})")
check(shown >= 3 * 30 and len(times) >= 30, f"the view showed the played run ({shown} poses at {len(times)} times)")
check(missing == 0 and worst == 0.0, f"every pose shown is the record's, exactly ({missing} not in the record, worst {worst})")
g = open(f"{out}/garbage.log").read()
check(rc_garbage == 1 and "garbage.pb" in g, f"a file that is no record is refused naming it (exit {rc_garbage}): {g.strip()[:120]}")
t = open(f"{out}/taken.log").read()
check(rc_taken == 1 and f"--view {port}" in t and not os.path.exists(f"{out}/taken/logs"),
      f"formation run --view on a port in use is refused before anything starts (exit {rc_taken}): {t.strip()[:140]}")
sys.exit(1 if fails else 0)
PY
