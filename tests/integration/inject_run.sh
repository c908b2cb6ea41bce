#!/usr/bin/env bash
# Integration: the paper scenario as separate processes with 100 ms injected on
# every eta link (the followers' cameras -> the leader), once with the paper's
# fuse-on-arrival estimator and once delay-aware. Checks: both runs complete,
# the delay-aware one keeps the formation (curved range error within 5 mm) and
# does better than the naive one.
# Usage: inject_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
for est in naive delay-aware; do
  formation_run "$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --time-scale 1 --domain "$domain" \
    --out "$out/$est" --inject eta:delay=100ms --estimator "$est"
done
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
naive = json.load(open(f"{out}/naive/summary.json"))
aware = json.load(open(f"{out}/delay-aware/summary.json"))
from checks import Checks
check = Checks()
for name, r in (("naive", naive), ("delay-aware", aware)):
    check(r["follower_steps"] == r["steps_expected"], f"{name}: all steps recorded")
    check(r["inject"] == ["eta:delay=100ms"], f"{name}: the run records its injection")
n, a = naive["phases"]["curved"]["rho_error_mean_abs"], aware["phases"]["curved"]["rho_error_mean_abs"]
check(a <= 0.005, f"delay-aware keeps the formation: curved range error {a:.4f} m")
check(a < n, f"delay-aware better than naive: {a:.4f} m vs {n:.4f} m ({n / a:.1f}x)")
check.exit()
PY
