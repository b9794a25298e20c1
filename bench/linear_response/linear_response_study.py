#!/usr/bin/python3
"""G'_0 from the stiffness matrix against MD, and Fig. 8 of the paper (docs/linear-response.md).

  linear_response_study.py run GRANRHEO OUTDIR      # the runs, as JSON files in OUTDIR
  linear_response_study.py report OUTDIR [PNG [G0_CSV]]
        # markdown tables on stdout, the figure; G0_CSV: the reproduction's g0.csv
        # (bench/reproduction/reproduce.py), whose G' at gamma0 = 1e-4 over its packings is drawn
        # next to the linear response

`run` performs, on engine-prepared packings (N = 1000, phi = 0.87):
  - MD comparison, seed 1, mu in {0, 0.1, 1}: `granrheo linear-response` (relaxed with the
    default damped MD, and with --relax-method fire) and `granrheo run` at
    gamma0 in {1e-4, 1e-5}, omega 1e-2 (4 cycles), 1e-3 (3 cycles), 3e-4 and 1e-4 (2 cycles),
    and gamma0 = 1e-6 at omega 1e-2 (4 cycles);
  - Fig. 8: `granrheo linear-response` on seeds 1..16 for mu in {0.01, 0.1, 0.2, 0.3, 0.5, 1.0},
    and `granrheo run` at gamma0 = 1e-4, omega = 1e-3 (3 cycles) on seeds 1 and 2.
Every command runs under nice -n 19.
"""
import glob
import json
import math
import os
import subprocess
import sys

COMPARISON_MU = ["0", "0.1", "1"]
COMPARISON_RUNS = [  # (gamma0, omega, cycles)
    ("1e-4", "1e-2", 4), ("1e-4", "1e-3", 3), ("1e-4", "3e-4", 2), ("1e-4", "1e-4", 2),
    ("1e-5", "1e-2", 4), ("1e-5", "1e-3", 3), ("1e-5", "3e-4", 2), ("1e-5", "1e-4", 2),
    ("1e-6", "1e-2", 4),
]
FIG8_MU = ["0.01", "0.1", "0.2", "0.3", "0.5", "1.0"]
FIG8_SEEDS = range(1, 17)
FIG8_MD_SEEDS = [1, 2]
PACKING = ["--N", "1000", "--phi", "0.87"]


def run_json(command, path):
    if os.path.exists(path) and os.path.getsize(path) > 0:
        return
    with open(path, "w") as out:
        subprocess.run(["nice", "-n", "19"] + command + ["-q", "--format", "json"], stdout=out,
                       check=True)


def run(binary, outdir):
    os.makedirs(os.path.join(outdir, "fig8"), exist_ok=True)
    os.makedirs(os.path.join(outdir, "fig8md"), exist_ok=True)
    for mu in COMPARISON_MU:
        job = PACKING + ["--mu", mu, "--seed", "1"]
        run_json([binary, "linear-response"] + job, f"{outdir}/lr_mu{mu}.json")
        run_json([binary, "linear-response"] + job + ["--relax-method", "fire"],
                 f"{outdir}/lr_fire_mu{mu}.json")
        for gamma0, omega, cycles in COMPARISON_RUNS:
            run_json([binary, "run"] + job + ["--gamma0", gamma0, "--omega", omega, "--cycles",
                                              str(cycles)],
                     f"{outdir}/md_mu{mu}_g{gamma0}_w{omega}.json")
    for mu in FIG8_MU:
        for seed in FIG8_SEEDS:
            run_json([binary, "linear-response"] + PACKING + ["--mu", mu, "--seed", str(seed)],
                     f"{outdir}/fig8/lr_mu{mu}_s{seed}.json")
        for seed in FIG8_MD_SEEDS:
            run_json([binary, "run"] + PACKING + ["--mu", mu, "--seed", str(seed), "--gamma0",
                                                   "1e-4", "--omega", "1e-3", "--cycles", "3"],
                     f"{outdir}/fig8md/md_mu{mu}_s{seed}.json")


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def mean_se(values):
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, float("nan")
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return mean, math.sqrt(var / n)


def report(outdir, png, reproduction_csv=None):
    print("### MD G' (last cycle) against the linear response, seed 1\n")
    print("| mu | gamma0 | omega | cycles | MD G' | MD G'' | MD sliding contacts "
          "| G'_0 (damped MD) | gap | G'_0 (FIRE) | gap to FIRE | MD wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for mu in COMPARISON_MU:
        lr = load(f"{outdir}/lr_mu{mu}.json")
        lr_fire = load(f"{outdir}/lr_fire_mu{mu}.json")
        if lr is None:
            continue
        g0 = lr["storage_modulus"]
        g0f = lr_fire["storage_modulus"] if lr_fire is not None else float("nan")
        for gamma0, omega, cycles in sorted(COMPARISON_RUNS, key=lambda r: (r[0], -float(r[1]))):
            md = load(f"{outdir}/md_mu{mu}_g{gamma0}_w{omega}.json")
            if md is None:
                continue
            g = md["storage_modulus"]
            last = md["cycles"][-1]
            # contacts is the mean contact number per particle: z N / 2 contacts.
            sliding = last["sliding_fraction"] * last["contacts"] * md["params"]["n_particles"] / 2
            print(f"| {mu} | {gamma0} | {omega} | {cycles} | {g:.7f} | {md['loss_modulus']:.2e} | "
                  f"{sliding:.1f} | {g0:.7f} | {(g - g0) / g0:+.1e} | {g0f:.7f} | "
                  f"{(g - g0f) / g0f:+.1e} | {md['wall_seconds']:.1f} |")
    print("\n### The linear response of those packings\n")
    print("| mu | relaxation | G'_0 | affine | correction | contacts | sliding | rattlers "
          "| residual before | after | max move d0 | relax steps | relax s | solve s "
          "| solver residual |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for mu, name in [(mu, name) for mu in COMPARISON_MU for name in ("lr", "lr_fire")]:
        r = load(f"{outdir}/{name}_mu{mu}.json")
        if r is None:
            continue
        x = r["relaxation"]
        print(f"| {mu} | {x['method']} | {r['storage_modulus']:.6f} | {r['affine_modulus']:.6f} | "
              f"{r['nonaffine_correction']:.6f} | {r['contacts']} | "
              f"{r['sliding_contacts']} | {r['rattlers']} | {x['residual_before']:.2e} | "
              f"{x['residual_after']:.2e} | {x['max_displacement']:.2e} | {x['steps']} | "
              f"{x['wall_seconds']:.2f} | {r['wall_seconds']:.3f} | {r['solver_residual']:.1e} |")
    print("\n### Fig. 8: G'_0 against mu, 16 packings per mu\n")
    print("| mu | packings | G'_0 mean | standard error | affine mean | sliding contacts (mean) "
          "| solve s (mean) | relax s (mean) | MD G' (gamma0 1e-4, omega 1e-3; gap), seeds 1, 2 "
          "| linear response, seeds 1, 2 | MD wall s (mean) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for mu in FIG8_MU:
        results = [load(p) for p in sorted(glob.glob(f"{outdir}/fig8/lr_mu{mu}_s*.json"))]
        results = [r for r in results if r is not None]
        if not results:
            continue
        mean, se = mean_se([r["storage_modulus"] for r in results])
        affine = sum(r["affine_modulus"] for r in results) / len(results)
        limit = sum(r["sliding_contacts"] for r in results) / len(results)
        solve = sum(r["wall_seconds"] for r in results) / len(results)
        relax = sum(r["relaxation"]["wall_seconds"] for r in results) / len(results)
        md = [load(f"{outdir}/fig8md/md_mu{mu}_s{s}.json") for s in FIG8_MD_SEEDS]
        lr = [load(f"{outdir}/fig8/lr_mu{mu}_s{s}.json") for s in FIG8_MD_SEEDS]
        md_text = ", ".join(
            f"{m['storage_modulus']:.5f} ({(m['storage_modulus'] - l['storage_modulus']) / l['storage_modulus']:+.1e})"
            for m, l in zip(md, lr) if m is not None and l is not None)
        lr_text = ", ".join(f"{m['storage_modulus']:.5f}" for m in lr if m is not None)
        md_wall = [m["wall_seconds"] for m in md if m is not None]
        md_wall_text = f"{sum(md_wall) / len(md_wall):.1f}" if md_wall else ""
        md_values = [m["storage_modulus"] for m in md if m is not None]
        lr_values = [m["storage_modulus"] for m, d in zip(lr, md) if m is not None and d is not None]
        rows.append((float(mu), mean, se, md_values, lr_values))
        print(f"| {mu} | {len(results)} | {mean:.5f} | {se:.5f} | {affine:.5f} | {limit:.1f} | "
              f"{solve:.3f} | {relax:.2f} | {md_text} | {lr_text} | {md_wall_text} |")
    if png and rows:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(4.2, 3.2), dpi=110)
        ax.errorbar([r[0] for r in rows], [r[1] for r in rows], yerr=[r[2] for r in rows],
                    fmt="o-", capsize=3, label="linear response, 16 packings")
        md_x = [r[0] for r in rows for _ in r[3]]
        md_y = [v for r in rows for v in r[3]]
        if md_y:
            ax.plot([r[0] for r in rows for _ in r[4]], [v for r in rows for v in r[4]], "o",
                    mfc="none", color="C0", ms=7, label="linear response, seeds 1, 2")
            ax.plot(md_x, md_y, "x", color="C3",
                    label=r"MD $G'$ ($\gamma_0=10^{-4}$, $\omega=10^{-3}$), seeds 1, 2")
        if reproduction_csv:
            import csv
            with open(reproduction_csv, newline="") as f:
                g0 = list(csv.DictReader(f))
            ax.errorbar([float(r["mu"]) for r in g0], [float(r["estimate"]) for r in g0],
                        yerr=[float(r["estimate_se"] or 0) for r in g0], fmt="s", ms=4,
                        capsize=3, color="C2",
                        label=rf"reproduction: MD $G'$ ($\gamma_0=10^{{-4}}$, "
                              rf"$\omega=10^{{-2}}$), {g0[0]['samples']} packings")
        ax.set_xscale("log")
        ax.set_xlabel(r"$\mu$")
        ax.set_ylabel(r"$G'_0$ ($k_n$)")
        ax.legend(fontsize=6, loc="upper right")
        fig.tight_layout()
        fig.savefig(png)


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "run":
        run(sys.argv[2], sys.argv[3])
    elif len(sys.argv) in (3, 4, 5) and sys.argv[1] == "report":
        report(sys.argv[2], sys.argv[3] if len(sys.argv) >= 4 else None,
               sys.argv[4] if len(sys.argv) == 5 else None)
    else:
        sys.exit(__doc__)
