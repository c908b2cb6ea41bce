#!/usr/bin/env bash
# Integration: the paper scenario as separate processes over Fast DDS.
# Usage: distributed_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
# Checks: every control step recorded, the straight/curved det(Jbar) contrast,
# and formation reached on the curved tracts (within 2x of the in-process
# simulator's 15-trial figure, or 5 mm, whichever is larger).
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
rm -rf "$out"
"$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --time-scale 2 --domain "$domain" --out "$out/run"
"$bin/formation" sim "$src/deploy/scenarios/paper_simulation.pbtxt" --trials 15 --seed 1 --out "$out/sim" >/dev/null
/usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
run = json.load(open(f"{out}/run/summary.json"))
sim = json.load(open(f"{out}/sim/summary.json"))
ok = True
def check(cond, what):
    global ok
    print(("PASS " if cond else "FAIL ") + what)
    ok &= cond
check(run["follower_steps"] == run["steps_expected"], f"all steps recorded ({run['follower_steps']}/{run['steps_expected']})")
s, c = run["phases"]["straight"], run["phases"]["curved"]
check(s["det_j_median_abs"] < 0.1 * c["det_j_median_abs"], f"det J contrast {s['det_j_median_abs']:.4f} vs {c['det_j_median_abs']:.4f}")
ref = sim["phases"]["curved"]["rho_error_mean_abs"]
check(c["rho_error_mean_abs"] <= max(2 * ref, 0.005), f"curved range error {c['rho_error_mean_abs']:.4f} m (sim {ref:.4f} m)")
sys.exit(0 if ok else 1)
PY
