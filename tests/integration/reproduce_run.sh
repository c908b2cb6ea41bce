#!/usr/bin/env bash
# formation reproduce, seed 1, 15 trials (formation sim): the report and the
# figures are written, every claim of Sections V-A and V-B has its paper's
# words, criterion and measurement, and the claims reproduced so far stay
# reproduced. Exit 0 (every claim held) and 4 (some not) are both runs that
# completed; which are not held yet is README's and docs/model.md's to say.
# Usage: reproduce_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR (no DDS: DOMAIN unused)
set -euo pipefail
bin=$1 out=$4
rm -rf "$out"
rc=0
"$bin/formation" reproduce --seed 1 --trials 15 --out "$out" > "$out.log" 2>&1 || rc=$?
cat "$out.log"
[[ $rc == 0 || $rc == 4 ]] || { echo "FAIL formation reproduce exited $rc"; exit 1; }
/usr/bin/python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
bad = []
for f in ("report.md", "report.json", "fig4.png", "fig4.pdf", "fig7.png", "fig7.pdf"):
    if not os.path.getsize(os.path.join(out, f)) > 0: bad.append(f"{f} empty")
r = json.load(open(os.path.join(out, "report.json")))
ids = [c["id"] for c in r["claims"]]
want = ["V-A.1", "V-A.2", "V-A.3", "V-A.4", "V-A.5", "V-A.6", "V-B.1", "V-B.2", "V-B.3", "V-B.4"]
if ids != want: bad.append(f"claims {ids}, expected {want}")
for c in r["claims"]:
    if not all(c[k] for k in ("paper", "criterion", "measured")): bad.append(f"{c['id']}: an empty field")
reproduced = {"V-A.1", "V-A.3", "V-A.5", "V-A.6", "V-B.1", "V-B.3", "V-B.4"}
for c in r["claims"]:
    if c["id"] in reproduced and not c["held"]: bad.append(f"{c['id']} no longer held: {c['measured']}")
if r["held"] != sum(c["held"] for c in r["claims"]): bad.append("held count disagrees with the claims")
for b in bad: print("FAIL", b)
print("PASS" if not bad else "FAIL", f"report: {r['held']} of {len(ids)} claims held")
sys.exit(1 if bad else 0)
PY
