#!/usr/bin/env bash
# Active sensing against the paper's leader (docs/active-sensing.md): formation
# sim, 15 trials, seeds 1-3, deploy/scenarios/paper_active_sensing.pbtxt
# against deploy/scenarios/paper_simulation.pbtxt as shipped, the same seeds.
# Per seed, with the leader's cross-track RMS <= 0.03 m and its path <= 3 %
# longer: the straight-tract mean |rho_hat - rho| and |rho - rho_des| each at
# least 2x smaller, the straight-tract median |det J| >= 0.3, the fraction of
# straight-tract steps with the NEES above its band no larger than on curves,
# and the curved-tract errors no worse than 1.1x. Prints the table and each check.
# No DDS and no clock: the figures are the seeds', on any machine and any load.
# Usage: active_sensing_acceptance_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR (DOMAIN unused)
set -euo pipefail
bin=$1 src=$2 out=$4
rm -rf "$out"
mkdir -p "$out"
for seed in 1 2 3; do
  for scen in paper_simulation paper_active_sensing; do
    "$bin/formation" sim "$src/deploy/scenarios/$scen.pbtxt" --trials 15 --seed "$seed" \
      --out "$out/$scen-$seed" > "$out/$scen-$seed.log" 2>&1 ||
      { cat "$out/$scen-$seed.log"; echo "FAIL formation sim $scen seed $seed"; exit 1; }
  done
done
PYTHONPATH="$src/tests/integration" /usr/bin/python3 - "$out" <<'PY'
import json, os, sys
from checks import Checks
out = sys.argv[1]
check = Checks()
mm = lambda x: f"{1000 * x:.2f}"
print("| seed | straight |rho - rho_des| [mm] off / on | |rho_hat - rho| [mm] off / on | median |det J| "
      "| NEES above, straight / curved | curved |rho - rho_des|, |rho_hat - rho| [mm] off / on "
      "| cross-track RMS [mm] | path ratio |")
for seed in (1, 2, 3):
    off = json.load(open(os.path.join(out, f"paper_simulation-{seed}", "summary.json")))
    on = json.load(open(os.path.join(out, f"paper_active_sensing-{seed}", "summary.json")))
    so, co = off["phases"]["straight"], off["phases"]["curved"]
    s, c = on["phases"]["straight"], on["phases"]["curved"]
    xt, path = on["leader"]["cross_track_rms_m"], on["leader"]["path_length_ratio"]
    print(f"| {seed} | {mm(so['rho_error_mean_abs'])} / {mm(s['rho_error_mean_abs'])} "
          f"({so['rho_error_mean_abs'] / s['rho_error_mean_abs']:.2f}x) | "
          f"{mm(so['rho_estimate_error_mean_abs'])} / {mm(s['rho_estimate_error_mean_abs'])} "
          f"({so['rho_estimate_error_mean_abs'] / s['rho_estimate_error_mean_abs']:.2f}x) | "
          f"{s['det_j_median_abs']:.2f} | {100 * s['nees_above_band_fraction']:.2f} / "
          f"{100 * c['nees_above_band_fraction']:.2f} % | {mm(co['rho_error_mean_abs'])}, "
          f"{mm(co['rho_estimate_error_mean_abs'])} / {mm(c['rho_error_mean_abs'])}, "
          f"{mm(c['rho_estimate_error_mean_abs'])} | {1000 * xt:.1f} | {path:.4f} |")
    check(off["leader"]["cross_track_rms_m"] == 0, f"seed {seed}: the paper's leader flies its plan")
    check(on["active_sensing"]["on_fraction"] > 0, f"seed {seed}: active sensing on for "
          f"{100 * on['active_sensing']['on_fraction']:.0f} % of the run")
    check(xt <= 0.03, f"seed {seed}: cross-track RMS {xt:.4f} m <= 0.03")
    check(path <= 1.03, f"seed {seed}: path ratio {path:.4f} <= 1.03")
    for k in ("rho_error_mean_abs", "rho_estimate_error_mean_abs"):
        check(so[k] >= 2 * s[k], f"seed {seed}: straight {k} {s[k]:.5f} at least 2x below {so[k]:.5f}")
        check(c[k] <= 1.1 * co[k], f"seed {seed}: curved {k} {c[k]:.5f} at most 1.1x {co[k]:.5f}")
    check(s["det_j_median_abs"] >= 0.3, f"seed {seed}: straight median |det J| {s['det_j_median_abs']:.3f} >= 0.3")
    check(s["nees_above_band_fraction"] <= c["nees_above_band_fraction"],
          f"seed {seed}: NEES above the band on {s['nees_above_band_fraction']:.4f} of straight steps, "
          f"no more than {c['nees_above_band_fraction']:.4f} of curved")
check.exit()
PY
