#!/usr/bin/python3
"""Where the project's processes' threads spend a run: per role and thread,
CPU, time spent runnable but waiting for a CPU (run-queue wait), wake-ups.

usage: thread_times.py [--delay S] [--interval S]

Reads /proc/PID/task/TID/schedstat (CPU ns, run-queue wait ns, time slices)
and status (voluntary context switches) of every running formation_* process
(not the machine probe) at the start and the end of the interval. A role is
the executable without its prefix, with 0 or F after it for the leader's or a
follower's (--robot N); a thread is its index among the process's threads by
thread id (t0 the main thread; the others in the order Fast DDS made them:
with this build t2 its event thread, t3-t6 discovery receive threads, t7 the
shared-memory data listener). Figures are per process of the role: the mean
over its processes. Run it beside a run (docs/scaling.md, "Where a process's
2 % goes"); a process that starts or ends within the interval is left out.
"""
import argparse
import collections
import os
import re
import sys
import time


def snapshot():
    """{(pid, tid): (role, thread, cpu_ns, wait_ns, slices, voluntary)} of formation_* processes."""
    out = {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            argv = [a.decode() for a in open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")]
            exe = os.path.basename(argv[0])
            if not exe.startswith("formation_") or exe == "formation_machine_probe":
                continue
            role = exe[len("formation_"):]
            if "--robot" in argv[:-1]:
                role += "0" if argv[argv.index("--robot") + 1] == "0" else "F"
            for i, tid in enumerate(sorted(os.listdir(f"/proc/{pid}/task"), key=int)):
                cpu, wait, slices = map(int, open(f"/proc/{pid}/task/{tid}/schedstat").read().split())
                status = open(f"/proc/{pid}/task/{tid}/status").read()
                voluntary = int(re.search(r"^voluntary_ctxt_switches:\s+(\d+)", status, re.M).group(1))
                out[(pid, tid)] = (role, f"t{i}", cpu, wait, slices, voluntary)
        except (OSError, ValueError, AttributeError, IndexError):
            continue  # the process ended while being read
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--delay", type=float, default=0.0, help="seconds to wait before the interval")
    ap.add_argument("--interval", type=float, default=10.0, help="seconds measured")
    ap.add_argument("--min-rate", type=float, default=5.0,
                    help="leave out threads with fewer time slices a second than this")
    a = ap.parse_args()
    if a.interval <= 0:
        sys.exit("thread_times.py: --interval must be > 0")
    time.sleep(a.delay)
    before, t0 = snapshot(), time.monotonic()
    if not before:
        sys.exit("thread_times.py: no formation_* process is running")
    time.sleep(a.interval)
    after, dt = snapshot(), time.monotonic() - t0
    sums = collections.defaultdict(lambda: [0, 0, 0, 0, set()])
    for key, (role, thread, cpu, wait, slices, voluntary) in after.items():
        if key not in before:
            continue
        s = sums[(role, thread)]
        s[0] += cpu - before[key][2]
        s[1] += wait - before[key][3]
        s[2] += slices - before[key][4]
        s[3] += voluntary - before[key][5]
        s[4].add(key[0])
    print(f"{dt:.1f} s; per process of the role:")
    print(f"{'role':12s} {'thread':6s} {'procs':>5s} {'CPU %':>7s} {'waiting %':>9s} {'slices/s':>9s} "
          f"{'voluntary/s':>11s} {'us CPU/slice':>12s} {'us waiting/slice':>16s}")
    total = 0.0
    for (role, thread), (cpu, wait, slices, voluntary, pids) in sorted(sums.items()):
        n = len(pids)
        total += cpu
        if slices / dt / n < a.min_rate:
            continue
        print(f"{role:12s} {thread:6s} {n:5d} {100 * cpu / 1e9 / dt / n:7.2f} {100 * wait / 1e9 / dt / n:9.2f} "
              f"{slices / dt / n:9.1f} {voluntary / dt / n:11.1f} {cpu / 1e3 / max(slices, 1):12.1f} "
              f"{wait / 1e3 / max(slices, 1):16.1f}")
    print(f"all formation_* threads: {100 * total / 1e9 / dt:.1f} % of a core")


if __name__ == "__main__":
    main()
