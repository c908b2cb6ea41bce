#!/usr/bin/env python3
"""Study (2) of docs/decentralized.md: what each host pays, centralized against
decentralized, against q. For each q and architecture, one real-time
`formation run` of the scale sweep's wedge scenario (tests/bench/scale_sweep.py),
every process separate; from its summary, per host: the leader's (estimator,
vision0, executor0; the recorder counted apart) and each follower's (vision<j>,
executor<j>, and decentralized estimator<j>): CPU per simulated second as a
share of one core (what running it in real time costs; --time-scale below 1
runs it slower than real time, for a q whose processes would not all fit this
machine's cores in real time), and peak resident memory. The two architectures of one q run back to
back in one invocation. Writes OUT/decentralized_scale.json and a markdown
table on stdout. Figures, not pass/fail (label bench).

--udp-only: UDPv4 only, as between separate hosts (on one machine Fast DDS uses
shared memory, whose segments each process maps for every local peer it sends to).
--group N: the followers' processes grouped (formation run --group N; with N = 1
each follower's host is one process, decentralized its estimator included), the
leader's host as before. --leader separate,grouped: the leader's host as three
processes (its camera, executor and estimator: the default), as one (formation run
--group-leader), or both, each (q, architecture) run in each, alternated.
--repeat R: each (q, architecture, leader) R times, alternated, medians reported
(the runs' figures in the JSON).

Usage: decentralized_scale.py BIN_DIR OUT_DIR [--q 1,2,4,8,16] [--duration 10] [--time-scale 1] [--udp-only]
                              [--group N] [--leader separate|grouped|separate,grouped] [--repeat R] [--domain 82]
"""
import argparse
import itertools
import json
import os
import statistics
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from scale_sweep import SCENARIO  # noqa: E402  (the same wedge scenario as the scale study)


def host_of(name):
    """The robot whose host runs process `name` (None: the recorder, counted apart)."""
    if name == "recorder":
        return None
    if name == "estimator":
        return 0
    if name.startswith("group"):
        return int(name[len("group"):].split("-")[0])  # its first follower's host
    digits = "".join(c for c in name if c.isdigit())
    return int(digits) if digits else 0


def one(bin_dir, out, q, arch, duration, domain, time_scale, udp_only, group=0, repeat=0, group_leader=False):
    d = os.path.join(out, f"{arch}-x{time_scale:g}" + ("-udp" if udp_only else "") + (f"-g{group}" if group else "")
                     + ("-gl" if group_leader else ""), f"q{q}" + (f"-r{repeat}" if repeat else ""))
    os.makedirs(d, exist_ok=True)
    sc = os.path.join(d, "scenario.pbtxt")
    with open(sc, "w") as f:
        f.write(SCENARIO.format(q=q, tc=0.01, duration=duration, c1=duration * 0.4, s=duration * 0.2,
                                c2=duration * 0.4))
    run = os.path.join(d, "run")
    r = subprocess.run([os.path.join(bin_dir, "formation"), "run", sc, "--architecture", arch, "--domain",
                        str(domain), "--time-scale", str(time_scale), "--out", run] + (["--udp-only"] if udp_only else [])
                       + (["--group", str(group)] if group else []) + (["--group-leader"] if group_leader else []),
                       stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    s = json.load(open(os.path.join(run, "summary.json")))
    wall = duration  # CPU seconds per simulated second: the cost of running in real time
    hosts = {}
    for name, res in s["resources"].items():
        h = host_of(name)
        key = "recorder" if h is None else h
        e = hosts.setdefault(key, {"cpu_percent": 0.0, "rss_mib": 0.0, "processes": []})
        e["cpu_percent"] += 100.0 * res["cpu_seconds_in_run"] / wall
        e["rss_mib"] += res["peak_rss_mib"]
        e["processes"].append(name)
    est = s["resources"].get("estimator")  # grouped, a thread of group0: not apart
    followers = [hosts[j] for j in range(1, q + 1) if j in hosts]
    own = [s["resources"][f"estimator{j}"] for j in range(1, q + 1) if f"estimator{j}" in s["resources"]]
    return {
        "q": q, "architecture": arch, "time_scale": time_scale, "udp_only": udp_only, "group": group,
        "group_leader": group_leader, "leader_host_processes": hosts[0]["processes"],
        "exit": r.returncode,
        "wall_s": s.get("run_wall_seconds"),
        "leader_host_cpu_percent": hosts[0]["cpu_percent"], "leader_host_rss_mib": hosts[0]["rss_mib"],
        "leader_estimator_cpu_percent": 100.0 * est["cpu_seconds_in_run"] / wall if est else None,
        "leader_estimator_rss_mib": est["peak_rss_mib"] if est else None,
        "follower_host_cpu_percent": statistics.mean(f["cpu_percent"] for f in followers),
        "follower_host_rss_mib": statistics.mean(f["rss_mib"] for f in followers),
        "follower_estimator_cpu_percent":
            statistics.mean(100.0 * e["cpu_seconds_in_run"] / wall for e in own) if own else 0.0,
        "follower_estimator_rss_mib": statistics.mean(e["peak_rss_mib"] for e in own) if own else 0.0,
        "recorder_cpu_percent": hosts["recorder"]["cpu_percent"],
        "curved_rho_error_m": s["phases"]["curved"]["rho_error_mean_abs"],
        "verdict": s.get("verdict", {}).get("status") if isinstance(s.get("verdict"), dict) else s.get("verdict"),
    }


def estimator(r):
    """The leader's estimator's CPU and RSS, or '-' when it is a thread of the leader's one process."""
    if r["leader_estimator_cpu_percent"] is None:
        return "-"
    return f"{r['leader_estimator_cpu_percent']:.1f} % / {r['leader_estimator_rss_mib']:.1f} MiB"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bin")
    ap.add_argument("out")
    ap.add_argument("--q", default="1,2,4,8,16")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--domain", type=int, default=82)
    ap.add_argument("--time-scale", type=float, default=1.0)
    ap.add_argument("--udp-only", action="store_true")
    ap.add_argument("--group", type=int, default=0)
    ap.add_argument("--leader", default="separate")
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args()
    leaders = [x == "grouped" for x in a.leader.split(",")]
    if any(x not in ("separate", "grouped") for x in a.leader.split(",")):
        sys.exit(f"--leader must list separate and/or grouped (got {a.leader})")
    os.makedirs(a.out, exist_ok=True)
    runs = []
    for q in map(int, a.q.split(",")):
        for i in range(a.repeat):
            for gl, arch in itertools.product(leaders, ("centralized", "decentralized")):
                runs.append(one(a.bin, a.out, q, arch, a.duration, a.domain, a.time_scale, a.udp_only, a.group,
                                i + 1 if a.repeat > 1 else 0, gl))
                r = runs[-1]
                print(f"q {q:2d} {arch:13s}: leader host {r['leader_host_cpu_percent']:5.1f} % "
                      f"({'one process' if gl else 'estimator ' + estimator(r)}), "
                      f"follower host {r['follower_host_cpu_percent']:4.1f} % (its estimator "
                      f"{r['follower_estimator_cpu_percent']:4.1f} %, {r['follower_estimator_rss_mib']:4.1f} MiB), "
                      f"recorder {r['recorder_cpu_percent']:4.1f} %, x{a.time_scale:g}{' UDP' if a.udp_only else ''}, "
                      f"exit {r['exit']} "
                      f"({r['verdict']}, curved |rho - rho_des| {r['curved_rho_error_m'] * 1e3:.1f} mm)", flush=True)
    # One row per (q, leader, architecture): the runs' medians.
    rows = []
    for q in map(int, a.q.split(",")):
        for gl, arch in itertools.product(leaders, ("centralized", "decentralized")):
            mine = [r for r in runs if r["q"] == q and r["architecture"] == arch and r["group_leader"] == gl]
            row = dict(mine[0])
            for k, v in mine[0].items():
                if isinstance(v, float) and k != "time_scale":
                    row[k] = statistics.median(r[k] for r in mine)
            row["repeats"] = len(mine)
            row["runs"] = mine if len(mine) > 1 else None
            rows.append(row)
    path = os.path.join(a.out, "decentralized_scale.json")
    old = json.load(open(path)) if os.path.exists(path) else []
    key = lambda r: (r["q"], r["architecture"], r.get("time_scale", 1.0), r.get("udp_only", False), r.get("group", 0),
                     r.get("group_leader", False))
    keep = [r for r in old if key(r) not in {key(n) for n in rows}]
    json.dump(keep + rows, open(path, "w"), indent=1)
    print("\n| q | architecture | leader's host | x | leader host CPU / RSS | leader's estimator CPU / RSS | "
          "follower host CPU | follower's estimator CPU / RSS | recorder CPU |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(f"| {r['q']} | {r['architecture']} | {'one process' if r['group_leader'] else 'three processes'} | "
              f"{r['time_scale']:g} | {r['leader_host_cpu_percent']:.1f} % / {r['leader_host_rss_mib']:.1f} MiB | "
              f"{estimator(r)} | "
              f"{r['follower_host_cpu_percent']:.1f} % | {r['follower_estimator_cpu_percent']:.1f} % / "
              f"{r['follower_estimator_rss_mib']:.1f} MiB | {r['recorder_cpu_percent']:.1f} % |")

    # The target (the leader's host decentralized at most a third of
    # centralized) against its floor: the leader's camera and executor run in
    # both architectures, so even a plan that cost nothing leaves them.
    print()
    for q in map(int, a.q.split(",")):
        for gl in leaders:
            pair = {r["architecture"]: r for r in rows if r["q"] == q and r["group_leader"] == gl}
            cen, dec = pair.get("centralized"), pair.get("decentralized")
            if not cen or not dec or not cen["leader_host_cpu_percent"]:
                continue
            line = (f"q {q}, the leader's host as {'one process' if gl else 'three processes'}: decentralized / "
                    f"centralized {dec['leader_host_cpu_percent'] / cen['leader_host_cpu_percent']:.2f}x")
            if dec["leader_estimator_cpu_percent"] is not None:
                floor = dec["leader_host_cpu_percent"] - dec["leader_estimator_cpu_percent"]
                line += (f"; its camera and executor alone {floor:.1f} %, "
                         f"{floor / cen['leader_host_cpu_percent']:.2f}x of centralized (the least any plan could reach)")
            print(line)


if __name__ == "__main__":
    main()
