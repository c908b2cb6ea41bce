#!/usr/bin/env python3
"""Plots DIR/delay.json (formation delay-sweep): curved-tract range error and
range-estimate error versus injected delay, naive vs delay-aware, one panel
pair per link, into DIR/delay.png."""
import json
import sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt


def main(out):
    rows = json.load(open(f"{out}/delay.json"))
    links = sorted({r["link"] for r in rows}, key=lambda l: [x["link"] for x in rows].index(l))
    fig, axes = plt.subplots(2, len(links), figsize=(5.5 * len(links), 7), squeeze=False)
    for c, link in enumerate(links):
        for r_i, (key, label) in enumerate([("rho_error_mean_abs", "|rho - rho_des| [m]"),
                                            ("rho_estimate_error_mean_abs", "|rho_hat - rho| [m]")]):
            ax = axes[r_i][c]
            for est, style in (("naive", "o-"), ("delay-aware", "s-")):
                pts = sorted((r["delay_ms"], r[key]) for r in rows if r["link"] == link and r["estimator"] == est)
                ax.plot([p[0] for p in pts], [max(p[1], 1e-5) for p in pts], style, label=est.replace("_", "-"))
            ax.set_yscale("log")
            ax.set_xlabel(f"delay on {link} [ms]")
            ax.set_ylabel(label)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend()
            if r_i == 0:
                ax.set_title(f"link {link}: curved tracts, mean over trials")
    fig.tight_layout()
    fig.savefig(f"{out}/delay.png", dpi=110)


if __name__ == "__main__":
    main(sys.argv[1])
