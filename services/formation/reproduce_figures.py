#!/usr/bin/env python3
"""The paper's Fig. 4 and Fig. 7 in its layout, from `formation reproduce DIR`.

Fig. 4 (Section V-A, DIR/V-A): (a) the robots' trajectories of the first trial,
the robots drawn every 2 s; (b) the trial-mean NEES of every follower's state
with its 95 % band; (c) det(Jbar) of follower 1. Fig. 7 (Section V-B, DIR/V-B):
(a) rho - rho_hat, (b) rho_des - rho_hat, (c) det(Jbar), the first trial and the
trials' mean. Straight tracts, as the scenario plans them (DIR/report.json),
are shaded; a step without a NEES (no truth) is a gap, not a zero. Writes
DIR/fig4.{png,pdf} and DIR/fig7.{png,pdf}.
"""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

plt.rcParams.update({"font.size": 10, "axes.titlesize": 10, "legend.fontsize": 9})


def load(d):
    data = np.genfromtxt(d / "states.csv", delimiter=",", names=True)
    if data.size == 0:
        sys.exit(f"{d}/states.csv: no rows")
    return np.atleast_1d(data), json.loads((d / "summary.json").read_text())


def shade(ax, spans):
    for a, b in spans:
        ax.axvspan(a, b, color="0.88", zorder=0, lw=0)


def robot(ax, x, y, th, color, size=0.06):
    pts = np.array([[size, 0], [-size * 0.6, size * 0.5], [-size * 0.6, -size * 0.5]])
    c, s = np.cos(th), np.sin(th)
    rot = pts @ np.array([[c, s], [-s, c]])
    ax.fill(rot[:, 0] + x, rot[:, 1] + y, color=color, alpha=0.85, lw=0)


def save(fig, out):
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(out.with_suffix("." + ext), dpi=150)
    print(f"wrote {out.with_suffix('.png')}, {out.with_suffix('.pdf')}")


def fig4(d, out, spans):
    data, summary = load(d)
    first = data[data["trial"] == 1]
    followers = sorted(set(first["follower"].astype(int)))
    colors = ["k", "tab:blue", "tab:red", "tab:green"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), gridspec_kw={"width_ratios": [1.1, 1, 1]})
    ax = axes[0]
    f1 = first[first["follower"] == followers[0]]
    tc = f1["t"][1] - f1["t"][0]
    every = max(1, int(round(2.0 / tc)))
    ax.plot(f1["x_l"], f1["y_l"], color=colors[0], lw=1, label="leader")
    for k in range(0, len(f1), every):
        robot(ax, f1["x_l"][k], f1["y_l"][k], f1["theta_l"][k], colors[0])
    for j, f in enumerate(followers):
        r = first[first["follower"] == f]
        c = colors[(j + 1) % len(colors)]
        ax.plot(r["x_f"], r["y_f"], color=c, lw=1, label=f"follower {f}")
        for k in range(0, len(r), every):
            robot(ax, r["x_f"][k], r["y_f"][k], r["theta_f"][k], c)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("(a) trajectories, trial 1 (robots every 2 s)")
    ax.legend(loc="best")

    # (b) per step, the mean over trials of the joint NEES (the sum over followers).
    trials = int(summary["trials"])
    steps = np.rint(data["t"] / tc).astype(int)
    n = steps.max() + 1
    joint = np.zeros(n)
    missing = np.zeros(n, dtype=bool)
    np.add.at(joint, steps, np.nan_to_num(data["nees"]))
    np.logical_or.at(missing, steps, np.isnan(data["nees"]))
    mean = joint / trials
    mean[missing] = np.nan
    t = np.arange(n) * tc
    lo, hi = summary["nees_band"]
    ax = axes[1]
    shade(ax, spans)
    ax.semilogy(t, mean, lw=0.8, color="tab:blue", label=f"NEES, mean of {trials} trials")
    ax.axhline(lo, color="tab:red", ls="--", lw=0.9, label=f"95 % bounds [{lo:.2f}, {hi:.2f}]")
    ax.axhline(hi, color="tab:red", ls="--", lw=0.9)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"NEES ({3 * len(followers)} dof)")
    ax.set_title("(b) NEES and 95 % bounds (straight tracts shaded)")
    ax.legend(loc="upper right")

    ax = axes[2]
    shade(ax, spans)
    ax.plot(f1["t"], f1["det_j"], lw=0.8, color="tab:blue")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"det($\bar J$)")
    ax.set_title(f"(c) det(Jbar), follower {followers[0]}, trial 1")
    save(fig, out)


def fig7(d, out, spans):
    data, summary = load(d)
    trials = int(summary["trials"])
    first = data[data["trial"] == 1]
    tc = first["t"][1] - first["t"][0]
    steps = np.rint(data["t"] / tc).astype(int)
    n = steps.max() + 1
    t = np.arange(n) * tc

    def mean_of(v):
        s = np.zeros(n)
        np.add.at(s, steps, v)
        return s / trials

    panels = [
        ("(a) observation error", r"$\rho - \hat\rho$ [m]", first["rho"] - first["rho_hat"],
         mean_of(data["rho"] - data["rho_hat"])),
        ("(b) control error", r"$\rho^{des} - \hat\rho$ [m]", first["rho_des"] - first["rho_hat"],
         mean_of(data["rho_des"] - data["rho_hat"])),
        ("(c) det(Jbar)", r"det($\bar J$)", first["det_j"], mean_of(data["det_j"])),
    ]
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for ax, (title, ylabel, one, mean) in zip(axes, panels):
        shade(ax, spans)
        ax.plot(first["t"], one, lw=0.8, color="tab:blue", label="trial 1")
        if trials > 1:
            ax.plot(t, mean, lw=0.8, color="tab:orange", label=f"mean of {trials} trials")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(ylabel)
        ax.set_title(title + " (straight tracts shaded)")
        ax.legend(loc="upper left")
    axes[-1].set_xlabel("t [s]")
    save(fig, out)


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: formation_reproduce_figures.py DIR (written by formation reproduce)")
    d = Path(sys.argv[1])
    meta = json.loads((d / "report.json").read_text())["meta"]
    spans = meta["straight_tracts"]
    fig4(d / "V-A", d / "fig4", spans["V-A"])
    fig7(d / "V-B", d / "fig7", spans["V-B"])


if __name__ == "__main__":
    main()
