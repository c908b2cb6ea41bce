#!/usr/bin/env python3
"""Renders the paper's Fig. 4 from a run directory written by `formation sim`
or `formation run`: (a) trajectories of the first trial with the robots drawn
every 2 s, (b) trial-mean NEES with its 95% band, (c) det(Jbar) of follower 1.
Straight tracts of the leader are shaded. Writes DIR/fig4.png and one PNG per panel."""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def load(run_dir):
    path = run_dir / "states.csv"
    print(f"reading {path} ({path.stat().st_size / 1e6:.1f} MB)...", flush=True)
    data = np.genfromtxt(path, delimiter=",", names=True)
    if data.size == 0:
        sys.exit(f"{run_dir}/states.csv: no rows")
    summary = json.loads((run_dir / "summary.json").read_text())
    return np.atleast_1d(data), summary


def straight_spans(t, theta):
    """Intervals where the leader does not turn (|omega| < 1e-6)."""
    if len(t) < 2:
        return []
    dt = np.diff(t)
    dth = np.angle(np.exp(1j * np.diff(theta)))
    omega = np.divide(dth, dt, out=np.zeros_like(dth), where=dt > 0)
    straight = np.abs(omega) < 1e-6
    spans, start = [], None
    for k, s in enumerate(straight):
        if s and start is None:
            start = t[k]
        if not s and start is not None:
            spans.append((start, t[k]))
            start = None
    if start is not None:
        spans.append((start, t[-1]))
    return spans


def shade(ax, spans):
    for a, b in spans:
        ax.axvspan(a, b, color="0.9", zorder=0)


def robot(ax, x, y, th, color, size=0.06):
    pts = np.array([[size, 0], [-size * 0.6, size * 0.5], [-size * 0.6, -size * 0.5]])
    c, s = np.cos(th), np.sin(th)
    rot = pts @ np.array([[c, s], [-s, c]])
    ax.fill(rot[:, 0] + x, rot[:, 1] + y, color=color, alpha=0.8, lw=0)


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: formation_plot.py RUN_DIR")
    run_dir = Path(sys.argv[1])
    d, summary = load(run_dir)
    print(f"drawing Fig. 4 from {len(d)} rows...", flush=True)
    first = d[d["trial"] == d["trial"].min()]
    followers = sorted(set(first["follower"].astype(int)))
    f1 = first[first["follower"] == followers[0]]
    t = f1["t"]
    spans = straight_spans(t, f1["theta_l"])
    colors = plt.cm.tab10(np.arange(len(followers) + 1) % 10)

    fig, axes = plt.subplots(1, 3, figsize=(18, 5.5))
    ax = axes[0]
    ax.plot(f1["x_l"], f1["y_l"], color=colors[0], label="leader")
    period = max(1, int(round(2.0 / max(t[1] - t[0], 1e-9)))) if len(t) > 1 else 1
    for k in range(0, len(f1), period):
        robot(ax, f1["x_l"][k], f1["y_l"][k], f1["theta_l"][k], colors[0])
    for j, fid in enumerate(followers):
        fr = first[first["follower"] == fid]
        ax.plot(fr["x_f"], fr["y_f"], color=colors[j + 1], label=f"follower {fid}", lw=1)
        if len(followers) <= 16:
            for k in range(0, len(fr), period):
                robot(ax, fr["x_f"][k], fr["y_f"][k], fr["theta_f"][k], colors[j + 1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("(a) trajectories (robots every 2 s)")
    if len(followers) <= 8:
        ax.legend(loc="best", fontsize=8)

    ax = axes[1]
    trials = int(summary.get("trials", 1))
    steps = sorted(set(d["t"]))
    joint = {}
    for row_t, nees in zip(d["t"], d["nees"]):
        joint[row_t] = joint.get(row_t, 0.0) + nees
    ts = np.array(steps)
    mean_nees = np.array([joint[s] / trials for s in steps])
    lo, hi = summary["nees_band"]
    shade(ax, spans)
    ax.semilogy(ts, mean_nees, lw=0.8, label=f"mean NEES ({trials} trials)")
    ax.axhline(lo, color="r", ls="--", lw=0.8, label=f"95% band [{lo:.2f}, {hi:.2f}]")
    ax.axhline(hi, color="r", ls="--", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_title("(b) NEES and 95% bounds")
    ax.legend(loc="upper right", fontsize=8)

    ax = axes[2]
    shade(ax, spans)
    ax.plot(t, f1["det_j"], lw=0.8)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_title(f"(c) det(Jbar), follower {followers[0]} (straight tracts shaded)")

    fig.tight_layout()
    out = run_dir / "fig4.png"
    fig.savefig(out, dpi=110)
    for i, name in enumerate(["fig4a_trajectories", "fig4b_nees", "fig4c_det_j"]):
        extent = axes[i].get_tightbbox(fig.canvas.get_renderer()).transformed(
            fig.dpi_scale_trans.inverted())
        fig.savefig(run_dir / f"{name}.png", bbox_inches=extent.expanded(1.02, 1.02), dpi=110)
    print(f"wrote {out} and fig4a/b/c PNGs in {run_dir}")


if __name__ == "__main__":
    main()
