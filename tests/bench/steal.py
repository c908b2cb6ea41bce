#!/usr/bin/env python3
"""Emulates a noisy host (hypervisor steal, a neighbour's bursts) beside a run.

On each CPU a SCHED_FIFO spinner (priority 50: above the control path's
`--realtime 10`) takes BURST ms, then sleeps a random 0.5-1.5 x (PERIOD - BURST)
ms, starting at a random phase. Nothing below priority 50 runs on that CPU
during a burst, as when the hypervisor takes the vCPU away.

    sudo tests/bench/steal.py --burst-ms 40 --period-ms 250 --seconds 60 &
    ctest --test-dir build -R discovery_server

The kernel's RT throttling (sched_rt_runtime_us, 95 % by default) bounds the
share a spinner can take. Needs root (or CAP_SYS_NICE) for SCHED_FIFO.
"""
import argparse
import os
import random
import signal
import sys
import time


def spin(cpu, burst, period, priority, end):
    os.sched_setaffinity(0, {cpu})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    rnd = random.Random(cpu)
    time.sleep(rnd.random() * period)
    while time.monotonic() < end:
        t0 = time.monotonic()
        while time.monotonic() - t0 < burst:
            pass
        time.sleep(max(0.0, period - burst) * (0.5 + rnd.random()))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--burst-ms", type=float, default=40.0, help="length of each burst [ms]")
    ap.add_argument("--period-ms", type=float, default=250.0, help="mean time from one burst's start to the next [ms]")
    ap.add_argument("--seconds", type=float, default=60.0, help="how long to run [s]")
    ap.add_argument("--priority", type=int, default=50, help="SCHED_FIFO priority of the spinners")
    a = ap.parse_args()
    if not (0 < a.burst_ms < a.period_ms):
        sys.exit(f"steal.py: --burst-ms must be in (0, --period-ms) (got {a.burst_ms} and {a.period_ms})")
    if not (1 <= a.priority <= 99):
        sys.exit(f"steal.py: --priority must be in [1, 99] (got {a.priority})")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(a.priority))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except PermissionError:
        sys.exit("steal.py: SCHED_FIFO needs root or CAP_SYS_NICE")
    end = time.monotonic() + a.seconds
    children = []
    for cpu in sorted(os.sched_getaffinity(0)):
        pid = os.fork()
        if pid == 0:
            spin(cpu, a.burst_ms / 1e3, a.period_ms / 1e3, a.priority, end)
            os._exit(0)
        children.append(pid)
    print(f"steal.py: {len(children)} spinners, {a.burst_ms:g} ms every {a.period_ms:g} ms "
          f"(about {100 * a.burst_ms / a.period_ms:.0f} % of each CPU) for {a.seconds:g} s", flush=True)
    def stop(*_):
        for pid in children:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        sys.exit(0)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    for pid in children:
        os.waitpid(pid, 0)


if __name__ == "__main__":
    main()
