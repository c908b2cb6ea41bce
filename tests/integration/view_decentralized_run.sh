#!/usr/bin/env bash
# The live view of a decentralized run (issue 24): a lockstep run of the
# paper's simulation with each follower's loop on its own host and
# `formation run --view`; polled while it runs, the view shows both
# followers' estimates (each written by its own host's estimator<j>), every
# one of them exactly the record's for that follower and time, with the range
# error from the truth, and the health of the leader's host's estimator and of
# estimator1 and estimator2, alive.
# Usage: view_decentralized_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
port=$(free_port)
formation_run "$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --architecture decentralized \
  --lockstep --view "$port" --domain "$domain" --out "$out/run" > "$out/run.log" 2>&1 &
run_pid=$!
# Every 0.1 s: the lockstep run steps for only about 5 s of wall time on a
# quiet machine (1731 follower-steps/s), which at 0.2 s gave 19 polls with
# estimates, one short of the check's 20 (a clean-clone CI run, 2026-12-25).
poll_view_state "$port" $run_pid "$out/states.jsonl" 0.1
rc_run=0
wait $run_pid || rc_run=$?
"$bin/formation" export "$out/run/record.pb" --csv "$out/csv" > /dev/null
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" "$rc_run" <<'PY'
import csv, json, math, sys
out, rc_run = sys.argv[1], int(sys.argv[2])
from checks import Checks
check = Checks()
record = {(int(r["follower"]), float(r["sim_time"])): (int(r["source"]), float(r["rho"]))
          for r in csv.DictReader(open(f"{out}/csv/estimate.csv"))}
shown = {1: 0, 2: 0}
missing, worst, sources, errors, health = 0, 0.0, set(), [], {}
for line in open(f"{out}/states.jsonl"):
    if not line.strip(): continue
    state = json.loads(line)
    for e in state["estimates"]:
        want = record.get((e["follower"], e["t"]))
        if want is None:
            missing += 1
            continue
        shown[e["follower"]] = shown.get(e["follower"], 0) + 1
        sources.add((e["follower"], want[0]))
        worst = max(worst, abs(e["rho"] - want[1]))
        if e["t"] > 10.0 and e["range_error"] is not None: errors.append(abs(e["range_error"]))
    for p in state["processes"]:
        health[p["topic"]] = health.get(p["topic"], False) or p["alive"]
check(rc_run == 0, f"the decentralized lockstep run with --view exits 0 ({rc_run})")
check(all(n >= 20 for n in shown.values()), f"the view showed both followers' estimates ({shown} polls)")
check(missing == 0 and worst == 0.0, f"each estimate shown is the record's, exactly ({missing} not in the record, worst {worst})")
check(sources == {(1, 1), (2, 2)}, f"each follower's estimate is its own host's (follower, source): {sorted(sources)}")
check(errors and max(errors) < 0.05 and not any(math.isnan(x) for x in errors),
      f"the range error from the truth is shown (after 10 s, worst {max(errors) if errors else float('nan'):.4f} m)")
for topic in ("formation/health/estimator", "formation/health/estimator1", "formation/health/estimator2"):
    check(health.get(topic, False), f"{topic} shown alive")
check.exit()
PY
