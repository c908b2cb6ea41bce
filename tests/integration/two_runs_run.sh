#!/usr/bin/env bash
# Isolation: two runs of the paper scenario on one DDS domain, started 0.5 s
# apart, never see each other (each run its own partition): both end ok (or
# degraded only for deadlines missed beside load: checks.timing_only), each
# with its own 8000 follower-steps, no sample of the other, and its
# curved-tract range error within 1.5x of a lone run's (same seed) where both
# kept real time (checks.kept_real_time; beside load the comparison is printed,
# not judged).
# Usage: two_runs_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -uo pipefail
bin=$1 src=$2 domain=$3 out=$4
rm -rf "$out"
scenario="$src/deploy/scenarios/paper_simulation.pbtxt"
"$bin/formation" run "$scenario" --time-scale 0.5 --domain "$domain" --out "$out/lone" > "$out.lone.log" 2>&1
lone=$?
"$bin/formation" run "$scenario" --time-scale 0.5 --domain "$domain" --out "$out/a" > "$out.a.log" 2>&1 &
a=$!
sleep 0.5
"$bin/formation" run "$scenario" --time-scale 0.5 --domain "$domain" --out "$out/b" > "$out.b.log" 2>&1
rc_b=$?
wait $a
rc_a=$?
tail -n 12 "$out.a.log" "$out.b.log"
/usr/bin/python3 - "$out" "$lone" "$rc_a" "$rc_b" "$src/tests/integration" <<'PY'
import json, sys
out, lone_rc, rc_a, rc_b = sys.argv[1], *map(int, sys.argv[2:5])
sys.path.insert(0, sys.argv[5])
from checks import Checks, kept_real_time, timing_only
check = Checks()
lone = json.load(open(f"{out}/lone/summary.json"))
base = lone["phases"]["curved"]["rho_error_mean_abs"]
check(lone_rc in (0, 3) and timing_only(lone),
      f"the lone run: exit {lone_rc}, verdict {lone['verdict']} (ok or only deadlines missed) {lone['verdict_reasons']}")
runs = {name: json.load(open(f"{out}/{name}/summary.json")) for name in ("a", "b")}
check(runs["a"]["run_id"] != runs["b"]["run_id"], f"two run ids: {runs['a']['run_id']}, {runs['b']['run_id']}")
for (name, s), rc in zip(runs.items(), (rc_a, rc_b)):
    e = s["phases"]["curved"]["rho_error_mean_abs"]
    check(rc in (0, 3) and timing_only(s),
          f"run {name}: exit {rc}, verdict {s['verdict']} (ok or only deadlines missed) {s['verdict_reasons']}")
    check(s["follower_steps"] == s["steps_expected"] == 8000, f"run {name}: {s['follower_steps']} follower-steps of 8000")
    compared = f"run {name}: curved range error {e * 1e3:.2f} mm vs the lone run's {base * 1e3:.2f} mm ({e / base:.2f}x"
    if kept_real_time(lone) and kept_real_time(s):
        check(e <= 1.5 * base, compared + ", at most 1.5x)")
    else:
        print("NOT COMPARED " + compared + "): a run did not keep real time (its cameras under 98 % of their frames)")
    foreign = sum(h["foreign"] for h in s["health"].values()) + s.get("recorder_foreign", 0)
    check(foreign == 0, f"run {name}: no sample of the other run reached it ({foreign} refused)")
check.exit()
PY
