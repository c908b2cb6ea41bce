#!/usr/bin/env python3
"""Scaling sweep: the distributed system with q followers as separate
processes (2q + 3 of them), for each q, on this machine.

For each q it writes a wedge scenario (the paper's leader: a circle, straight,
a circle), runs `formation run` in real time and collects from the run's
summary: control cycles on time (the estimator's, and commands in time at the
executors), per-hop latency (p50, p99), CPU per role, peak resident memory per
role, discovery time (every process matched its peers) and the formation
error. Writes OUT/scale.json, OUT/scale.csv and OUT/scale.png. Figures, not
pass/fail (label bench).

Usage: scale_sweep.py BIN_DIR OUT_DIR [--q 1,2,4,8,16,32] [--duration 10] [--domain 70]
"""
import argparse
import csv
import json
import os
import subprocess
import sys
from collections import defaultdict

SCENARIO = """name: "scale_q{q}"
tc: 0.01
d: 0.1
duration: {duration}
leader {{
  initial_pose {{ x: 0 y: 0 theta: 0 }}
  segment {{ duration: {c1} v: 0.3 omega: 0.39269908169872414 }}
  segment {{ duration: {s} v: 0.3 omega: 0 }}
  segment {{ duration: {c2} v: 0.3 omega: 0.39269908169872414 }}
}}
pattern {{ kind: WEDGE count: {q} spacing: 0.4 initial_offset: 0.1 }}
estimator {{
  initial_range_factor: 1.1
  p0_diag: [0.01, 0.011, 0.011]
  q_diag: [3e-5, 0.9187e-4, 0.9187e-4]
  r_diag: [0.9187e-4, 0.9187e-4]
}}
controller {{ k1: 6 k2: 6 }}
"""


def role(name):
    return name.rstrip("0123456789")


def run(bin_dir, out, q, duration, domain):
    d = os.path.join(out, f"q{q}")
    os.makedirs(d, exist_ok=True)
    scenario = os.path.join(d, "scenario.pbtxt")
    with open(scenario, "w") as f:
        f.write(SCENARIO.format(q=q, duration=duration, c1=duration * 0.4, s=duration * 0.2, c2=duration * 0.4))
    log = open(os.path.join(d, "run.log"), "w")
    rc = subprocess.call([os.path.join(bin_dir, "formation"), "run", scenario, "--out", os.path.join(d, "run"),
                          "--domain", str(domain)], stdout=log, stderr=subprocess.STDOUT)
    if rc != 0:
        return {"q": q, "processes": 2 * q + 3, "failed": f"exit code {rc} (see {d}/run.log)"}
    s = json.load(open(os.path.join(d, "run", "summary.json")))
    steps = round(duration / 0.01)
    health = s["health"]
    est_missed = health.get("estimator", {}).get("missed_deadlines", steps)
    late = [h["missed_deadlines"] for n, h in health.items() if n.startswith("executor")]
    cpu, rss = defaultdict(list), defaultdict(list)
    for name, r in s["resources"].items():
        cpu[role(name)].append(100.0 * r["cpu_seconds"] / duration)
        rss[role(name)].append(r["peak_rss_mib"])
    row = {
        "q": q,
        "processes": s["processes"],
        # The estimator counts a cycle that lacked inputs and one that finished late: at most 2 per cycle.
        "estimator_cycles_on_time": max(0.0, 1.0 - est_missed / steps),
        "commands_on_time": 1.0 - sum(late) / max(1, len(late) * steps),
        "discovery_seconds": s.get("discovery_seconds"),
        "rho_error_curved_m": s["phases"]["curved"]["rho_error_mean_abs"],
        "record_complete": s.get("record_complete"),
        "cpu_percent_of_a_core": {k: sum(v) / len(v) for k, v in cpu.items()},  # CPU seconds (start-up included) / run duration
        "cpu_percent_total": sum(sum(v) for v in cpu.values()),
        "peak_rss_mib": {k: max(v) for k, v in rss.items()},
        "hops_ms": s["hops"],
        "latency_to_recorder_ms": s["latency_to_recorder"],
    }
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bin_dir")
    ap.add_argument("out")
    ap.add_argument("--q", default="1,2,4,8,16,32")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--domain", type=int, default=70)
    ap.add_argument("--replot", action="store_true", help="only redraw OUT/scale.png and scale.csv from OUT/scale.json")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rows = json.load(open(os.path.join(a.out, "scale.json"))) if a.replot else []
    for q in [] if a.replot else [int(x) for x in a.q.split(",")]:
        print(f"q = {q}: {2 * q + 3} processes ...", flush=True)
        r = run(a.bin_dir, a.out, q, a.duration, a.domain)
        rows.append(r)
        if "failed" in r:
            print(f"  failed: {r['failed']}")
            continue
        h = r["hops_ms"].get("frame_to_command", {})
        print(f"  cycles on time {100 * r['estimator_cycles_on_time']:.2f} %, commands on time "
              f"{100 * r['commands_on_time']:.2f} %, frame->command p50 {h.get('p50_ms', float('nan')):.3f} "
              f"p99 {h.get('p99_ms', float('nan')):.3f} ms, CPU {r['cpu_percent_total']:.0f} % of a core, "
              f"discovery {r['discovery_seconds']} s, curved range error {1000 * r['rho_error_curved_m']:.1f} mm",
              flush=True)
    if not a.replot:
        json.dump(rows, open(os.path.join(a.out, "scale.json"), "w"), indent=1)
    ok = [r for r in rows if "failed" not in r]
    with open(os.path.join(a.out, "scale.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["q", "processes", "estimator_cycles_on_time", "commands_on_time", "frame_to_command_p50_ms",
                    "frame_to_command_p99_ms", "pose_to_command_p50_ms", "pose_to_command_p99_ms", "cpu_percent_total",
                    "cpu_estimator", "cpu_vision", "cpu_executor", "cpu_recorder", "rss_vision_mib",
                    "rss_estimator_mib", "discovery_seconds", "rho_error_curved_m"])
        for r in ok:
            h, c, m = r["hops_ms"], r["cpu_percent_of_a_core"], r["peak_rss_mib"]
            w.writerow([r["q"], r["processes"], r["estimator_cycles_on_time"], r["commands_on_time"],
                        h["frame_to_command"]["p50_ms"], h["frame_to_command"]["p99_ms"],
                        h["pose_to_command"]["p50_ms"], h["pose_to_command"]["p99_ms"], r["cpu_percent_total"],
                        c.get("estimator"), c.get("vision"), c.get("executor"), c.get("recorder"),
                        m.get("vision"), m.get("estimator"), r["discovery_seconds"], r["rho_error_curved_m"]])
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no plot")
        return 0
    qs = [r["q"] for r in ok]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    for hop in ("frame_to_command", "pose_to_command"):
        ax[0].plot(qs, [r["hops_ms"][hop]["p50_ms"] for r in ok], "o-", label=f"{hop} p50")
        ax[0].plot(qs, [r["hops_ms"][hop]["p99_ms"] for r in ok], "s--", label=f"{hop} p99")
    ax[0].set(xscale="log", yscale="log", xlabel="followers q", ylabel="ms", title="control-loop hops")
    ax[0].legend(fontsize=7)
    for k in ("estimator", "vision", "executor", "recorder"):
        ax[1].plot(qs, [r["cpu_percent_of_a_core"].get(k, 0) for r in ok], "o-", label=k)
    ax[1].plot(qs, [r["cpu_percent_total"] for r in ok], "k^-", label="all processes")
    ax[1].axhline(200, color="grey", lw=0.8, ls=":")
    ax[1].set(xscale="log", xlabel="followers q", ylabel="% of one core (2 cores: 200 %)", title="CPU")
    ax[1].legend(fontsize=7)
    ax[2].plot(qs, [100 * r["estimator_cycles_on_time"] for r in ok], "o-", label="estimator cycles")
    ax[2].plot(qs, [100 * r["commands_on_time"] for r in ok], "s-", label="commands in time at executors")
    ax[2].set(xscale="log", xlabel="followers q", ylabel="% on time", title="deadlines")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "scale.png"), dpi=110)
    print(f"wrote {a.out}/scale.json, scale.csv, scale.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
