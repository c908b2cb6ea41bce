#!/usr/bin/env bash
# Soak (label soak, not in the CI suite): the paper's leader looped for 10
# minutes of wall time with four followers (deploy/scenarios/soak_q4.pbtxt),
# in real time. Checks: every step recorded, the record lossless, every
# process's resident memory flat (end within 10 % + 4 MiB of its start, sampled
# from t = 10 s), missed deadlines not growing (the last quarter of the run has
# at most twice the first's, plus 0.1 % of its steps), the formation held.
# Prints the figures. Usage: soak_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
formation_run "$bin/formation" run "$src/deploy/scenarios/soak_q4.pbtxt" --time-scale 1 --domain "$domain" --out "$out"
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" <<'PY'
import json, sys
r = json.load(open(f"{sys.argv[1]}/summary.json"))
from checks import Checks
check = Checks()
check(r["follower_steps"] == r["steps_expected"], f"all steps recorded ({r['follower_steps']}/{r['steps_expected']})")
check(r["record_complete"], "record lossless")
for name, res in sorted(r["resources"].items()):
    a, b = res.get("rss_start_mib"), res.get("rss_end_mib")
    check(a is not None and b is not None and b <= 1.1 * a + 4.0,
          f"{name}: resident memory {a:.1f} -> {b:.1f} MiB (peak {res['peak_rss_mib']:.1f})")
steps_quarter = r["steps_expected"] / 4 / 4  # per process, per quarter (q = 4 followers)
for name, q in sorted(r["missed_deadlines_by_quarter"].items()):
    check(q[3] <= 2 * q[0] + 0.001 * steps_quarter, f"{name}: missed deadlines by quarter {q}")
c = r["phases"]["curved"]["rho_error_mean_abs"]
check(c < 0.02, f"formation held: curved range error {c:.4f} m")
check.exit()
PY
