#!/usr/bin/env bash
# Security (secured run, one identity per process): a follower identity
# (executor2) tries to report executor 1's counters, and a camera identity
# (vision2) tries to command robot 2. DDS Security refuses the writer on
# executor 1's health topic and the camera's command writer; the heartbeats the
# forger sends on its own topic claiming node 1001 are refused by the summary
# (executor 1's counters are its own) and named in the verdict.
# Usage: security_forge_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -uo pipefail
bin=$1 src=$2 domain=$3 out=$4
rm -rf "$out" && mkdir -p "$out"
bash "$src/deploy/security/make_security.sh" "$out/security" 2 >/dev/null || exit 1
"$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --time-scale 1 --domain "$domain" --udp-only \
  --security "$out/security" --out "$out/run" \
  --extra "formation_badactor --identity executor2 --forge-health 1001" \
  --extra "formation_badactor --identity vision2 --rogue-robot 2" > "$out/run.log" 2>&1
rc=$?
tail -n 14 "$out/run.log"
/usr/bin/python3 - "$out" "$rc" "$src/tests/integration" <<'PY'
import json, sys
out, rc = sys.argv[1], int(sys.argv[2])
sys.path.insert(0, sys.argv[3])
from checks import Checks
check = Checks()
s = json.load(open(f"{out}/run/summary.json"))
forger = open(f"{out}/run/logs/extra0-formation_badactor.log").read()
camera = open(f"{out}/run/logs/extra1-formation_badactor.log").read()
check("no writer on formation/health/executor1" in forger and "refused" in forger,
      "DDS Security refused executor2's identity a writer on executor 1's health topic")
check("forging node 1001's heartbeats on formation/health/executor2" in forger,
      "the forger fell back to its own topic")
check("no command writer for robot 2" in camera, "DDS Security refused a camera identity a command writer")
ex1 = s["health"]["executor1"]
check(ex1["rejected"] != 777 and ex1["published"] == 4001,
      f"executor 1's counters are its own: published {ex1['published']}, rejected {ex1['rejected']}")
forged = [r for r in s["verdict_reasons"] if "formation/health/executor2 claimed another process" in r]
check(len(forged) == 1, f"the verdict names the forged heartbeats: {s['verdict_reasons']}")
check(s["health"]["executor2"]["foreign"] == 0, "no command but the estimator's reached robot 2")
check(s["follower_steps"] == s["steps_expected"], f"the run went on: {s['follower_steps']} follower-steps")
check(rc == 3, f"formation run exited 3 (degraded): {rc}")
check.exit()
PY
