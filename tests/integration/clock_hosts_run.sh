#!/usr/bin/env bash
# Separate hosts whose clocks disagree (label netns, root): one network
# namespace per robot, each running its own `formation run --host j` (no
# directory shared; deploy/testbed/netns_run.sh TESTBED_LAUNCHERS=per-host).
#  1. the paper scenario with synchronised clocks;
#  2. the same with follower 1's host 40 ms ahead and follower 2's 25 ms
#     behind, drifting 50 ppm (formation run --host-clock): the leader's
#     launcher reports each offset within 1 ms of the injected one (and the
#     drift within 10 ppm), the run is lossless, and its curved-tract range
#     errors are within 1.5x of the synchronised run's;
#  3. follower 1's host 200 ms ahead: refused before the start, naming the
#     host and the offset, no run (no summary.json).
# Usage: clock_hosts_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
source "$src/tests/integration/run_lib.sh"
scenario=$src/deploy/scenarios/paper_simulation.pbtxt
rm -rf "$out"
mkdir -p "$out"
testbed() { TESTBED_LAUNCHERS=per-host FORMATION_BIN=$bin "$src/deploy/testbed/netns_run.sh" "$@"; }

formation_run testbed "$scenario" --time-scale 1 --domain "$domain" --out "$out/sync"
formation_run testbed "$scenario" --time-scale 1 --domain "$domain" --out "$out/offset" \
  --host-clock 1:0.040 --host-clock 2:-0.025:50

rc=0
start=$SECONDS
testbed "$scenario" --time-scale 1 --domain "$domain" --out "$out/refused" --host-clock 1:0.200 \
  >"$out/refused.log" 2>&1 || rc=$?
refused_after=$((SECONDS - start))

/usr/bin/python3 - "$out" "$rc" "$refused_after" <<'PY'
import json, os, re, sys
out, rc, refused_after = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
failed = []
def check(ok, what):
    print(("PASS " if ok else "FAIL ") + what)
    if not ok:
        failed.append(what)

sync = json.load(open(f"{out}/sync/summary.json"))
off = json.load(open(f"{out}/offset/summary.json"))
clock = off.get("clock", {})
for host, injected, drift in (("host1", 40.0, 0.0), ("host2", -25.0, 50.0)):
    h = clock.get(host)
    check(h is not None, f"{host}: its clock is reported")
    if h is None:
        continue
    check(abs(h["offset_ms"] - injected) <= 1.0,
          f"{host}: offset {h['offset_ms']:.3f} ms measured against {injected:.1f} ms injected (within 1 ms)")
    over = h.get("over_run", {})
    check("drift_ppm" in over and abs(over["drift_ppm"] - drift) <= 10.0,
          f"{host}: drift over the run {over.get('drift_ppm', float('nan')):.1f} ppm against {drift:.0f} ppm injected (within 10)")
for name, s in (("synchronised", sync), ("offset", off)):
    lossless = s.get("lossless", {})
    check(bool(lossless) and all(v["recorded"] >= v["published"] for v in lossless.values()),
          f"{name}: the record holds every sample every process published")
for key in ("rho_estimate_error_mean_abs", "rho_error_mean_abs"):
    a, b = sync["phases"]["curved"][key], off["phases"]["curved"][key]
    check(b <= 1.5 * a, f"curved tracts, {key}: {b*1e3:.3f} mm with the offsets against {a*1e3:.3f} mm synchronised (at most 1.5x)")
log = open(f"{out}/refused.log").read()
check(rc != 0, f"200 ms: the run is refused (exit code {rc})")
m = re.search(r"host 1's clock is ([0-9.]+) ms ahead of the leader's", log)
check(m is not None and abs(float(m.group(1)) - 200.0) <= 1.0 and "chrony" in log,
      "200 ms: the message names the host, the offset (within 1 ms of 200: "
      + (m.group(1) if m else "none") + " ms) and what to do")
check(not os.path.exists(f"{out}/refused/summary.json"), "200 ms: no run (no summary.json)")
check(refused_after < 60, f"200 ms: refused within {refused_after} s, before the start")
sys.exit(1 if failed else 0)
PY
