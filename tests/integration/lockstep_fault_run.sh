#!/usr/bin/env bash
# Fault tests in lockstep: a camera blacked out for a second (every frame it
# sends in [6.5, 7.5) s lost), or an executor down for one, as separate
# processes in lockstep and in `formation sim`. The estimator's logged events
# (lost and why, back with the range, settled) must be the simulator's,
# exactly: same steps, same ranges (1e-9).
#   follower2: follower 2's camera (eta): follower 2 alone is lost and back.
#   leader:    the leader's camera (xi): every follower is lost and back.
#   executor2: follower 2's executor down (fault.kill_executor's kill and
#              restart, machine-independent): follower 2 lost (executor
#              silent), its filter re-predicted stopped, back, settled.
#   executor0: the leader's executor down: every follower lost (leader
#              executor silent), each filter re-predicted with the leader
#              standing, back with the range within 3 cm, settled.
# Usage: lockstep_fault_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
scenario="$src/deploy/scenarios/paper_simulation.pbtxt"
declare -A faults=([follower2]="eta:follower=2:drop=1:from=6.5s:until=7.5s" [leader]="xi:drop=1:from=6.5s:until=7.5s"
                   [executor2]="executor:follower=2:drop=1:from=6.5s:until=7.5s"
                   [executor0]="executor:robot=0:drop=1:from=6.5s:until=7.5s")
for name in follower2 leader executor2 executor0; do
  formation_run "$bin/formation" run "$scenario" --lockstep --seed 5 --domain "$domain" --inject "${faults[$name]}" \
    --out "$out/$name/lockstep" > "$out/$name.run.log" 2>&1 || { tail -20 "$out/$name.run.log"; exit 1; }
  "$bin/formation" sim "$scenario" --trials 1 --seed 5 --inject "${faults[$name]}" --out "$out/$name/sim" \
    > "$out/$name.sim.log"
done
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" <<'PY'
import json, re, sys
out = sys.argv[1]
from checks import Checks
check = Checks()
num = r"(-?[0-9.e+-]+)"
patterns = {
    "lost": re.compile(rf"follower (\d+) lost at t = {num} s \(([a-z ]+)\)"),
    "back": re.compile(rf"follower (\d+) back at t = {num} s: filter re-initialised \(range kept at {num} m"),
    "settled": re.compile(rf"follower (\d+) range settled at t = {num} s \(sd {num} m of {num} m"),
    "settle_timed_out": re.compile(rf"follower (\d+) range not settled at t = {num} s \(sd {num} m of {num} m"),
}
def logged(path):
    events = []
    for line in open(path):
        for kind, p in patterns.items():
            m = p.search(line)
            if m:
                e = {"kind": kind, "follower": int(m[1]), "t": float(m[2])}
                if kind == "lost": e["why"] = m[3]
                if kind == "back": e["range"] = float(m[3])
                if kind in ("settled", "settle_timed_out"): e["range"] = float(m[4])
                events.append(e)
    return events
def same(a, b):
    return a["kind"] == b["kind"] and a["follower"] == b["follower"] and abs(a["t"] - b["t"]) <= 1e-9 and \
        ("range" not in a or abs(a["range"] - b["range"]) <= 1e-9) and a.get("why") == b.get("why")
why = {"follower2": "camera silent", "leader": "camera silent", "executor2": "executor silent",
       "executor0": "leader executor silent"}
for name, followers in (("follower2", [2]), ("leader", [1, 2]), ("executor2", [2]), ("executor0", [1, 2])):
    run = logged(f"{out}/{name}/lockstep/logs/estimator.log")
    sim = [e for e in json.load(open(f"{out}/{name}/sim/summary.json"))["events_trial1"]
           if e["kind"] in patterns]
    check(len(run) == len(sim) and all(same(a, b) for a, b in zip(run, sim)),
          f"{name}: the lockstep estimator's events are the simulator's: {len(run)} logged, {len(sim)} simulated")
    for f in followers:
        kinds = [e["kind"] for e in sim if e["follower"] == f]
        check(kinds[:2] == ["lost", "back"] and len(kinds) == 3 and kinds[2] in ("settled", "settle_timed_out"),
              f"{name}: follower {f} lost, back, then settles: {kinds}")
        lost = next((e for e in sim if e["follower"] == f and e["kind"] == "lost"), {})
        check(lost.get("why") == why[name], f"{name}: follower {f} lost as '{why[name]}' ({lost.get('why')})")
        back = next((e for e in sim if e["follower"] == f and e["kind"] == "back"), None)
        check(back is not None and abs(back["range"] - back["true_range"]) < 0.03,
              f"{name}: follower {f} back with its range kept within 3 cm of the truth"
              + (f" ({back['range']:.4f} m, true {back['true_range']:.4f} m)" if back else ""))
    others = [e for e in sim if e["follower"] not in followers]
    check(not others, f"{name}: no other follower lost ({len(others)} events)")
check.exit()
PY
