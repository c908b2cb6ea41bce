"""PASS/FAIL checks of the integration tests: each check prints its verdict and
figures; exit() ends the test with code 1 if any failed."""
import sys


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
