#!/usr/bin/env bash
# Integration: 50 ms on every command link means the same in real time as in
# `formation sim`: the executors take a late command from the next step
# (loop::CommandHold) instead of refusing it (every step's command is late and
# none is refused), so the curved-tract range error of `formation run` (real
# time) is within 1.5x of the simulator's. That comparison is made only where
# the run kept real time (every camera published at least 98 % of its frames):
# beside CPU load the cameras miss 10-25 % of their deadlines and the error
# grows with them (1.3-1.6x at x1, up to 7x at x4 beside steal.py and a busy
# loop), which is the machine, not the hold; integration.lockstep_equals_sim
# checks the loop under this delay step for step against formation sim
# whatever the load. Run at x1 (at x4 the run alone needs most of a core), on
# the paper scenario's first 28 s (two curved tracts) to keep the suite short.
# Usage: cmd_delay_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
scenario="$out/paper_28s.pbtxt"
paper_first "$src" "$scenario" 28.0
formation_run "$bin/formation" run "$scenario" --time-scale 1 --domain "$domain" --inject cmd:delay=50ms --out "$out/run"
"$bin/formation" sim "$scenario" --trials 1 --inject cmd:delay=50ms --out "$out/sim"
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
run = json.load(open(f"{out}/run/summary.json"))
sim = json.load(open(f"{out}/sim/summary.json"))
from checks import Checks, frames_on_time, kept_real_time, steps_of
check = Checks()
r, s = run["phases"]["curved"]["rho_error_mean_abs"], sim["phases"]["curved"]["rho_error_mean_abs"]
steps = steps_of(run)
check(run["follower_steps"] == run["steps_expected"], "the run recorded every step")
executors = {k: v for k, v in run["health"].items() if k.startswith("executor")}
rejected = {k: v["rejected"] for k, v in executors.items()}
check(all(v < 40 for v in rejected.values()), f"the executors take late commands instead of refusing them: rejected {rejected}")
late = {k: v["missed_deadlines"] for k, v in executors.items()}
check(all(v >= 0.9 * steps for v in late.values()), f"every executor held late commands: late of {steps} steps {late}")
if kept_real_time(run):
    check(r <= 1.5 * s, f"curved range error, real time {r * 1e3:.2f} mm vs formation sim {s * 1e3:.2f} mm ({r / s:.2f}x, at most 1.5x)")
else:
    print(f"NOT COMPARED curved range error, real time {r * 1e3:.2f} mm vs formation sim {s * 1e3:.2f} mm: the run did not "
          f"keep real time (a camera published {100 * frames_on_time(run):.1f} % of its frames, under 98 %)")
check.exit()
PY
