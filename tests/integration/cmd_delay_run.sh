#!/usr/bin/env bash
# Integration: 50 ms on every command link means the same in real time as in
# `formation sim`: the executors take a late command from the next step
# (loop::CommandHold) instead of refusing it, so the curved-tract range error of
# `formation run` (real time, 4x) is within 1.5x of the simulator's.
# Usage: cmd_delay_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
scenario="$src/deploy/scenarios/paper_simulation.pbtxt"
formation_run "$bin/formation" run "$scenario" --time-scale 4 --domain "$domain" --inject cmd:delay=50ms --out "$out/run"
"$bin/formation" sim "$scenario" --trials 1 --inject cmd:delay=50ms --out "$out/sim"
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
run = json.load(open(f"{out}/run/summary.json"))
sim = json.load(open(f"{out}/sim/summary.json"))
from checks import Checks
check = Checks()
r, s = run["phases"]["curved"]["rho_error_mean_abs"], sim["phases"]["curved"]["rho_error_mean_abs"]
check(run["follower_steps"] == run["steps_expected"], "the run recorded every step")
check(r <= 1.5 * s, f"curved range error, real time {r * 1e3:.2f} mm vs formation sim {s * 1e3:.2f} mm ({r / s:.2f}x, at most 1.5x)")
rejected = {k: v["rejected"] for k, v in run["health"].items() if k.startswith("executor")}
check(all(v < 40 for v in rejected.values()), f"the executors take late commands instead of refusing them: rejected {rejected}")
check.exit()
PY
