#!/usr/bin/env bash
# Security (unsecured run): a rogue node that knows the run id and the
# documented header commands robot 1 from t = 10 s, as the estimator would.
# The executor's command gate refuses every rogue command (counted as foreign,
# reported as security events), stops robot 1 within 3 Tc of the conflict and
# keeps it stopped while the rogue goes on; the run ends degraded (exit code 3)
# naming the security events.
# Usage: rogue_command_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -uo pipefail
bin=$1 src=$2 domain=$3 out=$4
rm -rf "$out"
scenario="$src/deploy/scenarios/paper_simulation.pbtxt"
"$bin/formation" run "$scenario" --time-scale 2 --domain "$domain" --out "$out" \
  --extra "formation_badactor --rogue-robot 1 --rogue-from 10"
rc=$?
/usr/bin/python3 - "$out" "$rc" "$src/tests/integration" <<'PY'
import csv, json, math, re, sys
out, rc = sys.argv[1], int(sys.argv[2])
sys.path.insert(0, sys.argv[3])
from checks import Checks
check = Checks()
s = json.load(open(f"{out}/summary.json"))
tc = s["tc"]
ex1 = s["health"]["executor1"]
log = open(f"{out}/logs/extra0-formation_badactor.log").read()
sent = int(re.search(r"badactor: (\d+) rogue commands", log).group(1))
check(sent > 1000, f"the rogue sent {sent} plausible commands to robot 1")
check(ex1["foreign"] >= 0.99 * sent, f"executor1 refused them as foreign: {ex1['foreign']} of {sent}")
check(ex1["security_events"] >= 2, f"executor1 reported a second source and a conflict: {ex1['security_events']} security events")
elog = open(f"{out}/logs/executor1.log").read()
check("two command sources" in elog and "not the run's estimator" in elog, "executor1's log names the conflict and the stranger")
poses = [r for r in csv.DictReader(open(f"{out}/poses.csv")) if r["robot"] == "1"]
xy = {round(float(r["t"]) / tc): (float(r["x"]), float(r["y"]), float(r["theta"])) for r in poses}
first = round(10.0 / tc)
moved_before = math.dist(xy[first - 200][:2], xy[first][:2])
check(moved_before > 0.05, f"robot 1 moved before the rogue came ({moved_before:.3f} m in 2 s)")
# From the executor's detection, the rogue's first command's arrival: the
# rogue sends from 10 s, but its first sample to executor1 can come late (the
# shared-memory port it opens blocks its writer about 1/3 s of wall time).
m = re.search(r"two command sources at t = ([0-9.]+) s", elog)
seen = float(m.group(1)) if m else math.inf
check(10.0 <= seen < 30.0, f"executor1 saw the rogue's first command at t = {seen:.3f} s ({seen - 10.0:.3f} s after it was sent)")
# Stopped from 3 Tc after the conflict to the end (the rogue never stops).
stop = (round(seen / tc) if m else first) + 3 + 1
steps = sorted(k for k in xy if k >= stop)
drift = max(math.dist(xy[k][:2], xy[stop][:2]) for k in steps)
turn = max(abs(xy[k][2] - xy[stop][2]) for k in steps)
check(drift < 1e-9 and turn < 1e-9, f"robot 1 stopped within 3 Tc and stayed stopped: moved {drift:.2e} m, turned {turn:.2e} rad after t = {stop * tc:.2f} s")
est = s["lossless"]["estimator"]
check(est["published"] == est["recorded"] and est.get("extra", 0) == sent,
      f"the record holds every command of the estimator ({est['recorded']} of {est['published']}) and the rogue's as extras ({est.get('extra', 0)})")
others = s["health"]["executor2"]
check(others["foreign"] == 0 and others["security_events"] == 0, "robot 2 saw nothing of it")
check(s["verdict"] == "degraded" and any("security events" in r for r in s["verdict_reasons"]),
      f"verdict degraded with the security events: {s['verdict_reasons']}")
check(rc == 3, f"formation run exited 3 (degraded): {rc}")
check.exit()
PY
