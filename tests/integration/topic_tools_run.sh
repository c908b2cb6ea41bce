#!/usr/bin/env bash
# formation topics / echo / hz beside a real-time run (the experiment's scenario
# at x4, 17.5 s): the tool joins by run id and domain, echo prints the samples
# asked for as JSON, hz finds the pose topic's 10 Hz of simulated time (Tc =
# 0.1 s) and about 40 per wall second at x4; list names the run's topics with
# their types, writers and readers; a topic of no run, or another
# run id, finds no writer and says so; and the run ends as it would without them.
# Usage: topic_tools_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
run_id=7e57a001
"$bin/formation" run "$src/deploy/scenarios/paper_experiment.pbtxt" --time-scale 4 --run-id $run_id \
  --domain "$domain" --out "$out/run" > "$out/run.log" 2>&1 &
run_pid=$!
sleep 6  # discovery and the start handshake
"$bin/formation" topics --run-id $run_id --domain "$domain" --duration 2 --json > "$out/list.json"
"$bin/formation" topics --run-id $run_id --domain "$domain" --duration 2 > "$out/list.txt"
"$bin/formation" hz formation/robot1/pose --run-id $run_id --domain "$domain" --duration 4 > "$out/hz.txt"
"$bin/formation" echo formation/estimate --run-id $run_id --domain "$domain" --count 3 --duration 5 \
  > "$out/echo.txt"
rc_other=0
"$bin/formation" echo formation/estimate --run-id 00000bad --domain "$domain" --duration 2 \
  > "$out/other.txt" 2>&1 || rc_other=$?
rc_bad=0
"$bin/formation" hz formation/nowhere --run-id $run_id --domain "$domain" > "$out/bad.txt" 2>&1 || rc_bad=$?
rc_run=0
wait $run_pid || rc_run=$?
cat "$out/list.txt" "$out/hz.txt" "$out/echo.txt" "$out/other.txt" "$out/bad.txt"
/usr/bin/python3 - "$out" "$rc_other" "$rc_bad" "$rc_run" <<'PY'
import json, re, sys
out, rc_other, rc_bad, rc_run = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
fails = []
def check(ok, what):
    print(("PASS " if ok else "FAIL ") + what)
    if not ok: fails.append(what)
topics = {t["topic"]: t for t in json.load(open(f"{out}/list.json"))}
pose = topics.get("formation/robot1/pose", {})
check(pose.get("type") == "formation::msg::RobotPose" and pose.get("writers") == 1 and pose.get("readers", 0) >= 2,
      f"list: formation/robot1/pose, its type, 1 writer and its readers ({pose})")
est = topics.get("formation/estimate", {})
check(est.get("writers") == 1 and all(t.startswith("formation/") for t in topics),
      f"list: the run's topics only ({len(topics)}), formation/estimate with its one writer")
hz = open(f"{out}/hz.txt").read()
m = re.search(r"([0-9.]+) per simulated second", hz)
check(m is not None and abs(float(m[1]) - 10.0) <= 0.2,
      f"hz: the pose's 10 per simulated second, within 2 % ({m[1] if m else hz.strip()})")
w = re.search(r"([0-9.]+) per wall second", hz)
check(w is not None and 25 < float(w[1]) < 50, f"hz: about 40 per wall second at x4 ({w[1] if w else '-'})")
lines = [json.loads(l) for l in open(f"{out}/echo.txt") if l.strip()]
check(len(lines) == 3 and all("rho" in l and "header" in l for l in lines), f"echo: 3 estimates as JSON ({len(lines)})")
check(rc_other == 1 and "no writer in run 00000bad" in open(f"{out}/other.txt").read(),
      "another run id: no writer, said so (exit 1)")
check(rc_bad == 1 and "not a topic of a run" in open(f"{out}/bad.txt").read(), "an unknown topic: refused naming the topics")
check(rc_run in (0, 3), f"the run ended (exit {rc_run})")
sys.exit(1 if fails else 0)
PY
