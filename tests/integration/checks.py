"""PASS/FAIL checks of the integration tests: each check prints its verdict and
figures; exit() ends the test with code 1 if any failed."""
import sys


def timing_only(summary):
    """Whether a run's verdict is ok or degraded only for missed deadlines
    (beside CPU load), not for anything lost, refused, foreign or insecure."""
    return all(c["timing"] for c in summary["verdict_causes"])


def steps_of(summary):
    """A run's control steps (its summary counts follower-steps)."""
    return summary["steps_expected"] // summary["followers"]


def frames_on_time(summary):
    """The lowest share of its frames any camera of a run published (a frame not
    on time is not sent: runtime deadlines)."""
    return min(h["published"] for k, h in summary["health"].items() if k.startswith("vision")) / steps_of(summary)


def kept_real_time(summary):
    """Whether a real-time run kept its cameras' deadlines (every camera at least
    98 % of its frames): only then are its errors comparable with another run's
    or the simulator's. Beside CPU load (steal.py and a busy loop) the cameras
    miss 10-25 % of their frames and the curved-tract range error grows 1.3-1.6x
    with them: that is the machine, and a test judges it apart."""
    return frames_on_time(summary) >= 0.98


class Checks:
    def __init__(self):
        self.ok = True

    def __call__(self, cond, what):
        print(("PASS " if cond else "FAIL ") + what)
        self.ok &= bool(cond)
        return bool(cond)

    def exit(self):
        sys.exit(0 if self.ok else 1)


def formation_error(states, follower, t0, t1, rho_des):
    """Mean |rho - rho_des| of `follower` over t0 <= t < t1 in a run's states.csv
    rows, and how many steps that is (inf, 0 without any)."""
    v = [abs(float(r["rho"]) - rho_des) for r in states if r["follower"] == str(follower) and t0 <= float(r["t"]) < t1]
    return (sum(v) / len(v) if v else float("inf")), len(v)


def read_poses(path, tc):
    """A run's poses.csv as {robot: {step: (x, y)}}."""
    import csv
    poses = {}
    for r in csv.DictReader(open(path)):
        poses.setdefault(int(r["robot"]), {})[round(float(r["t"]) / tc)] = (float(r["x"]), float(r["y"]))
    return poses


def last_moving_step(steps, k0, k1):
    """The last step k in [k0, k1) after which the robot moved (its pose k + 1
    differs from pose k), or k0 if it never did; steps: {step: (x, y)}."""
    moving = [k for k in range(k0, k1) if k in steps and k + 1 in steps
              and abs(steps[k + 1][0] - steps[k][0]) + abs(steps[k + 1][1] - steps[k][1]) > 1e-9]
    return max(moving, default=k0)
