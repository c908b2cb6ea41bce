#!/usr/bin/env python3
"""Renders the paper's Fig. 4 from a run directory written by `formation sim`
or `formation run`: (a) trajectories of the first trial with the robots drawn
every 2 s, (b) trial-mean NEES with its 95 % band, (c) det(Jbar) of each
follower, (d) each follower's range estimate error rho_hat - rho with its
+-2 sigma (first trial). The straight tracts (the leader's planned omega = 0,
as the summary's phases) are shaded; a value that is unknown (NEES without
truth) is a gap, not a drop to zero. Writes DIR/fig4.FORMAT and one file per
panel (fig4a_trajectories, fig4b_nees, fig4c_det_j, fig4d_range_error).
With active sensing (leader.csv), (a) also draws the leader's planned path dashed.
Usage: formation_plot.py RUN_DIR [png|pdf|svg]"""
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator  # noqa: E402

plt.rcParams.update({"font.size": 11, "legend.fontsize": 10, "axes.titlesize": 12})


def load(run_dir):
    path = run_dir / "states.csv"
    print(f"reading {path} ({path.stat().st_size / 1e6:.1f} MB)...", flush=True)
    data = np.genfromtxt(path, delimiter=",", names=True)
    if data.size == 0:
        sys.exit(f"{run_dir}/states.csv: no rows")
    summary = json.loads((run_dir / "summary.json").read_text())
    return np.atleast_1d(data), summary


def spans_where(t, mask):
    """[(t_start, t_end)] of the runs of True in mask (t ascending)."""
    spans, start = [], None
    for k, m in enumerate(mask):
        if m and start is None:
            start = t[k]
        if not m and start is not None:
            spans.append((start, t[k]))
            start = None
    if start is not None and len(t):
        spans.append((start, t[-1]))
    return spans


def straight_spans(f1):
    """The straight tracts: the leader's planned omega_l = 0 (the summary's
    phases). Older run directories have no omega_l column: then none."""
    if "omega_l" not in f1.dtype.names:
        return []
    return spans_where(f1["t"], f1["omega_l"] == 0.0)


def shade(ax, spans):
    for i, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color="0.9", zorder=0, label="straight tract" if i == 0 else None)


def robot(ax, x, y, th, color, size=0.06):
    pts = np.array([[size, 0], [-size * 0.6, size * 0.5], [-size * 0.6, -size * 0.5]])
    c, s = np.cos(th), np.sin(th)
    rot = pts @ np.array([[c, s], [-s, c]])
    ax.fill(rot[:, 0] + x, rot[:, 1] + y, color=color, alpha=0.8, lw=0)


def trial_mean(d, column):
    """Per step, the mean over the rows (followers and trials) that know the value (NaN: none does)."""
    ts = np.unique(d["t"])
    idx = np.searchsorted(ts, d["t"])
    v = d[column]
    known = np.isfinite(v)
    sums = np.bincount(idx[known], weights=v[known], minlength=len(ts))
    counts = np.bincount(idx[known], minlength=len(ts))
    mean = np.full(len(ts), np.nan)
    mean[counts > 0] = sums[counts > 0] / counts[counts > 0]
    return ts, mean


def main():
    if len(sys.argv) not in (2, 3):
        sys.exit("usage: formation_plot.py RUN_DIR [png|pdf|svg]")
    run_dir = Path(sys.argv[1])
    fmt = sys.argv[2] if len(sys.argv) == 3 else "png"
    if fmt not in ("png", "pdf", "svg"):
        sys.exit(f"format must be png, pdf or svg (got {fmt})")
    d, summary = load(run_dir)
    print(f"drawing Fig. 4 from {len(d)} rows...", flush=True)
    first = d[d["trial"] == d["trial"].min()]
    followers = sorted(set(first["follower"].astype(int)))
    f1 = first[first["follower"] == followers[0]]
    t = f1["t"]
    spans = straight_spans(f1)
    colors = plt.cm.tab10(np.arange(len(followers) + 1) % 10)
    trials = int(summary.get("trials", 1))

    fig, axes = plt.subplots(2, 2, figsize=(15, 10.5))
    axes = axes.ravel()
    ax = axes[0]
    ax.plot(f1["x_l"], f1["y_l"], color=colors[0], label="leader")
    # Active sensing (leader.csv): the leader's planned path beside the flown one.
    leader_csv = run_dir / "leader.csv"
    if leader_csv.exists():
        lc = np.atleast_1d(np.genfromtxt(leader_csv, delimiter=",", names=True))
        lc = lc[(lc["trial"] == d["trial"].min()) & (lc["active"] == 1)] if lc.size else lc
        if lc.size:
            ax.plot(lc["planned_x_l"], lc["planned_y_l"], color=colors[0], ls="--", lw=1,
                    label="leader's plan (active sensing)")
    period = max(1, int(round(2.0 / max(t[1] - t[0], 1e-9)))) if len(t) > 1 else 1
    for k in range(0, len(f1), period):
        robot(ax, f1["x_l"][k], f1["y_l"][k], f1["theta_l"][k], colors[0])
    for j, fid in enumerate(followers):
        fr = first[first["follower"] == fid]
        ax.plot(fr["x_f"], fr["y_f"], color=colors[j + 1], label=f"follower {fid}", lw=1)
        if len(followers) <= 16:
            for k in range(0, len(fr), period):
                robot(ax, fr["x_f"][k], fr["y_f"][k], fr["theta_f"][k], colors[j + 1])
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("(a) trajectories (robots every 2 s)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), ncol=1 if len(followers) <= 12 else 2)

    ax = axes[1]
    # The summary's band is for the joint NEES of all followers (q x 3 dof):
    # per step the followers' sum, averaged over the trials (from the rows that know it).
    ts, mean_nees = trial_mean(d, "nees")
    mean_nees = mean_nees * len(followers)
    lo, hi = summary["nees_band"]
    shade(ax, spans)
    ax.semilogy(ts, mean_nees, lw=0.8, label=f"mean NEES ({trials} trial{'s' if trials != 1 else ''})")
    ax.axhline(lo, color="r", ls="--", lw=0.8, label=f"95 % band [{lo:.2f}, {hi:.2f}]")
    ax.axhline(hi, color="r", ls="--", lw=0.8)
    # Labels at 1, 2 and 5 of every decade: readable values, not one label per decade.
    ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0), numticks=30))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"NEES (mean over trials, {summary.get('nees_dof', 3 * len(followers))} dof)")
    ax.set_title("(b) NEES and its 95 % band")
    ax.legend(loc="upper right")

    ax = axes[2]
    shade(ax, spans)
    for j, fid in enumerate(followers):
        fr = first[first["follower"] == fid]
        ax.plot(fr["t"], fr["det_j"], lw=0.8, color=colors[j + 1], label=f"follower {fid}")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("det(Jbar) = (psi_dot + omega_L) / rho  [1/(m s)]")
    ax.set_title("(c) det(Jbar) (Eq. 13)")
    ax.legend(loc="upper right", ncol=2 if len(followers) > 4 else 1)

    ax = axes[3]
    shade(ax, spans)
    have_sd = "sd_rho" in d.dtype.names
    for j, fid in enumerate(followers):
        fr = first[first["follower"] == fid]
        err = fr["rho_hat"] - fr["rho"]
        ax.plot(fr["t"], err, lw=0.8, color=colors[j + 1], label=f"follower {fid}: rho_hat - rho")
        if have_sd:
            ax.fill_between(fr["t"], -2 * fr["sd_rho"], 2 * fr["sd_rho"], color=colors[j + 1], alpha=0.15, lw=0,
                            label=f"follower {fid}: +-2 sigma" if j < 4 else None)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("range estimate error [m]")
    ax.set_title("(d) range estimate error" + (" and +-2 sigma (the filter's)" if have_sd else ""))
    ax.legend(loc="upper right", ncol=2 if len(followers) > 4 else 1)
    lim = np.nanpercentile(np.abs(first["rho_hat"] - first["rho"]), 99.5) * 1.5 if len(first) else 1
    if np.isfinite(lim) and lim > 0:
        ax.set_ylim(-lim, lim)

    fig.tight_layout()
    out = run_dir / f"fig4.{fmt}"
    fig.savefig(out, dpi=110)
    for i, name in enumerate(["fig4a_trajectories", "fig4b_nees", "fig4c_det_j", "fig4d_range_error"]):
        extent = axes[i].get_tightbbox(fig.canvas.get_renderer()).transformed(fig.dpi_scale_trans.inverted())
        fig.savefig(run_dir / f"{name}.{fmt}", bbox_inches=extent.expanded(1.02, 1.02), dpi=110)
    print(f"wrote {out} and fig4a/b/c/d.{fmt} in {run_dir}")


if __name__ == "__main__":
    main()
