#!/usr/bin/env bash
# formation reproduce --paper-state-noise 1, seed 1, 15 trials (formation sim):
# the paper's process model (15) taken literally, z ~ N(0, Q) on the true
# states. The report says so in its command line and meta; the NEES is then
# consistent on the curves (it sits below the band without z), and the
# experiment's tracking error on its last straight tract is smaller than on the
# circle, as the paper's equations make it (docs/model.md, "Process noise": the
# range correction's gain falls where det J is 0). A lockstep run is refused,
# naming the option (no executor can push its state relative to the leader).
# Usage: reproduce_paper_model_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR (no DDS: DOMAIN unused)
set -euo pipefail
bin=$1 out=$4
rm -rf "$out"
mkdir -p "$out"
rc=0
"$bin/formation" reproduce --seed 1 --trials 15 --paper-state-noise 1 --no-figures --out "$out/z1" > "$out/z1.log" 2>&1 || rc=$?
cat "$out/z1.log"
[[ $rc == 0 || $rc == 4 ]] || { echo "FAIL formation reproduce exited $rc"; exit 1; }
rc=0
"$bin/formation" reproduce --runtime lockstep --paper-state-noise 1 --out "$out/refused" > "$out/refused.log" 2>&1 || rc=$?
cat "$out/refused.log"
[[ $rc != 0 ]] || { echo "FAIL --paper-state-noise with --runtime lockstep was not refused"; exit 1; }
grep -q -- "--paper-state-noise needs --runtime sim" "$out/refused.log" ||
  { echo "FAIL the refusal does not name --paper-state-noise"; exit 1; }
[[ ! -e "$out/refused" ]] || { echo "FAIL a refused reproduction wrote $out/refused"; exit 1; }
/usr/bin/python3 - "$out/z1" <<'PY'
import json, os, re, sys
out = sys.argv[1]
r = json.load(open(os.path.join(out, "report.json")))
c = {x["id"]: x for x in r["claims"]}
bad = []
if r["meta"].get("paper_state_noise") != 1: bad.append(f"meta paper_state_noise {r['meta'].get('paper_state_noise')}")
if "--paper-state-noise 1" not in r["meta"]["command"]: bad.append(f"command {r['meta']['command']!r}")
m = re.search(r"curved: ([0-9.]+) % in band", c["V-A.2"]["measured"])
if not m or float(m.group(1)) < 60.0: bad.append(f"V-A.2 curved steps in band: {c['V-A.2']['measured']} (at least 60 %)")
m = re.search(r"\|rho_des - rho_hat\| [0-9.]+ mm \(([0-9.]+)x\)", c["V-B.2"]["measured"])
if not m or float(m.group(1)) >= 1.0: bad.append(f"V-B.2 tracking error ratio: {c['V-B.2']['measured']} (below 1x)")
for b in bad: print("FAIL", b)
print("PASS" if not bad else "FAIL", f"the paper's model: {r['held']} of {len(c)} claims held")
sys.exit(1 if bad else 0)
PY
