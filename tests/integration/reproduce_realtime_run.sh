#!/usr/bin/env bash
# formation reproduce --runtime realtime (each trial as formation run --trial I
# on the wall clock), one trial of seed 1: the report is written with every
# claim the simulator's has, each measured; the observability claims that do not
# depend on the number of trials (det J near 0 on straight tracts and away from
# it on curves, V-A.3 and V-B.3) hold; the formation is achieved (V-A.6, V-B.4);
# each trial's run left its record and verdict.
# Usage: reproduce_realtime_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
rm -rf "$out"
mkdir -p "$out"
rc=0
"$bin/formation" reproduce --runtime realtime --trials 1 --seed 1 --domain "$domain" --no-figures \
  --out "$out/realtime" > "$out/realtime.log" 2>&1 || rc=$?
[[ $rc == 0 || $rc == 4 ]] || { tail -20 "$out/realtime.log"; echo "FAIL realtime: exit $rc"; exit 1; }
"$bin/formation" reproduce --runtime sim --trials 1 --seed 1 --no-figures --out "$out/sim" > "$out/sim.log" 2>&1 || true
cat "$out/realtime.log"
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
from checks import Checks
check = Checks()
rt = json.load(open(f"{out}/realtime/report.json"))
sim = json.load(open(f"{out}/sim/report.json"))
ids = [c["id"] for c in rt["claims"]]
check(ids == [c["id"] for c in sim["claims"]] and all(c["measured"] for c in rt["claims"]),
      f"the real-time report has the simulator's {len(ids)} claims, each measured")
check(rt["meta"]["runtime"] == "realtime", f"the report says its runtime ({rt['meta']['runtime']})")
held = {c["id"]: c for c in rt["claims"]}
for k in ("V-A.3", "V-B.3", "V-A.6", "V-B.4"):
    check(held[k]["held"], f"{k} holds in real time: {held[k]['measured']}")
for s in ("V-A", "V-B"):
    d = f"{out}/realtime/{s}/realtime/trial1"
    check(os.path.getsize(f"{d}/record.pb") > 0 and "verdict" in json.load(open(f"{d}/summary.json")),
          f"{s}: the trial's record and verdict ({json.load(open(f'{d}/summary.json'))['verdict']})")
check.exit()
PY
