#!/usr/bin/env python3
"""Active sensing (docs/active-sensing.md): formation sim Monte Carlo, the same
seeds for every variant, of the paper's simulation and wedge8 with the leader
as planned (off), weaving (the baseline) and choosing its excitation by a
receding horizon, for several corridor widths; per variant the straight- and
curved-tract figures (range error, estimate error, NEES in band and above,
median |det J|) and the whole run's range and estimate errors against the
leader's cross-track RMS and path-length ratio.
Writes OUT/active_sensing.json, OUT/active_sensing.md (the table) and
OUT/active_sensing.png (the Pareto plot: straight-tract range error against
cross-track RMS).
--slip SV,SW gives every follower a wheel slip (plant velocity_noise_sd
[m/s, rad/s], the leader none: docs/model.md, "Process noise");
--max-excitation A sets the excitation bound [rad/s] (default the scenario's 0.5).
Every variant runs with three filters (docs/model.md, "Estimator"): euler (the
paper's: Euler prediction, updates in rho), exact (the exact prediction,
updates in rho) and exact, 1/rho (the exact prediction, updates in the inverse
range: `formation sim --discretization --range-coordinates`), and the shipped
deploy/scenarios/paper_active_sensing.pbtxt against the paper's simulation with
the same filter.
Usage: active_sensing_study.py BIN_DIR SOURCE_DIR OUT_DIR [TRIALS] [SEED] [--slip SV,SW] [--max-excitation A]"""
import argparse, json, os, re, subprocess, sys

ap = argparse.ArgumentParser(usage=__doc__.splitlines()[-1])
ap.add_argument("bin_dir")
ap.add_argument("src")
ap.add_argument("out")
ap.add_argument("trials", nargs="?", type=int, default=15)
ap.add_argument("seed", nargs="?", type=int, default=1)
ap.add_argument("--slip", help="SV,SW: every follower's slip sd [m/s, rad/s]")
ap.add_argument("--max-excitation", type=float)
args = ap.parse_args()
bin_dir, src, out, trials, seed = args.bin_dir, args.src, args.out, args.trials, args.seed
slip = None
if args.slip:
    try:
        slip = [float(x) for x in args.slip.split(",")]
        assert len(slip) == 2 and min(slip) >= 0
    except (ValueError, AssertionError):
        ap.error(f"--slip takes SV,SW, two non-negative sds (got {args.slip})")
os.makedirs(out, exist_ok=True)

SCENARIOS = {"paper": "paper_simulation.pbtxt", "wedge8": "wedge8.pbtxt"}
CORRIDORS = [0.02, 0.05, 0.1]


TRIGGERS = {"plan": "", "uncertainty": " det_j_threshold: 0"}


def variant(base_text, policy, corridor, trigger):
    """The scenario with leader.active_sensing set (policy None: as planned).
    trigger plan: on while the plan leaves a range unobservable or uncertain;
    uncertainty: only while a follower's sigma_rho / rho_hat is above 2 %."""
    if policy is None:
        return base_text
    bound = f" max_excitation: {args.max_excitation}" if args.max_excitation else ""
    block = (f"  active_sensing {{ policy: {policy} corridor: {corridor}{bound}{TRIGGERS[trigger]} }}\n")
    # The leader block's closing brace: the first line that is exactly "}" after "leader {".
    start = base_text.index("leader {")
    end = base_text.index("\n}", start)
    return base_text[:end + 1] + block + base_text[end + 1:]


FILTERS = {"euler": ["--discretization", "euler", "--range-coordinates", "range"],
           "exact": ["--discretization", "exact", "--range-coordinates", "range"],
           "exact, 1/rho": ["--discretization", "exact", "--range-coordinates", "inverse"]}


def run(name, text, filter_name):
    d = f"{out}/{name}-{filter_name.replace(', 1/', '-inverse-')}"
    os.makedirs(d, exist_ok=True)
    path = f"{d}/scenario.pbtxt"
    open(path, "w").write(text)
    subprocess.run([f"{bin_dir}/formation", "sim", path, "--trials", str(trials), "--seed", str(seed), "--out", d,
                    *FILTERS[filter_name]], check=True, stdout=subprocess.DEVNULL)
    s = json.load(open(f"{d}/summary.json"))
    row = {"leader_cross_track_rms_m": s["leader"]["cross_track_rms_m"],
           "leader_path_length_ratio": s["leader"]["path_length_ratio"],
           "on_fraction": s["active_sensing"]["on_fraction"]}
    for phase in ("straight", "curved"):
        p = s["phases"][phase]
        for k in ("rho_error_mean_abs", "rho_estimate_error_mean_abs", "nees_in_band_fraction",
                  "nees_above_band_fraction", "det_j_median_abs"):
            row[f"{phase}_{k}"] = p[k]
    # The whole run: the phases' means weighted by their steps (the same trials and followers in each).
    n = {phase: s["phases"][phase]["steps"] for phase in ("straight", "curved")}
    for k in ("rho_error_mean_abs", "rho_estimate_error_mean_abs"):
        row[f"run_{k}"] = sum(n[ph] * row[f"{ph}_{k}"] for ph in n) / sum(n.values())
    return row


rows = []
for scen, file in SCENARIOS.items():
    base = open(f"{src}/deploy/scenarios/{file}").read()
    base = re.sub(r"(?m)^\s*active_sensing\s*\{[^}]*\}\s*$", "", base)
    if slip:
        # The followers' (the scenario's default), the leader's none: it moves as its input u_L.
        base = base.replace("leader {", "leader {\n  plant { velocity_noise_sd: [0, 0] }", 1)
        base += f"\nplant {{ velocity_noise_sd: [{slip[0]}, {slip[1]}] }}\n"
    for disc in FILTERS:
        rows.append(dict(scenario=scen, filter=disc, policy="off", trigger="-", corridor=None,
                         **run(f"{scen}-off", base, disc)))
        for trigger in TRIGGERS:
            for policy in ("WEAVE", "RECEDING_HORIZON"):
                for c in CORRIDORS:
                    rows.append(dict(scenario=scen, filter=disc, policy=policy.lower(), trigger=trigger, corridor=c,
                                     **run(f"{scen}-{trigger}-{policy.lower()}-{c}", variant(base, policy, c, trigger),
                                           disc)))
                print(f"{scen} {disc} {trigger} {policy} done", flush=True)
# The shipped scenario as it is (its own policy, bounds and trigger), with either filter.
if not slip:
    shipped = open(f"{src}/deploy/scenarios/paper_active_sensing.pbtxt").read()
    for disc in FILTERS:
        rows.append(dict(scenario="paper", filter=disc, policy="shipped", trigger="shipped", corridor=None,
                         **run("paper-shipped", shipped, disc)))
json.dump({"trials": trials, "seed": seed, "slip": slip, "max_excitation": args.max_excitation, "rows": rows}, open(f"{out}/active_sensing.json", "w"), indent=1)

mm = lambda x: f"{1000 * x:.2f}"
conditions = (f", followers' slip {slip[0] * 1e3:g} mm/s, {slip[1] * 1e3:g} mrad/s" if slip else "") + \
    (f", excitation bound {args.max_excitation:g} rad/s" if args.max_excitation else "")
lines = [f"{trials} trials, seed {seed}{conditions}, `formation sim` (tests/bench/active_sensing_study.py)", "",
         "| scenario | filter | leader | on while | corridor [m] | cross-track RMS [mm] | path ratio | on | straight: \\|rho - rho_des\\| [mm] "
         "| \\|rho_hat - rho\\| [mm] | NEES in / above band | median \\|det J\\| | curved: \\|rho - rho_des\\| [mm] "
         "| \\|rho_hat - rho\\| [mm] | NEES in / above band | whole run: \\|rho - rho_des\\| [mm] | \\|rho_hat - rho\\| [mm] |",
         "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
for r in rows:
    lines.append(
        f"| {r['scenario']} | {r['filter']} | {r['policy']} | {r['trigger']} | {r['corridor'] if r['corridor'] else '-'} | "
        f"{mm(r['leader_cross_track_rms_m'])} | {r['leader_path_length_ratio']:.4f} | {100 * r['on_fraction']:.0f} % | "
        f"{mm(r['straight_rho_error_mean_abs'])} | {mm(r['straight_rho_estimate_error_mean_abs'])} | "
        f"{100 * r['straight_nees_in_band_fraction']:.0f} / {100 * r['straight_nees_above_band_fraction']:.0f} % | "
        f"{r['straight_det_j_median_abs']:.3f} | {mm(r['curved_rho_error_mean_abs'])} | "
        f"{mm(r['curved_rho_estimate_error_mean_abs'])} | {100 * r['curved_nees_in_band_fraction']:.0f} / "
        f"{100 * r['curved_nees_above_band_fraction']:.0f} % | {mm(r['run_rho_error_mean_abs'])} | "
        f"{mm(r['run_rho_estimate_error_mean_abs'])} |")
open(f"{out}/active_sensing.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    sys.exit(0)
fig, axes = plt.subplots(3, 2, figsize=(11, 12.6))
for ax, (disc, scen) in zip(axes.flat, [(d, s) for d in FILTERS for s in SCENARIOS]):
    for (policy, trigger), marker in ((("off", "-"), "s"), (("weave", "plan"), "o"), (("receding_horizon", "plan"), "^"),
                                      (("weave", "uncertainty"), "x"), (("receding_horizon", "uncertainty"), "v"),
                                      (("shipped", "shipped"), "*")):
        pts = [r for r in rows if r["scenario"] == scen and r["filter"] == disc and r["policy"] == policy and
               r["trigger"] == trigger]
        if not pts:
            continue
        ax.plot([1000 * r["leader_cross_track_rms_m"] for r in pts],
                [1000 * r["straight_rho_estimate_error_mean_abs"] for r in pts], marker=marker,
                label=policy if policy == "off" else "paper_active_sensing.pbtxt" if policy == "shipped"
                else f"{policy}, on while {trigger}")
        for r in pts:
            if r["corridor"]:
                ax.annotate(f"{r['corridor']} m", (1000 * r["leader_cross_track_rms_m"],
                                                  1000 * r["straight_rho_estimate_error_mean_abs"]), fontsize=8)
    ax.set_title(f"{scen}, filter {disc}: straight tracts, {trials} trials")
    ax.set_xlabel("leader cross-track RMS [mm]")
    ax.set_ylabel("mean |rho_hat - rho| [mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(f"{out}/active_sensing.png", dpi=120)
