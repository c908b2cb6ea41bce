#!/usr/bin/env python3
"""Centralized against decentralized under link delay and loss
(docs/decentralized.md, study (1)): `formation delay-sweep` of the paper's
simulation, the same seed and trials for every point, centralized with the
delay on the followers' cameras and on the commands together (eta+cmd: the
loop closes over both hops), decentralized with it on the leader camera's
view-angles and the leader's input together (xi+leader_input: what each
follower's host receives), loss 0 and 10 % on the same links, the paper's
(naive) estimator and the delay-aware one. Curved-tract figures (where the
range is observable): mean |rho - rho_des| (formation error) and mean
|rho_hat - rho| (range-estimate error).
Writes OUT/decentralized.json, OUT/decentralized.md (the table, and per
variant the largest delay keeping the curved-tract range error under 5 mm)
and OUT/decentralized.png.
Usage: decentralized_study.py BIN_DIR SOURCE_DIR OUT_DIR [TRIALS] [SEED]"""
import json, os, subprocess, sys

bin_dir, src, out = sys.argv[1:4]
trials = int(sys.argv[4]) if len(sys.argv) > 4 else 15
seed = int(sys.argv[5]) if len(sys.argv) > 5 else 1
os.makedirs(out, exist_ok=True)
scenario = f"{src}/deploy/scenarios/paper_simulation.pbtxt"
DELAYS = "0,20,50,100,200,400ms"
ARCH = {"centralized": "eta+cmd", "decentralized": "xi+leader_input"}
DROPS = [0.0, 0.1]
LIMIT = 0.005  # [m] the question: up to which delay the curved-tract range error stays under 5 mm

rows = []
for arch, links in ARCH.items():
    for drop in DROPS:
        d = f"{out}/{arch}-drop{drop:g}"
        subprocess.run([f"{bin_dir}/formation", "delay-sweep", scenario, "--architecture", arch, "--links", links,
                        "--delays", DELAYS, "--drop", str(drop), "--trials", str(trials), "--seed", str(seed),
                        "--out", d], check=True, stdout=subprocess.DEVNULL)
        for r in json.load(open(f"{d}/delay.json")):
            r["drop"] = drop
            rows.append(r)
json.dump({"scenario": "paper_simulation", "trials": trials, "seed": seed, "rows": rows},
          open(f"{out}/decentralized.json", "w"), indent=1)

variants = sorted({(r["architecture"], r["estimator"], r["drop"]) for r in rows})
delays = sorted({r["delay_ms"] for r in rows})


def at(arch, est, drop, delay, key):
    for r in rows:
        if (r["architecture"], r["estimator"], r["drop"], r["delay_ms"]) == (arch, est, drop, delay):
            return r[key]
    return float("nan")


lines = [f"paper_simulation, {trials} trials, seed {seed}; curved tracts; mm: "
         "|rho - rho_des| / |rho_hat - rho|", "",
         "| architecture (delayed links) | estimator | loss | " + " | ".join(f"{d:g} ms" for d in delays) +
         " | range error < 5 mm up to |", "| --- | --- | --- | " + " | ".join("---" for _ in delays) + " | --- |"]
answers = {}
for arch, est, drop in variants:
    cells, keep, held = [], None, True
    for d in delays:
        f, e = at(arch, est, drop, d, "rho_error_mean_abs"), at(arch, est, drop, d, "rho_estimate_error_mean_abs")
        cells.append(f"{1e3 * f:.2f} / {1e3 * e:.2f}")
        held = held and e < LIMIT  # the largest delay with every smaller one under the limit too
        if held:
            keep = d
    answers[f"{arch}/{est}/{drop:g}"] = keep
    lines.append(f"| {arch} ({ARCH[arch]}) | {est} | {100 * drop:g} % | " + " | ".join(cells) +
                 f" | {'none' if keep is None else f'{keep:g} ms'} |")
open(f"{out}/decentralized.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    sys.exit(0)
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharex=True)
for arch, est, drop in variants:
    style = {"centralized": "-", "decentralized": "--"}[arch]
    marker = {"naive": "o", "delay-aware": "s"}.get(est, "^")
    label = f"{arch}, {est}, loss {100 * drop:g} %"
    for ax, key in zip(axes, ("rho_error_mean_abs", "rho_estimate_error_mean_abs")):
        ax.plot(delays, [1e3 * at(arch, est, drop, d, key) for d in delays], style, marker=marker,
                alpha=0.6 if drop else 1.0, label=label)
for ax, title in zip(axes, ("formation error |rho - rho_des|", "range-estimate error |rho_hat - rho|")):
    ax.set_xscale("symlog", linthresh=20)
    ax.set_xticks(delays)
    ax.set_xticklabels([f"{d:g}" for d in delays])
    ax.set_yscale("log")
    ax.set_xlabel("delay on each delayed link [ms]")
    ax.set_ylabel("curved-tract mean [mm]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
axes[1].axhline(1e3 * LIMIT, color="k", lw=0.8, ls=":")
handles, labels = axes[0].get_legend_handles_labels()
fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
fig.tight_layout(rect=(0, 0.12, 1, 1))
fig.savefig(f"{out}/decentralized.png", dpi=120)
