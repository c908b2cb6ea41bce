#!/usr/bin/env python3
"""Calibrates the paper scenarios' wheel slip (docs/model.md, "Process noise").

For each (sd_v, sd_omega) on a grid, runs `formation sim` of the scenario with
`plant { velocity_noise_sd: [sd_v, sd_omega] }` on every robot (N trials, one
seed) and prints, per phase (straight: omega_L = 0; curved), the fraction of
steps whose trial-mean NEES (all followers' states) lies in its 95 % band and
above it. The criterion, fixed before looking: on curved tracts at least 80 %
in band, and on straight tracts at least 3x the curved tracts' fraction above
the band; among the slips that meet it, the one with the most curved steps in
band. Figures, not pass/fail.

Usage: plant_calibration.py BIN_DIR SCENARIO [--trials 15] [--seed 1]
       [--v 0.002,0.003,0.004] [--w 0.0025,0.0035,0.005] [--followers-only]
"""
import argparse
import json
import os
import subprocess
import tempfile


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bin")
    ap.add_argument("scenario")
    ap.add_argument("--trials", type=int, default=15)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--v", default="0.002,0.003,0.004")
    ap.add_argument("--w", default="0.0025,0.0035,0.005")
    ap.add_argument("--followers-only", action="store_true",
                    help="the slip on the followers only (the leader moves exactly as its input)")
    a = ap.parse_args()
    base = open(a.scenario).read()
    results = []
    for sv in map(float, a.v.split(",")):
        for sw in map(float, a.w.split(",")):
            with tempfile.TemporaryDirectory() as tmp:
                sc = os.path.join(tmp, "scenario.pbtxt")
                text = base
                # The calibrated scenario already has a plant: replace it.
                text = "\n".join(l for l in text.splitlines() if not l.strip().startswith("plant"))
                if a.followers_only:
                    text = text.replace("leader {", "leader {\n  plant { velocity_noise_sd: [0, 0] }", 1)
                open(sc, "w").write(text + f"\nplant {{ velocity_noise_sd: [{sv}, {sw}] }}\n")
                out = os.path.join(tmp, "out")
                subprocess.run([os.path.join(a.bin, "formation"), "sim", sc, "--trials", str(a.trials), "--seed",
                                str(a.seed), "--out", out], check=True, stdout=subprocess.DEVNULL)
                s = json.load(open(os.path.join(out, "summary.json")))
                ph = s["phases"]
                results.append((sv, sw, ph["straight"], ph["curved"]))
                st, cu = ph["straight"], ph["curved"]
                print(f"sd_v {sv * 1e3:4.1f} mm/s  sd_w {sw * 1e3:4.1f} mrad/s: "
                      f"curved in band {cu['nees_in_band_fraction'] * 100:5.1f} %, above {cu['nees_above_band_fraction'] * 100:5.1f} %; "
                      f"straight in band {st['nees_in_band_fraction'] * 100:5.1f} %, above {st['nees_above_band_fraction'] * 100:5.1f} %",
                      flush=True)
    ok = [r for r in results if r[3]["nees_in_band_fraction"] >= 0.8 and
          r[2]["nees_above_band_fraction"] >= 3 * max(r[3]["nees_above_band_fraction"], 1e-9)]
    if ok:
        best = max(ok, key=lambda r: r[3]["nees_in_band_fraction"])
        print(f"chosen: velocity_noise_sd [{best[0]}, {best[1]}]")
    else:
        print("no slip on the grid meets the criterion")


if __name__ == "__main__":
    main()
