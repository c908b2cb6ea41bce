#!/usr/bin/env bash
# formation record info and formation export --csv on a run's record (a lockstep run of the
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
"$bin/formation" export "$rec" --csv "$out/csv"
size=$(stat -c %s "$rec")
head -c $((size - 7)) "$rec" > "$out/cut.pb"
"$bin/formation" record info "$out/cut.pb" > "$out/cut.txt"
"$bin/formation" export "$out/cut.pb" --csv "$out/cut_csv" 2> "$out/cut_export.err"
# The same record without one pose (its 100th entry of the kind): not lossless.
/usr/bin/python3 - "$rec" "$out/holed.pb" <<'PY'
import sys
src, dst = sys.argv[1:]
data = open(src, "rb").read()
def varint(buf, i):
    n = shift = 0
    while True:
        b = buf[i]; i += 1
        n |= (b & 0x7F) << shift; shift += 7
        if b < 0x80: return n, i
def fields(body):  # the top-level field numbers of a message (wire types 0, 1, 2, 5)
    i, out = 0, []
    while i < len(body):
        tag, i = varint(body, i)
        wire = tag & 7
        if wire == 0: _, i = varint(body, i)
        elif wire == 1: i += 8
        elif wire == 5: i += 4
        elif wire == 2:
            n, i = varint(body, i); i += n
        else: raise ValueError(f"wire type {wire}")
        out.append(tag >> 3)
    return out
entries, i = [], 0
while i < len(data):  # the record: varint-delimited RecordEntry messages
    start = i
    n, i = varint(data, i)
    entries.append((start, i, i + n))
    i += n
poses = [k for k, (s0, b0, e0) in enumerate(entries) if 3 in fields(data[b0:e0])]  # RecordEntry.pose = 3
with open(dst, "wb") as f:
    for k, (s0, b0, e0) in enumerate(entries):
        if k != poses[100]: f.write(data[s0:e0])
PY
"$bin/formation" record info "$out/holed.pb" > "$out/holed.txt"
"$bin/formation" record info "$out/holed.pb" --json > "$out/holed.json"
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
streams = ("pose", "observations", "command", "leader_input", "estimate")
check(info["lossless"] and all(info["kinds"][k]["missing"] == 0 for k in streams),
      "info finds the record lossless (no stream's seq missing; health is state, keep-last 1: "
      f"{info['kinds']['health']['missing']} heartbeats replaced by newer ones)")
holed = json.load(open(f"{out}/holed.json"))
check(not holed["lossless"] and holed["kinds"]["pose"]["missing"] == 1 and holed["kinds"]["command"]["missing"] == 0,
      f"without one pose it is not lossless, 1 pose missing ({holed['kinds']['pose']['missing']})")
check("NOT lossless: 1 stream sample(s) missing" in Path(f"{out}/holed.txt").read_text(), "and says so")
cut = Path(f"{out}/cut.txt").read_text()
check("TRUNCATED" in cut, "a record cut mid-entry is said to be truncated")
check("truncated entry" in Path(f"{out}/cut_export.err").read_text(), "export warns of the cut")
check(0 < rows(f"{out}/cut_csv", "health") <= rows(f"{out}/csv", "health"), "and exports what came before it")
bogus = Path(f"{out}/bogus.txt").read_text()
check(bogus_rc == 1 and "bogus.pb: not a record" in bogus,
      f"a file that is not a record is refused naming it (exit {bogus_rc}): {bogus.strip()[:120]}")
sys.exit(1 if fails else 0)
PY
