#!/usr/bin/env bash
# formation record info / export on a run's record (a lockstep run of the
# experiment's scenario): the counts info gives are the rows export writes,
# a record cut mid-entry is said to be truncated and still exported up to the
# cut, and a file that is not a record is refused naming it.
# Usage: record_tools_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
formation_run "$bin/formation" run "$src/deploy/scenarios/paper_experiment.pbtxt" --lockstep --seed 1 --domain "$domain" \
  --out "$out/run" > "$out/run.log" 2>&1 || { tail -20 "$out/run.log"; exit 1; }
rec="$out/run/record.pb"
"$bin/formation" record info "$rec" | tee "$out/info.txt"
"$bin/formation" record info "$rec" --json > "$out/info.json"
"$bin/formation" record export "$rec" --out "$out/csv"
size=$(stat -c %s "$rec")
head -c $((size - 7)) "$rec" > "$out/cut.pb"
"$bin/formation" record info "$out/cut.pb" > "$out/cut.txt"
"$bin/formation" record export "$out/cut.pb" --out "$out/cut_csv" 2> "$out/cut_export.err"
echo "not a record" > "$out/bogus.pb"
rc=0
"$bin/formation" record info "$out/bogus.pb" > "$out/bogus.txt" 2>&1 || rc=$?
/usr/bin/python3 - "$out" "$rc" <<'PY'
import json, sys
out, bogus_rc = sys.argv[1], int(sys.argv[2])
from pathlib import Path
fails = []
def check(ok, what):
    print(("PASS " if ok else "FAIL ") + what)
    if not ok: fails.append(what)
info = json.load(open(f"{out}/info.json"))
check(info["complete"] and not info["truncated"], "the run's record is complete (end marker, no cut entry)")
def rows(d, name): return sum(1 for _ in open(f"{d}/{name}.csv")) - 1
for kind in ("pose", "command", "estimate", "leader_input", "health"):
    n = info["kinds"][kind]["samples"]
    check(rows(f"{out}/csv", kind) == n, f"{kind}.csv has the {n} samples info counts")
check(info["header"]["followers"] == 1 and len(info["header"]["run_id"]) == 8, "the header: 1 follower, a run id")
check(info["kinds"]["estimate"]["samples"] == 700, f"700 estimates (70 s at Tc = 0.1 s): {info['kinds']['estimate']['samples']}")
cut = Path(f"{out}/cut.txt").read_text()
check("TRUNCATED" in cut, "a record cut mid-entry is said to be truncated")
check("truncated entry" in Path(f"{out}/cut_export.err").read_text(), "export warns of the cut")
check(0 < rows(f"{out}/cut_csv", "health") <= rows(f"{out}/csv", "health"), "and exports what came before it")
bogus = Path(f"{out}/bogus.txt").read_text()
check(bogus_rc == 1 and "bogus.pb: not a record" in bogus,
      f"a file that is not a record is refused naming it (exit {bogus_rc}): {bogus.strip()[:120]}")
sys.exit(1 if fails else 0)
PY
