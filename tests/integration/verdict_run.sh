#!/usr/bin/env bash
# The verdict tells the truth: a run whose cameras lose 30 % of their frames on
# the way to the estimator (--inject obs:drop=0.3) ends degraded, with the
# follower-steps the filters only predicted among the reasons, in summary.json and on stdout,
# and formation run exits 3 (README: exit codes). (A clean run's ok verdict:
# integration.two_runs_one_domain, whose runs must all end ok.)
# Usage: verdict_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -uo pipefail
bin=$1 src=$2 domain=$3 out=$4
rm -rf "$out" && mkdir -p "$out"
"$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --time-scale 2 --domain "$domain" \
  --inject obs:drop=0.3 --out "$out/run" > "$out/run.log" 2>&1
rc=$?
tail -n 8 "$out/run.log"
/usr/bin/python3 - "$out" "$rc" "$src/tests/integration" <<'PY'
import json, re, sys
out, rc = sys.argv[1], int(sys.argv[2])
sys.path.insert(0, sys.argv[3])
from checks import Checks
check = Checks()
s = json.load(open(f"{out}/run/summary.json"))
log = open(f"{out}/run.log").read()
check(rc == 3, f"formation run exited 3 (degraded): {rc}")
check(s["verdict"] == "degraded", f"summary.json verdict: {s['verdict']}")
missed = [r for r in s["verdict_reasons"] if "without a fresh frame pair" in r]
check(len(missed) == 1, f"the reasons name the follower-steps without frames: {s['verdict_reasons']}")
m = re.search(r"estimator: (\d+) of 8000 follower-steps", missed[0]) if missed else None
# Each frame of a pair lost with p = 0.3: about half the follower-steps have no pair (at most 65 %
# measured). A loaded machine's cameras also miss frames of their own (68-70 % published beside a
# build): the steps with a pair shrink in proportion to the frames the leader's and each follower's
# camera published.
published = {j: s["health"][f"vision{j}"]["published"] / 4000 for j in (0, 1, 2)}
upper = 1 - (1 - 0.65) * published[0] * (published[1] + published[2]) / 2
check(m and 0.35 * 8000 < int(m.group(1)) < upper * 8000,
      f"about half the follower-steps lack a frame pair: {m.group(1) if m else '-'} of 8000 (at most {upper:.0%}: "
      f"the cameras published {', '.join(f'{v:.0%}' for v in published.values())} of their frames)")
causes = s["verdict_causes"]
check([c["text"] for c in causes] == s["verdict_reasons"] and
      [c for c in causes if c["kind"] == "frames_unfused" and not c["timing"]] != [],
      f"verdict_causes give each reason its kind, the frame pairs lost as frames_unfused, not timing "
      f"(the run injects the loss): {causes}")
check(s["verdict_timing_only"] is False, f"verdict_timing_only: {s['verdict_timing_only']} (false: a loss injected)")
check("verdict: DEGRADED (exit code 3)" in log and all(f"  - {r}" in log for r in s["verdict_reasons"]),
      "stdout gives the verdict and every reason")
progress = re.findall(r"estimator missed ([0-9.]+) %, frames ([0-9.]+) %", log)
check(len(progress) >= 3, f"the progress lines showed the live miss and frame rates while it ran: {progress[:4]}")
check.exit()
PY
