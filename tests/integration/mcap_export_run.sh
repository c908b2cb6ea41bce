#!/usr/bin/env bash
# formation export --mcap read by Foxglove's own MCAP reader (@mcap/core, from
# the npm registry): a lockstep run of the paper's simulation is recorded and
# exported zstd-compressed and uncompressed; tests/view/mcap_check.js reads
# both through the index and front to back with every CRC checked, decodes
# every message with its channel's schema, and finds each topic's count equal
# to the record's (formation record info), /tf's equal to /scene's (one each
# a frame), and every pose equal to the CSV export's. A record cut mid-entry exports up to the cut with a warning; a
# file that is no record is refused naming it, and no MCAP is left of it.
# Usage: mcap_export_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR NPM_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4 npm=$5
source "$src/tests/integration/run_lib.sh"
rm -rf "$out"
mkdir -p "$out"
formation_run "$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --lockstep --seed 1 --domain "$domain" \
  --out "$out/run" > "$out/run.log" 2>&1 || { tail -20 "$out/run.log"; exit 1; }
rec="$out/run/record.pb"
"$bin/formation" record info "$rec" --json > "$out/info.json"
"$bin/formation" export "$rec" --csv "$out/csv" --mcap "$out/run.mcap"
"$bin/formation" export "$rec" --mcap "$out/raw.mcap" --compression none
/usr/bin/python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
kinds = json.load(open(f"{out}/info.json"))["kinds"]
topic = {"pose": "/formation/pose", "estimate": "/formation/estimate", "command": "/formation/command",
         "observations": "/formation/observations", "health": "/formation/health",
         "leader_input": "/formation/leader_input"}
want = {topic[k]: v["samples"] for k, v in kinds.items() if k in topic}
json.dump(want, open(f"{out}/expected.json", "w"), indent=1)
PY
rc=0
NODE_PATH="$npm/node_modules" node "$src/tests/view/mcap_check.js" "$out/run.mcap" "$out/expected.json" \
  "$out/csv/pose.csv" "$out/check_zstd.json" || rc=1
NODE_PATH="$npm/node_modules" node "$src/tests/view/mcap_check.js" "$out/raw.mcap" "$out/expected.json" \
  "$out/csv/pose.csv" "$out/check_none.json" > "$out/check_none.txt" || { cat "$out/check_none.txt"; rc=1; }
size=$(stat -c %s "$rec")
head -c $((size - 7)) "$rec" > "$out/cut.pb"
"$bin/formation" export "$out/cut.pb" --mcap "$out/cut.mcap" 2> "$out/cut.err"
echo "not a record" > "$out/bogus.pb"
rc_bogus=0
"$bin/formation" export "$out/bogus.pb" --mcap "$out/bogus.mcap" > "$out/bogus.txt" 2>&1 || rc_bogus=$?
/usr/bin/python3 - "$out" "$rc_bogus" <<'PY' || rc=1
import os, sys
out, rc_bogus = sys.argv[1], int(sys.argv[2])
fails = []
def check(ok, what):
    print(("PASS " if ok else "FAIL ") + what)
    if not ok: fails.append(what)
cut = open(f"{out}/cut.err").read()
check("truncated" in cut and os.path.getsize(f"{out}/cut.mcap") > 0.9 * os.path.getsize(f"{out}/run.mcap"),
      f"a cut record exports up to the cut, with a warning: {cut.strip()[:120]}")
b = open(f"{out}/bogus.txt").read()
check(rc_bogus == 1 and "bogus.pb" in b and not os.path.exists(f"{out}/bogus.mcap"),
      f"a file that is no record is refused naming it, no MCAP left (exit {rc_bogus}): {b.strip()[:120]}")
sys.exit(1 if fails else 0)
PY
exit $rc
