#!/usr/bin/env bash
# formation reproduce --runtime lockstep --vision render, one trial of seed 1:
# Section V-B's cameras are rendered 320x240 panoramic frames through the blob
# detector (the paper's experiment), Section V-A's the geometric ones; the
# report has every claim the simulator's has, each measured; V-B's observability
# claim (det J near 0 on the final straight tract, V-B.3) and its formation
# (V-B.4) hold through the detector, and its range error stays within 5 mm of
# the geometric run's on the circle.
# Usage: reproduce_render_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -euo pipefail
bin=$1 src=$2 domain=$3 out=$4
rm -rf "$out"
mkdir -p "$out"
rc=0
"$bin/formation" reproduce --runtime lockstep --vision render --trials 1 --seed 1 --domain "$domain" --no-figures \
  --out "$out/render" > "$out/render.log" 2>&1 || rc=$?
[[ $rc == 0 || $rc == 4 ]] || { tail -20 "$out/render.log"; echo "FAIL render: exit $rc"; exit 1; }
"$bin/formation" reproduce --runtime sim --trials 1 --seed 1 --no-figures --out "$out/sim" > "$out/sim.log" 2>&1 || true
cat "$out/render.log"
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" <<'PY'
import glob, json, sys
out = sys.argv[1]
from checks import Checks
check = Checks()
rd = json.load(open(f"{out}/render/report.json"))
sim = json.load(open(f"{out}/sim/report.json"))
ids = [c["id"] for c in rd["claims"]]
check(ids == [c["id"] for c in sim["claims"]] and all(c["measured"] for c in rd["claims"]),
      f"the rendered run's report has the simulator's {len(ids)} claims, each measured")
check(rd["meta"].get("vision_v_b") == "render", f"the report says V-B's cameras ({rd['meta'].get('vision_v_b')})")
for section, source in (("V-B", "render"), ("V-A", "geometric")):
    logs = sorted(glob.glob(f"{out}/render/{section}/lockstep/trial1/logs/vision*.log"))
    said = [l for f in logs for l in open(f) if "frames from its" in l]
    check(len(logs) >= 2 and len(said) == len(logs) and all(f"its {source} camera" in l for l in said),
          f"{section}: every camera process says it published from its {source} camera ({len(said)} of {len(logs)})")
held = {c["id"]: c for c in rd["claims"]}
for k in ("V-B.3", "V-B.4"):
    check(held[k]["held"], f"{k} holds through the detector: {held[k]['measured']}")
def circle_error(d):
    rows = [l.split(",") for l in open(f"{d}/V-B/states.csv").read().splitlines()]
    h = rows[0]
    t, r, rh = h.index("t"), h.index("rho"), h.index("rho_hat")
    e = [abs(float(x[rh]) - float(x[r])) for x in rows[1:] if 30 <= float(x[t]) <= 55]
    return sum(e) / len(e)
er, eg = circle_error(f"{out}/render"), circle_error(f"{out}/sim")
check(abs(er - eg) < 0.005, f"V-B's range error on the circle through the detector {1e3 * er:.2f} mm, "
      f"geometric {1e3 * eg:.2f} mm")
check.exit()
PY
