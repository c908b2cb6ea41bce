#!/usr/bin/env python3
"""Scaling sweep: the distributed system with q followers as separate
processes (2q + 3 of them), or grouped (--group G: the followers' cameras and
executors in processes of G robots, formation_group), for each q, on this
machine; with multicast discovery or a Fast DDS Discovery Server (--discovery
server), in real time or slower (--time-scale).

For each q it writes a wedge scenario (the paper's leader: a circle, straight,
a circle), runs `formation run` in real time and collects from the run's
summary: control cycles on time (the estimator's, and commands in time at the
executors), per-hop latency (p50, p99), CPU per role, peak resident memory per
role, discovery time (every process matched its peers) and the formation
error. Appends to OUT/scale.json (one row per run, keyed by q, mode and
discovery) and writes OUT/scale.csv and OUT/scale.png. Figures, not
pass/fail (label bench).

Usage: scale_sweep.py BIN_DIR OUT_DIR [--q 1,2,4,8,16,32] [--group G] [--discovery multicast|server]
                      [--time-scale X] [--tc S] [--vision geometric|render] [--socket-buffer BYTES] [--realtime P] [--duration 10] [--domain 70]
                      [--damon keep|off] [--probe]
"""
import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
from collections import defaultdict

SCENARIO = """name: "scale_q{q}"
tc: {tc}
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
    return re.match(r"[a-z]+", name).group(0)


def label(a):
    mode = f"grouped{a.group}" if a.group else "separate"
    return f"{mode}-{a.discovery}" + (f"-x{a.time_scale:g}" if a.time_scale != 1.0 else "") + \
        (f"-{a.vision}-tc{a.tc:g}" if a.vision != "geometric" or a.tc != 0.01 else "") + \
        (f"-sockbuf{a.socket_buffer}" if a.socket_buffer is not None else "") + \
        (f"-rt{a.realtime}" if a.realtime else "") + \
        (f"-announce{a.announce_period:g}" if a.announce_period is not None else "") + \
        (f"-{os.path.splitext(os.path.basename(a.profiles))[0]}" if a.profiles else "") + \
        ("-berecord" if a.record == "best-effort" else "") + \
        ("-nodamon" if a.damon == "off" else "")


DAMON = "/sys/kernel/mm/damon/admin/kdamonds"


def damon_states():
    """The kernel's DAMON monitors (kdamond threads) and whether each runs: {path: "on"|"off"}.

    On this VM one runs a physical-address reclaim scheme (sampling every 0.5 s),
    whose thread takes the CPU in bursts of 50-70 ms every 0.55 s: the periodic
    late frames of docs/scaling.md. A row records what was running."""
    out = {}
    if os.path.isdir(DAMON):
        for k in sorted(os.listdir(DAMON)):
            state = os.path.join(DAMON, k, "state")
            if k.isdigit() and os.path.exists(state):
                out[state] = open(state).read().strip()
    return out


def set_damon(states):
    for path, value in states.items():
        if open(path).read().strip() != value:  # the kernel refuses "on" for a running monitor (EBUSY)
            with open(path, "w") as f:
                f.write(value)


def hop(hops, name, stat):
    """A hop's figure, NaN when the run had none (no step completed that hop)."""
    return hops.get(name, {}).get(stat, float("nan"))


def processes(q, group):
    return 4 + (-(-q // group) if group else 2 * q)


def probe_figures(path, epoch_ns, wall_s, duration_s, threshold_us=1000.0):
    """The machine probe's samples (formation_machine_probe CSV) within the run,
    [epoch, epoch + wall]: stalls (a wake-up or the fixed work late by
    threshold_us or more) counted per quarter of the run, like the summary's
    missed_deadlines_by_quarter, and the work's p50/p99 (calibrated to 50 us:
    above it, the CPU ran slower or was taken away)."""
    end = epoch_ns + wall_s * 1e9
    base = {}  # per CPU: the fastest work, the undisturbed time
    rows = []
    with open(path) as f:
        for r in csv.DictReader(f):
            t, cpu = int(r["wall_ns"]), r["cpu"]
            wake, work = float(r["wake_us"]), float(r["work_us"])
            base[cpu] = min(base.get(cpu, work), work)
            if epoch_ns <= t <= end:
                rows.append((t, cpu, wake, work))
    if not rows:
        return {"probe_samples": 0}
    quarters, stalled_ms, worst = [0, 0, 0, 0], 0.0, 0.0
    for t, cpu, wake, work in rows:
        late = max(wake, work - base[cpu])
        worst = max(worst, late)
        if late >= threshold_us:
            quarters[min(3, int(4 * (t - epoch_ns) / 1e9 / (duration_s or wall_s)))] += 1
            stalled_ms += late / 1e3
    works = sorted(r[3] for r in rows)
    return {"probe_samples": len(rows), "probe_stalls_by_quarter": quarters, "probe_stalled_ms": stalled_ms,
            "probe_worst_ms": worst / 1e3, "probe_work_p50_us": works[len(works) // 2],
            "probe_work_p99_us": works[int(0.99 * (len(works) - 1))]}


def run(bin_dir, out, q, a, domain):
    d = os.path.join(out, label(a), f"q{q}")
    os.makedirs(d, exist_ok=True)
    duration = a.duration
    scenario = os.path.join(d, "scenario.pbtxt")
    with open(scenario, "w") as f:
        f.write(SCENARIO.format(q=q, tc=a.tc, duration=duration, c1=duration * 0.4, s=duration * 0.2,
                                c2=duration * 0.4))
    log = open(os.path.join(d, "run.log"), "w")
    cmd = [os.path.join(bin_dir, "formation"), "run", scenario, "--out", os.path.join(d, "run"),
           "--domain", str(domain), "--time-scale", str(a.time_scale), "--vision", a.vision]
    if a.group:
        cmd += ["--group", str(a.group)]
    if a.socket_buffer is not None:
        cmd += ["--socket-buffer", str(a.socket_buffer)]
    if a.realtime:
        cmd += ["--realtime", str(a.realtime)]
    if a.startup is not None:
        cmd += ["--startup", str(a.startup)]
    if a.announce_period is not None:
        cmd += ["--announce-period", str(a.announce_period)]
    if a.profiles:
        cmd += ["--profiles", os.path.abspath(a.profiles)]
    if a.record != "reliable":
        cmd += ["--record", a.record]
    if a.discovery == "server":
        cmd += ["--discovery-server", f"127.0.0.1:{11800 + domain}"]
    kdamond = ",".join(damon_states().values()) or "absent"  # during the run
    probe = None
    if a.probe:
        probe = subprocess.Popen([os.path.join(bin_dir, "formation_machine_probe"), "--duration", "100000",
                                  "--out", os.path.join(d, "probe.csv")],
                                 stdout=open(os.path.join(d, "probe.log"), "w"), stderr=subprocess.STDOUT)
    try:
        rc = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT)
    finally:
        if probe:
            probe.terminate()
            probe.wait()
    base = {"q": q, "mode": "grouped" if a.group else "separate", "group": a.group, "discovery": a.discovery,
            "time_scale": a.time_scale, "tc": a.tc, "vision": a.vision, "label": label(a),
            "kdamond": kdamond}
    if rc != 0:
        return {**base, "processes": processes(q, a.group), "failed": f"exit code {rc} (see {d}/run.log)"}
    s = json.load(open(os.path.join(d, "run", "summary.json")))
    steps = round(duration / a.tc)
    health = s["health"]

    def covered(h):
        # Steps a process's last recorded heartbeat accounts for (the one at
        # step k counts steps 0..k); a run whose loop never ran has them from t = 0.
        return min(steps, max(0, math.floor(h.get("sim_time", duration) / a.tc + 1e-6) + 1))

    est = health.get("estimator", {"published": 0, "missed_deadlines": 0, "sim_time": 0.0})
    if est["published"] == 0 or covered(est) < 0.9 * steps:
        if est["published"] == 0:
            why = "the control loop did not run: the estimator published nothing"
        else:  # its figures would cover only part of the run
            why = (f"the record's estimator heartbeats end at t = {est.get('sim_time', 0.0):.2f} s of {duration:g} s "
                   f"(the recorder fell behind; --record best-effort never holds the loop back)")
        if s.get("started_without"):
            why += f"; started without {len(s['started_without'])} processes (discovery incomplete)"
        return {**base, "processes": s["processes"], "failed": f"{why} (see {d}/run.log)"}
    # Cycles and commands not accounted for by a heartbeat count as missed.
    est_missed = est["missed_deadlines"] + (steps - covered(est))
    executors = [h for n, h in health.items() if n.startswith("executor")]
    late = [h["missed_deadlines"] + (steps - covered(h)) for h in executors]
    cpu, rss = defaultdict(list), defaultdict(list)
    # The run's own wall time (epoch to the last process's end): longer than the
    # scenario when the processes fell behind, and what their CPU was spent over.
    wall = s.get("run_wall_seconds", duration / a.time_scale)
    preempted = sum(r.get("involuntary_switches", 0) for r in s["resources"].values()) / wall
    for name, r in s["resources"].items():
        # The run's own CPU (from the epoch), else everything since the start.
        cpu[role(name)].append(100.0 * r.get("cpu_seconds_in_run", r["cpu_seconds"]) / wall)
        rss[role(name)].append(r["peak_rss_mib"])
    row = {
        **base,
        "processes": s["processes"],
        # The estimator counts a cycle that lacked inputs and one that finished late: at most 2 per cycle.
        "estimator_cycles_on_time": max(0.0, 1.0 - est_missed / steps),
        "commands_on_time": 1.0 - sum(late) / max(1, len(late) * steps),
        "discovery_seconds": s.get("discovery_seconds"),
        "started_without": len(s.get("started_without") or []),  # processes not matched at the start
        "rho_error_curved_m": s["phases"]["curved"]["rho_error_mean_abs"],
        "record_complete": s.get("record_complete"),
        "cpu_percent_of_a_core": {k: sum(v) / len(v) for k, v in cpu.items()},  # CPU seconds in the run / its wall duration
        "cpu_percent_total": sum(sum(v) for v in cpu.values()),
        "peak_rss_mib": {k: max(v) for k, v in rss.items()},
        # Preemptions of runnable processes per second, all processes: CPU contention.
        "involuntary_switches_per_s": preempted,
        "udp_receive_buffer_errors": s.get("udp_receive_buffer_errors"),
        "hops_ms": s["hops"],
        "latency_to_recorder_ms": s["latency_to_recorder"],
        "estimator_missed_by_quarter": s.get("missed_deadlines_by_quarter", {}).get("estimator"),
    }
    if probe:
        if probe.returncode != 0:
            row["probe_failed"] = f"exit code {probe.returncode} (see {d}/probe.log)"
        else:
            with open(os.path.join(d, "run", "start", "epoch")) as f:
                epoch = int(f.read().split()[0])
            row.update(probe_figures(os.path.join(d, "probe.csv"), epoch, wall, duration / a.time_scale))
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bin_dir")
    ap.add_argument("out")
    ap.add_argument("--q", default="1,2,4,8,16,32")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--domain", type=int, default=70)
    ap.add_argument("--group", type=int, default=0, help="grouped mode: G followers per process (0: separate)")
    ap.add_argument("--discovery", choices=["multicast", "server"], default="multicast")
    ap.add_argument("--time-scale", type=float, default=1.0)
    ap.add_argument("--tc", type=float, default=0.01, help="control and camera period [s]")
    ap.add_argument("--vision", choices=["geometric", "render"], default="geometric")
    ap.add_argument("--socket-buffer", type=int, default=None, help="formation run --socket-buffer (bytes; 0: OS default)")
    ap.add_argument("--announce-period", type=float, default=None,
                    help="formation run --announce-period S (discovery announcements; default the run's)")
    ap.add_argument("--startup", type=float, default=None,
                    help="formation run --startup S (most wall seconds for discovery; default 10 + 0.5 q)")
    ap.add_argument("--realtime", type=int, default=0, help="formation run --realtime P (SCHED_FIFO control path; 0: off)")
    ap.add_argument("--record", choices=["reliable", "best-effort"], default="reliable",
                    help="formation run --record (the recorder's control-stream readers)")
    ap.add_argument("--profiles", default=None, help="formation run --profiles FILE (Fast DDS XML QoS profiles)")
    ap.add_argument("--damon", choices=["keep", "off"], default="keep",
                    help="off: stop the kernel's DAMON monitors (kdamond) for the sweep and start them again after "
                         "(root; /sys/kernel/mm/damon); keep: leave them as they are")
    ap.add_argument("--probe", action="store_true",
                    help="run formation_machine_probe next to each run: the machine's own stalls, by quarter of "
                         "the run, next to the estimator's missed cycles (probe.csv in the row's directory)")
    ap.add_argument("--replot", action="store_true", help="only redraw OUT/scale.png and scale.csv from OUT/scale.json")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    path = os.path.join(a.out, "scale.json")
    rows = json.load(open(path)) if os.path.exists(path) else []
    # The monitors this sweep stops, and starts again however it ends.
    stopped = {state: "on" for state, v in damon_states().items() if v == "on"} \
        if a.damon == "off" and not a.replot else {}
    set_damon({state: "off" for state in stopped})
    try:
        rows = sweep(a, rows, path)
    finally:
        set_damon(stopped)
    write_outputs(a, rows)


def sweep(a, rows, path):
    for q in [] if a.replot else [int(x) for x in a.q.split(",")]:
        print(f"{label(a)}, q = {q}: {processes(q, a.group)} processes ...", flush=True)
        r = run(a.bin_dir, a.out, q, a, a.domain)
        rows = [x for x in rows if (x["q"], x.get("label", "separate-multicast")) != (q, r["label"])] + [r]
        json.dump(rows, open(path, "w"), indent=1)  # after every run: a long sweep keeps what it measured
        if "failed" in r:
            print(f"  failed: {r['failed']}")
            continue
        h = r["hops_ms"].get("frame_to_command", {})
        print(f"  cycles on time {100 * r['estimator_cycles_on_time']:.2f} %, commands on time "
              f"{100 * r['commands_on_time']:.2f} %, frame->command p50 {h.get('p50_ms', float('nan')):.3f} "
              f"p99 {h.get('p99_ms', float('nan')):.3f} ms, CPU {r['cpu_percent_total']:.0f} % of a core, "
              f"discovery {r['discovery_seconds']} s, curved range error {1000 * r['rho_error_curved_m']:.1f} mm",
              flush=True)
        if "probe_stalls_by_quarter" in r:
            print(f"  missed cycles by quarter {r['estimator_missed_by_quarter']}; machine stalls >= 1 ms by quarter "
                  f"{r['probe_stalls_by_quarter']} ({r['probe_stalled_ms']:.1f} ms, worst {r['probe_worst_ms']:.1f} ms), "
                  f"probe work p50 {r['probe_work_p50_us']:.0f} p99 {r['probe_work_p99_us']:.0f} us (50 calibrated)",
                  flush=True)
    return rows


def write_outputs(a, rows):
    ok = sorted((r for r in rows if "failed" not in r), key=lambda r: (r.get("label", "separate-multicast"), r["q"]))
    with open(os.path.join(a.out, "scale.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["label", "q", "processes", "estimator_cycles_on_time", "commands_on_time", "frame_to_command_p50_ms",
                    "frame_to_command_p99_ms", "pose_to_command_p50_ms", "pose_to_command_p99_ms", "cpu_percent_total",
                    "cpu_estimator", "cpu_vision", "cpu_executor", "cpu_recorder", "rss_vision_mib",
                    "rss_estimator_mib", "discovery_seconds", "rho_error_curved_m", "involuntary_switches_per_s",
                    "e2e_capture_to_applied_p50_ms", "e2e_capture_to_applied_p99_ms", "kdamond",
                    "probe_stalls", "probe_stalled_ms", "probe_work_p50_us"])
        for r in ok:
            h, c, m = r["hops_ms"], r["cpu_percent_of_a_core"], r["peak_rss_mib"]
            w.writerow([r.get("label", "separate-multicast"), r["q"], r["processes"], r["estimator_cycles_on_time"], r["commands_on_time"],
                        hop(h, "frame_to_command", "p50_ms"), hop(h, "frame_to_command", "p99_ms"),
                        hop(h, "pose_to_command", "p50_ms"), hop(h, "pose_to_command", "p99_ms"), r["cpu_percent_total"],
                        c.get("estimator"), c.get("vision", c.get("group")), c.get("executor"), c.get("recorder"),
                        m.get("vision", m.get("group")), m.get("estimator"), r["discovery_seconds"],
                        r["rho_error_curved_m"], r.get("involuntary_switches_per_s"),
                        h.get("e2e_capture_to_applied", {}).get("p50_ms"),
                        h.get("e2e_capture_to_applied", {}).get("p99_ms"), r.get("kdamond", ""),
                        sum(r["probe_stalls_by_quarter"]) if "probe_stalls_by_quarter" in r else "",
                        r.get("probe_stalled_ms", ""), r.get("probe_work_p50_us", "")])
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no plot")
        return 0
    series = defaultdict(list)
    for r in ok:
        series[r.get("label", "separate-multicast")].append(r)
    fig, ax = plt.subplots(1, 4, figsize=(20, 5.2))
    names = sorted(series)
    for i, name in enumerate(names):
        rs, c = series[name], f"C{i}"
        qs = [r["q"] for r in rs]
        ax[0].plot(qs, [hop(r["hops_ms"], "frame_to_command", "p50_ms") for r in rs], "o-", color=c)
        ax[0].plot(qs, [hop(r["hops_ms"], "frame_to_command", "p99_ms") for r in rs], "s--", color=c)
        ax[1].plot(qs, [r["cpu_percent_total"] for r in rs], "^-", color=c)
        ax[1].plot(qs, [r["cpu_percent_of_a_core"].get("estimator", 0) for r in rs], "o:", color=c)
        ax[2].plot(qs, [100 * r["estimator_cycles_on_time"] for r in rs], "o-", color=c)
        ax[2].plot(qs, [100 * r["commands_on_time"] for r in rs], "s--", color=c)
        ax[3].plot(qs, [r["discovery_seconds"] for r in rs], "o-", color=c)
    from matplotlib.lines import Line2D
    style = lambda fmt, label: Line2D([], [], color="k", marker=fmt[0], ls=fmt[1:], label=label)
    # Line styles per panel, below it; the configurations' colours once, below the figure: outside the data.
    for x, styles in ((ax[0], [("o-", "p50"), ("s--", "p99")]),
                      (ax[1], [("^-", "all processes"), ("o:", "estimator")]),
                      (ax[2], [("o-", "estimator cycles"), ("s--", "commands")])):
        x.legend(handles=[style(f, l) for f, l in styles], fontsize=9, loc="upper center",
                 bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    fig.legend(handles=[Line2D([], [], color=f"C{i}", lw=3, label=n) for i, n in enumerate(names)], fontsize=9,
               loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=min(4, len(names)), frameon=False,
               title="configuration (colour)")
    hops = [hop(r["hops_ms"], "frame_to_command", p) for r in ok for p in ("p50_ms", "p99_ms")]
    ax[0].set(xscale="log", yscale="log" if any(h > 0 for h in hops) else "linear", xlabel="followers q",
              ylabel="ms", title="frame -> command (hop)")
    ax[1].axhline(200, color="grey", lw=0.8, ls=":")
    ax[1].set(xscale="log", xlabel="followers q", ylabel="% of one core (2 cores: 200 %)", title="CPU")
    ax[2].axhline(99.9, color="grey", lw=0.8, ls=":")
    ax[2].set(xscale="log", xlabel="followers q", ylabel="% on time", title="deadlines (estimator cycles, commands)")
    ax[3].set(xscale="log", xlabel="followers q", ylabel="s", title="discovery: every process matched")
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "scale.png"), dpi=110, bbox_inches="tight")  # with the legends below
    print(f"wrote {a.out}/scale.json, scale.csv, scale.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
