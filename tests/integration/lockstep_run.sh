#!/usr/bin/env bash
# Integration: one implementation, two runtimes. Each case runs the same
# scenario, seed and faults as separate processes over Fast DDS in lockstep
# (`formation run --lockstep`) and in one process (`formation sim --trials 1`),
# and checks that the two states.csv are equal to 1e-9 in every column (one case
# with wheel slip: the executors and the simulator draw the same process noise;
# two decentralized, each follower's loop in an estimator on its own host, one
# with delay and loss on the leader camera's frames and u_L and the followers'
# hosts holding their robots when u_L or the leader camera is silent for 3 Tc; two with active
# sensing, the leader's excitation computed from the filters in the estimator
# as in the simulator, decentralized from the estimates the followers' hosts
# publish), and the two leader.csv likewise; it prints the
# lockstep loop's follower-steps per second.
# Usage: lockstep_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
# The paper's scenario with wheel slip on every robot (process noise drawn by
# the executors and by the simulator alike).
cp "$src/deploy/scenarios/paper_simulation.pbtxt" "$out/paper_slip.pbtxt"
echo 'plant { velocity_noise_sd: [0.004, 0.003] }' >> "$out/paper_slip.pbtxt"
# ... and with the decentralized holds on (limits.leader_input_timeout, leader_camera_timeout, off by default).
with_leader_holds "$src" "$out/paper_hold.pbtxt" leader_input leader_camera
cases=(
  "paper|paper_simulation.pbtxt|"
  "wedge8|wedge8.pbtxt|"
  "eta_delay|paper_simulation.pbtxt|--inject eta:delay=50ms"
  "cmd_delay_drop|paper_simulation.pbtxt|--inject cmd:delay=30ms:drop=0.1"
  "delay_aware|paper_simulation.pbtxt|--inject eta:delay=50ms:jitter=10ms --estimator delay-aware"
  "wheel_slip|$out/paper_slip.pbtxt|"
  "executor_down|paper_simulation.pbtxt|--inject executor:follower=2:drop=1:from=6.5s:until=7.5s"
  "decentralized|paper_simulation.pbtxt|--architecture decentralized"
  "decentralized_delay|$out/paper_hold.pbtxt|--architecture decentralized --inject xi:delay=30ms:drop=0.1 --inject leader_input:delay=20ms:drop=0.1 --estimator delay-aware"
  "active_sensing|paper_active_sensing.pbtxt|"
  "active_sensing_decentralized|paper_active_sensing.pbtxt|--architecture decentralized"
)
for c in "${cases[@]}"; do
  IFS='|' read -r name scenario args <<<"$c"
  [[ $scenario == */* ]] || scenario="$src/deploy/scenarios/$scenario"
  # shellcheck disable=SC2086 # the case's options are words
  formation_run "$bin/formation" run "$scenario" --lockstep --seed 7 --domain "$domain" \
    --out "$out/$name/lockstep" $args > "$out/$name.run.log" 2>&1 || { tail -20 "$out/$name.run.log"; exit 1; }
  # shellcheck disable=SC2086
  "$bin/formation" sim "$scenario" --trials 1 --seed 7 --out "$out/$name/sim" $args \
    > "$out/$name.sim.log"
done
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" "${cases[@]}" <<'PY'
import csv, json, math, sys
out, cases = sys.argv[1], [c.split("|")[0] for c in sys.argv[2:]]
from checks import Checks
check = Checks()
for name in cases:
    summary = json.load(open(f"{out}/{name}/lockstep/summary.json"))
    rate = summary["follower_steps"] / summary["run_wall_seconds"] if summary.get("run_wall_seconds") else float("nan")
    # states.csv: the followers; leader.csv: the leader's command, plan and excitation.
    for table in ("states", "leader"):
        run = list(csv.DictReader(open(f"{out}/{name}/lockstep/{table}.csv")))
        sim = list(csv.DictReader(open(f"{out}/{name}/sim/{table}.csv")))
        worst, where = 0.0, None
        for a, b in zip(run, sim):
            for k, x in a.items():
                y = b[k]
                d = 0.0 if x == y else (abs(float(x) - float(y)) if x and y else math.inf)
                if d > worst:
                    worst, where = d, f"{k} at t = {a['t']} s" + (f", follower {a['follower']}" if "follower" in a else "") + f": {x} vs {y}"
        check(len(run) == len(sim) and len(run) > 0 and worst <= 1e-9,
              f"{name}: lockstep {table}.csv equals formation sim's ({len(run)} rows, largest difference {worst:.3g}"
              + (f", {where}" if where else "") + f"); {rate:.0f} follower-steps/s")
    if name == "decentralized_delay":
        sim = json.load(open(f"{out}/{name}/sim/summary.json"))
        why = [e["why"] for e in sim["events_trial1"] if e["kind"] == "held"]
        for stream in ("leader input silent", "leader camera silent"):
            check(why.count(stream) > 0, f"{name}: the followers' hosts held their robots {why.count(stream)} times "
                  f"for the {stream} ({sim['robots']['followers_held']} holds in all; each hold is exercised)")
    if name.startswith("active_sensing"):
        on = [r["excitation_on"] == "1" for r in csv.DictReader(open(f"{out}/{name}/lockstep/leader.csv"))]
        check(any(on) and not all(on), f"{name}: the excitation is on for {sum(on)} of {len(on)} steps (some, not all)")
check.exit()
PY
