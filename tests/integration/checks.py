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
