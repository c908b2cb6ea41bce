#!/usr/bin/env bash
# formation reproduce --runtime lockstep (each trial as formation run
# --lockstep --trial I, the processes over Fast DDS) against --runtime sim, 2
# trials of seed 1: the same rows (states.csv byte for byte) and the same
# report (every claim's measurement and verdict).
# Usage: reproduce_lockstep_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 domain=$3 out=$4
rm -rf "$out"
mkdir -p "$out"
for runtime in sim lockstep; do
  rc=0
  "$bin/formation" reproduce --runtime $runtime --trials 2 --seed 1 --domain "$domain" --no-figures \
    --out "$out/$runtime" > "$out/$runtime.log" 2>&1 || rc=$?
  [[ $rc == 0 || $rc == 4 ]] || { tail -20 "$out/$runtime.log"; echo "FAIL $runtime: exit $rc"; exit 1; }
done
fail=0
for s in V-A V-B; do
  if cmp -s "$out/sim/$s/states.csv" "$out/lockstep/$s/states.csv"; then
    echo "PASS $s: lockstep states.csv equals sim's ($(($(wc -l < "$out/sim/$s/states.csv") - 1)) rows)"
  else
    echo "FAIL $s: lockstep states.csv differs from sim's"; fail=1
  fi
done
/usr/bin/python3 - "$out" <<'PY' || fail=1
import json, sys
out = sys.argv[1]
a = json.load(open(f"{out}/sim/report.json"))["claims"]
b = json.load(open(f"{out}/lockstep/report.json"))["claims"]
same = len(a) == len(b) and all(x["measured"] == y["measured"] and x["held"] == y["held"] for x, y in zip(a, b))
print(("PASS" if same else "FAIL") + f" the lockstep report's {len(b)} claims are the sim report's")
sys.exit(0 if same else 1)
PY
exit $fail
