#!/usr/bin/env python3
"""`formation sim`'s speed, one build or several side by side (docs/scaling.md,
"The simulator's speed").

For each build directory, interleaved round by round so that the machine's
drift falls on all of them alike, it measures:
  - core_bench: the EKF predict + update and one simulator follower-step (the
    paper scenario, 15 trials, the loop alone), and their ratio;
  - the whole `formation sim` command of the paper scenario (outputs written:
    states.csv, summary.json) against the loop time it reports, for 15 and
    150 trials, and `formation --help` (the process start alone).
Prints the median of ROUNDS rounds of each figure. Figures, not pass/fail.

Usage: sim_speed.py SOURCE_DIR BUILD_DIR [BUILD_DIR ...] [--rounds 5]
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import tempfile
import time


def bench(build):
    out = subprocess.run([os.path.join(build, "bin", "core_bench"),
                          "--benchmark_filter=BM_EkfPredictUpdate|BM_SimulatorPaperScenario",
                          "--benchmark_format=json"], check=True, capture_output=True, text=True).stdout
    runs = {b["name"].split("/")[0]: b for b in json.loads(out)["benchmarks"]}
    ekf_ns = runs["BM_EkfPredictUpdate"]["real_time"]
    sim = runs["BM_SimulatorPaperScenario"]
    step_ns = 1e9 / sim["follower_steps_per_s"]
    return ekf_ns, step_ns


def command(build, scenario, trials, out):
    t0 = time.perf_counter()
    subprocess.run([os.path.join(build, "bin", "formation"), "sim", scenario, "--trials", str(trials),
                    "--seed", "1", "--out", out], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    total = time.perf_counter() - t0
    with open(os.path.join(out, "summary.json")) as f:
        loop = json.load(f)["wall_seconds"]
    return total, loop


def start(build):
    t0 = time.perf_counter()
    subprocess.run([os.path.join(build, "bin", "formation"), "--help"], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("source")
    ap.add_argument("builds", nargs="+")
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    scenario = os.path.join(a.source, "deploy", "scenarios", "paper_simulation.pbtxt")
    fig = {b: {} for b in a.builds}

    def add(b, key, v):
        fig[b].setdefault(key, []).append(v)

    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.rounds):
            for b in a.builds:
                ekf, step = bench(b)
                add(b, "ekf_ns", ekf)
                add(b, "step_ns", step)
                add(b, "step_over_ekf", step / ekf)
                add(b, "start_s", start(b))
                for n in (15, 150):
                    total, loop = command(b, scenario, n, os.path.join(tmp, f"r{r}_{n}_{len(fig[b]['ekf_ns'])}"
                                                                       + re.sub(r"\W", "_", b)))
                    add(b, f"command_{n}_s", total)
                    add(b, f"loop_{n}_s", loop)
                    add(b, f"command_over_loop_{n}", total / loop)
    med = {b: {k: statistics.median(v) for k, v in f.items()} for b, f in fig.items()}
    print(f"medians of {a.rounds} rounds, builds interleaved")
    print(f"{'build':<28} {'EKF ns':>7} {'step ns':>8} {'step/EKF':>8} {'start s':>8} "
          f"{'15: cmd s':>9} {'loop s':>7} {'ratio':>6} {'150: cmd s':>10} {'loop s':>7} {'ratio':>6}")
    for b, m in med.items():
        print(f"{b[-28:]:<28} {m['ekf_ns']:7.1f} {m['step_ns']:8.1f} {m['step_over_ekf']:8.2f} {m['start_s']:8.3f} "
              f"{m['command_15_s']:9.3f} {m['loop_15_s']:7.3f} {m['command_over_loop_15']:6.2f} "
              f"{m['command_150_s']:10.3f} {m['loop_150_s']:7.3f} {m['command_over_loop_150']:6.2f}")


if __name__ == "__main__":
    main()
