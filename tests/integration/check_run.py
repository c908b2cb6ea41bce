#!/usr/bin/env python3
"""Checks a distributed run (formation run --out RUN) against the in-process
simulator's output for the same scenario (formation sim --out SIM).

Each check prints PASS/FAIL with its figures; the exit code is 1 if any failed.
"""
import argparse
import csv
import glob
import json
import math
import sys
from collections import defaultdict

from checks import Checks


def final_ranges(path, t_from):
    """Mean true rho per follower over t >= t_from (first trial only)."""
    acc = defaultdict(list)
    with open(path) as f:
        rows = list(csv.DictReader(f))
    first = min(int(r["trial"]) for r in rows)
    for r in rows:
        if int(r["trial"]) == first and float(r["t"]) >= t_from:
            acc[int(r["follower"])].append(float(r["rho"]))
    return {k: sum(v) / len(v) for k, v in acc.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--run", required=True)
    ap.add_argument("--sim", required=True)
    ap.add_argument("--error-ratio", type=float, default=2.0,
                    help="curved-tract range error at most this times the simulator's (or --error-floor); "
                         "0: not checked")
    ap.add_argument("--error-floor", type=float, default=0.005, help="[m]")
    ap.add_argument("--final-window", type=float, default=0.0,
                    help="also compare each follower's mean range over the last this many seconds [s]")
    ap.add_argument("--final-tol", type=float, default=0.01, help="[m]")
    ap.add_argument("--range-contrast", action="store_true",
                    help="the paper's contrast: the range-estimate error larger on straight tracts than on curves")
    ap.add_argument("--processes", default="",
                    help="comma-separated process names the run must have had (e.g. estimator1,estimator2)")
    ap.add_argument("--lossless", action="store_true",
                    help="the record holds every sample each process reports it published")
    ap.add_argument("--record-at-least", type=float, default=None, metavar="F",
                    help="a best-effort record (formation run --record best-effort): the record holds at least "
                         "fraction F of what each process reports it published")
    ap.add_argument("--expect-rejections", action="store_true",
                    help="estimator, executors and cameras must all report refused samples")
    ap.add_argument("--active-sensing", action="store_true",
                    help="the leader flew active sensing (leader.csv): on every step, the excitation on for some "
                         "steps and off for others, the flown path within 0.1 m of the planned one")
    ap.add_argument("--expect-realtime", action="store_true",
                    help="the control path ran SCHED_FIFO (formation run --realtime), the recorder did not")
    a = ap.parse_args()

    run = json.load(open(f"{a.run}/summary.json"))
    sim = json.load(open(f"{a.sim}/summary.json"))
    check = Checks()

    check(run["follower_steps"] == run["steps_expected"],
          f"all steps recorded ({run['follower_steps']}/{run['steps_expected']})")
    s, c = run["phases"]["straight"], run["phases"]["curved"]
    # Not for a leader flying active sensing: its excitation is there to lift det J
    # on straight tracts (beside load, with its filters slower to converge, it is
    # on longer: a straight-tract median of 0.14 against 1.31 on curves).
    if not a.active_sensing and (s["det_j_median_abs"] > 0 or sim["phases"]["straight"]["det_j_median_abs"] > 0):
        check(s["det_j_median_abs"] < 0.1 * c["det_j_median_abs"],
              f"det J contrast straight {s['det_j_median_abs']:.4f} vs curved {c['det_j_median_abs']:.4f}")
    ref = sim["phases"]["curved"]["rho_error_mean_abs"]
    bound = max(a.error_ratio * ref, a.error_floor)
    print(f"     curved range error {c['rho_error_mean_abs']:.4f} m (sim {ref:.4f} m)")
    if a.error_ratio > 0:
        check(math.isfinite(c["rho_error_mean_abs"]) and c["rho_error_mean_abs"] <= bound,
              f"curved range error {c['rho_error_mean_abs']:.4f} m <= {bound:.4f} m (sim {ref:.4f} m)")
    if a.range_contrast:
        check(s["rho_estimate_error_mean_abs"] > c["rho_estimate_error_mean_abs"],
              f"range-estimate error straight {s['rho_estimate_error_mean_abs'] * 1e3:.2f} mm > curved "
              f"{c['rho_estimate_error_mean_abs'] * 1e3:.2f} mm")
    if a.processes:
        want = set(a.processes.split(","))
        have = set(run.get("resources", {}))
        # One launcher per host (formation run --host j): each other host's processes are in its host.json.
        for host in glob.glob(f"{a.run}/hosts/robot*/host.json"):
            have |= set(json.load(open(host)).get("resources", {}))
        check(want <= have, f"processes {sorted(want)} ran" + ("" if want <= have else f" (missing {sorted(want - have)})"))
    if a.final_window > 0:
        with open(f"{a.sim}/states.csv") as f:
            t_end = max(float(r["t"]) for r in csv.DictReader(f))
        fr = final_ranges(f"{a.run}/states.csv", t_end - a.final_window)
        fs = final_ranges(f"{a.sim}/states.csv", t_end - a.final_window)
        worst = max(abs(fr[k] - fs[k]) for k in fs)
        check(set(fr) == set(fs) and worst <= a.final_tol,
              f"{len(fr)} followers end in the simulator's formation (worst range gap {worst:.4f} m "
              f"over the last {a.final_window} s)")
    health = run.get("health", {})
    if a.lossless:
        lost = {k: v for k, v in run.get("lossless", {}).items() if v["recorded"] != v["published"]}
        check(run.get("lossless") and not lost,
              f"record lossless over {len(run.get('lossless', {}))} processes"
              + ("" if not lost else f": {lost}"))
    if a.record_at_least is not None:
        entries = run.get("lossless", {})
        short = {k: v for k, v in entries.items()
                 if v["published"] is None or v["recorded"] < a.record_at_least * v["published"]}
        got = sum(v["recorded"] for v in entries.values())
        want = sum(v["published"] or 0 for v in entries.values())
        check(run.get("record_reliability") == "best-effort" and entries and not short,
              f"{run.get('record_reliability')} record: {got} of {want} samples over {len(entries)} processes, "
              f"each at least {a.record_at_least:.0%}" + ("" if not short else f": {short}"))
    if a.expect_rejections:
        for role in ("estimator", "executor", "vision"):
            nodes = {k: v for k, v in health.items() if k.startswith(role)}
            counts = ", ".join("%s %d" % (k, v["rejected"]) for k, v in sorted(nodes.items()))
            check(nodes and all(v["rejected"] > 0 for v in nodes.values()),
                  f"{role}: every process counted refused samples ({counts})")
    if a.expect_realtime:
        rt = set(run.get("realtime_processes", []))
        control = {k for k in run["resources"] if k.startswith(("estimator", "vision", "executor", "group"))}
        check(control and control <= rt and "recorder" not in rt,
              f"SCHED_FIFO: {len(control & rt)} of {len(control)} control processes, recorder "
              + ("too" if "recorder" in rt else "not"))
    if a.active_sensing:
        with open(f"{a.run}/leader.csv") as f:
            rows = list(csv.DictReader(f))
        on = sum(r["excitation_on"] == "1" for r in rows)
        cross = max((abs(float(r["cross_track"])) for r in rows if r["cross_track"]), default=math.inf)
        check(rows and all(r["active"] == "1" for r in rows) and 0 < on < len(rows) and cross <= 0.1,
              f"active sensing: the excitation on for {on} of {len(rows)} steps, cross-track at most {cross * 1e3:.1f} mm")
    with open(f"{a.run}/states.csv") as f:
        finite = all(math.isfinite(float(x)) for r in csv.DictReader(f)
                     for k, x in r.items() if k in ("rho_hat", "psi_hat", "beta_hat", "nees") and x != "")
    check(finite, "every estimate finite")
    check.exit()


if __name__ == "__main__":
    main()
