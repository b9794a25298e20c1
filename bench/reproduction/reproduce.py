#!/usr/bin/env python3
"""Otsuki & Hayakawa's figures and phase statement, computed through the granrheo service.

    bench/reproduction/reproduce.py [--preset full|tiny] [--granrheo BIN] [--workdir D]
        [--figures DIR] [--jobs J] [--server HOST:PORT --token-file F [--tls-ca CA]]

Submits the paper's sweeps (the preset's two: the (mu, gamma0) grid of Figs. 3-11 and the phase
diagram, and the long mu = 1 runs of Figs. 1-2), waits for them with a progress display, fetches
every job's per-cycle rows and trajectories, and writes into --figures the twelve PNG figures
(fig01_dr.png ... fig11_loss_vs_area.png, phase_diagram.png) and into --workdir the tables as CSV
(points.csv, fits.csv, msd.csv, window.csv, g0.csv) and as Markdown (tables.md). Next to the
paper's estimate of G'_0 it computes the exact linear response of every packing of the grid
(`granrheo linear-response`, seconds each), shown in Fig. 8 and g0.csv.

It uses only the `granrheo` CLI and its JSON output. Without --server it runs `granrheo local` on
WORKDIR/repro.db with --jobs workers; with --server it submits to that server (whose workers may
be anywhere) and follows it with `granrheo watch`. Rerun after an interruption, it submits the same
sweeps again: the service shares identical jobs, so what is stored is fetched, what was running
resumes from its checkpoint, and nothing is computed twice.

How the numbers are taken (docs/reproduction.md): per job, G' and G'' are means and A/(gamma0
d0)^2 the median over the last half of its cycles (single rattlers make A spike in single
cycles); G'/G'_0 divides by the G' of the same packing (seed) at gamma0 = 1e-4, the paper's
estimate (ratio_exact in points.csv divides by the linear response instead); a grid point's
value is the mean over its packings with the standard error of that mean. D is (MSD(n_F) -
MSD(n_I)) / (4 (n_F - n_I)) with n_I = 10 and n_F = 100, or the largest n_F the run has (the
window is written next to every D).
"""
import argparse
import csv
import json
import math
import os
import re
import statistics
import subprocess
import sys

PAPER_MU = [0.01, 0.1, 0.2, 0.3, 0.5, 1.0]
# The grid: log-spaced over 1e-4 .. 0.2 with the paper's own amplitudes (1e-4, 0.004, 0.02,
# 0.04, 0.1, 0.2) among them.
PAPER_GAMMA0 = [1e-4, 3e-4, 1e-3, 2e-3, 4e-3, 1e-2, 2e-2, 4e-2, 7e-2, 0.1, 0.2]
MSD_GAMMA0 = [0.02, 0.04, 0.1, 0.2, 0.4]
G0_REFERENCE = 1e-4  # the paper reads G'_0 at this amplitude
TRAJECTORY_MU = [0.1, 0.5, 1.0]
TRAJECTORY_GAMMA0 = [0.04, 0.004]
REVERSIBLE_DR, REVERSIBLE_D = 0.01, 1e-5  # SPEC.md "Reversible phase"
N_I, N_F = 10, 100

PRESETS = {
    # N = 1000 at phi 0.87 as in the paper; omega = 1e-2 and the cycle counts from the regime
    # study (docs/accuracy.md "Regimes"), 4 packings per point.
    "full": {
        "protocol": ["--N", "1000", "--omega", "1e-2"],
        "samples": 4,
        "grid": {"mu": PAPER_MU, "gamma0": PAPER_GAMMA0, "cycles": 40, "msd_reference": 10,
                 "trajectory_particles": [0, 100, 200, 300, 400]},
        "msd": {"mu": [1.0], "gamma0": MSD_GAMMA0, "cycles": 200, "msd_reference": 100},
    },
    # Seconds on one core: 64 disks at omega = 0.1. Every figure and table is written; the
    # numbers mean nothing.
    "tiny": {
        "protocol": ["--N", "64", "--omega", "0.1"],
        "samples": 2,
        "grid": {"mu": [0.1, 0.5, 1.0], "gamma0": [1e-4, 4e-3, 0.04, 0.2], "cycles": 22,
                 "msd_reference": 2, "trajectory_particles": [0, 10]},
        "msd": {"mu": [1.0], "gamma0": [0.04, 0.4], "cycles": 112, "msd_reference": 10},
    },
}


def g(value):
    """A grid value as the CLI reads it back (shortest round trip)."""
    return repr(float(value))


def same(a, b):
    return abs(a - b) <= 1e-9 * abs(b)


class Service:
    """The `granrheo` CLI against a server (--server) or an embedded one on a SQLite file."""

    def __init__(self, args):
        self.binary = args.granrheo
        self.remote = args.server is not None
        if self.remote:
            self.connection = ["--server", args.server]
            if args.token_file:
                self.connection += ["--token-file", args.token_file]
            if args.tls_ca:
                self.connection += ["--tls-ca", args.tls_ca]
        else:
            self.db = os.path.join(args.workdir, "repro.db")
            self.connection = ["--db", self.db]
        self.jobs = args.jobs

    def call(self, arguments, connected=True):
        command = [self.binary] + arguments + (self.connection if connected else [])
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            sys.exit(f"reproduce: {' '.join(command)} failed ({done.returncode}):\n{done.stderr}")
        return done.stdout

    def json(self, arguments, connected=True):
        return json.loads(self.call(arguments + ["--format", "json"], connected))

    def run_sweep(self, sweep_arguments):
        """Runs a sweep to its end (progress on stderr) and returns its id."""
        if self.remote:
            sweep_id = self.call(["submit"] + sweep_arguments).strip()
            watched = subprocess.run([self.binary, "watch", sweep_id] + self.connection)
            if watched.returncode != 0:
                sys.exit(f"reproduce: sweep {sweep_id} ended with failed jobs (granrheo status "
                         f"{sweep_id} names them)")
            return sweep_id
        command = [self.binary, "local", "--workers", str(self.jobs), "--format", "json",
                   "--db", self.db] + sweep_arguments
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                   text=True)
        sweep_id = None
        for line in process.stderr:  # the progress lines of `local`, passed on
            sys.stderr.write(line)
            found = re.match(r"sweep ([0-9a-f]+): \d+ jobs on ", line)
            if found:
                sweep_id = found.group(1)
        if process.wait() != 0 or sweep_id is None:
            sys.exit(f"reproduce: {' '.join(command)} failed ({process.returncode})")
        return sweep_id


def sweep_arguments(preset, part, name):
    spec = PRESETS[preset][part]
    arguments = ["--name", name, "--mu", ",".join(g(m) for m in spec["mu"]),
                 "--gamma0", ",".join(g(x) for x in spec["gamma0"]),
                 "--samples", str(PRESETS[preset]["samples"]),
                 "--cycles", str(spec["cycles"]), "--msd-reference", str(spec["msd_reference"])]
    if spec.get("trajectory_particles"):
        arguments += ["--trajectory-particles",
                      ",".join(str(p) for p in spec["trajectory_particles"])]
    return arguments + PRESETS[preset]["protocol"]


def fetch_sweep(service, sweep_id, spec, samples, cache_path, with_trajectories):
    """Every job's cycles (and trajectories) keyed by (mu, gamma0, sample); cached on disk."""
    cache = {}
    if os.path.exists(cache_path):
        with open(cache_path) as f:
            cache = json.load(f)
    jobs = {}
    total = len(spec["mu"]) * len(spec["gamma0"]) * samples
    for mu in spec["mu"]:
        for gamma0 in spec["gamma0"]:
            for sample in range(samples):
                key = f"{g(mu)} {g(gamma0)} {sample}"
                if key not in cache:
                    point = ["--mu", g(mu), "--gamma0", g(gamma0), "--sample", str(sample)]
                    entry = {"cycles": service.json(["cycles", sweep_id] + point)}
                    if with_trajectories and mu in TRAJECTORY_MU and any(
                            same(gamma0, x) for x in TRAJECTORY_GAMMA0):
                        entry["trajectories"] = service.json(["trajectories", sweep_id] + point)
                    cache[key] = entry
                    sys.stderr.write(f"\rfetched {len(cache)}/{total} jobs")
                jobs[(mu, gamma0, sample)] = cache[key]
    sys.stderr.write("\n")
    with open(cache_path + ".tmp", "w") as f:
        json.dump(cache, f)
    os.replace(cache_path + ".tmp", cache_path)
    return jobs


def fetch_linear_response(service, preset, sweep_id, cache_path):
    """G'_0 of every (mu, sample) packing of the grid from `granrheo linear-response` (the same
    preparation as the sweep's jobs: the preset's protocol, and the seed `granrheo jobs` reports
    for the sample); cached on disk."""
    setup = PRESETS[preset]
    seeds = {(job["mu"], job["sample"]): job["seed"]
             for job in service.json(["jobs", sweep_id])}
    cache = {}
    if os.path.exists(cache_path):
        with open(cache_path) as f:
            cache = json.load(f)
    results = {}
    for mu in setup["grid"]["mu"]:
        for sample in range(setup["samples"]):
            key = f"{mu!r} {sample}"
            if key not in cache:
                sys.stderr.write(f"\rlinear response mu {mu:g} sample {sample}")
                cache[key] = service.json(
                    ["linear-response", "--mu", g(mu), "--seed", str(seeds[(mu, sample)])]
                    + setup["protocol"], connected=False)
            results[(mu, sample)] = cache[key]
    sys.stderr.write("\n")
    with open(cache_path + ".tmp", "w") as f:
        json.dump(cache, f)
    os.replace(cache_path + ".tmp", cache_path)
    return results


def diffusion(cycles, n0):
    """(D, n_F): D over n_I = 10 .. n_F = min(100, what the run has), or (None, None)."""
    msd = {row["cycle"] - n0: row["msd"] for row in cycles if row.get("msd") is not None}
    n_f = min(N_F, max(msd) if msd else 0)
    if n_f <= N_I:
        return None, None
    return (msd[n_f] - msd[N_I]) / (4.0 * (n_f - N_I)), n_f


def particles(preset):
    protocol = PRESETS[preset]["protocol"]
    return int(protocol[protocol.index("--N") + 1])


def job_values(entry, gamma0, n0, n_particles=1):
    cycles = entry["cycles"]
    late = cycles[len(cycles) // 2:]
    d, n_f = diffusion(cycles, n0)
    return {
        "storage": statistics.fmean(c["storage_modulus"] for c in late),
        "loss": statistics.fmean(c["loss_modulus"] for c in late),
        "area": statistics.median(c["loop_area"] for c in late),
        "dr": cycles[-1]["dr"] / gamma0,
        "diffusion": d,
        "n_f": n_f,
        "particle_steps": n_particles * sum(c["steps"] for c in cycles),
        "wall": sum(c["wall_seconds"] for c in cycles),
    }


def mean_se(values):
    values = [v for v in values if v is not None and math.isfinite(v)]
    if not values:
        return None, None
    mean = statistics.fmean(values)
    se = statistics.stdev(values) / math.sqrt(len(values)) if len(values) > 1 else None
    return mean, se


def phase(values, use_dr):
    """The point's phase: every packing reversible / irreversible, 'mixed', or 'unknown'."""
    verdicts = set()
    for v in values:
        if v["diffusion"] is None:
            verdicts.add("unknown")
        elif v["diffusion"] < REVERSIBLE_D and (not use_dr or v["dr"] < REVERSIBLE_DR):
            verdicts.add("reversible")
        else:
            verdicts.add("irreversible")
    return verdicts.pop() if len(verdicts) == 1 else "mixed"


def linear_fit(xs, ys, through_origin=False):
    n = len(xs)
    if n < 2:
        return None
    if through_origin:
        slope = sum(x * y for x, y in zip(xs, ys)) / sum(x * x for x in xs)
        intercept = 0.0
    else:
        mx, my = statistics.fmean(xs), statistics.fmean(ys)
        sxx = sum((x - mx) ** 2 for x in xs)
        if sxx == 0:
            return None
        slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx
        intercept = my - slope * mx
    residual = sum((y - intercept - slope * x) ** 2 for x, y in zip(xs, ys))
    total = sum((y - statistics.fmean(ys)) ** 2 for y in ys)
    return {"n": n, "slope": slope, "intercept": intercept,
            "r2": 1.0 - residual / total if total > 0 else float("nan")}


def analyse(preset, grid_jobs, msd_jobs, exact):
    setup = PRESETS[preset]
    samples = setup["samples"]
    spec, n0 = setup["grid"], setup["grid"]["msd_reference"]
    values = {key: job_values(entry, key[1], n0, particles(preset))
              for key, entry in grid_jobs.items()}
    points = []
    for mu in spec["mu"]:
        for gamma0 in spec["gamma0"]:
            per_sample = [values[(mu, gamma0, s)] for s in range(samples)]
            reference = [values.get((mu, G0_REFERENCE, s)) for s in range(samples)]
            ratio = [v["storage"] / r["storage"] for v, r in zip(per_sample, reference)
                     if r is not None]
            ratio_exact = [v["storage"] / exact[(mu, s)]["storage_modulus"]
                           for s, v in enumerate(per_sample)]
            # G'' at gamma0 = 1e-4 is the dashpots' viscous response, proportional to omega
            # (docs/accuracy.md "Regimes"): subtracted per packing as an estimate of the
            # rate-independent G''.
            excess = [v["loss"] - r["loss"] for v, r in zip(per_sample, reference)
                      if r is not None]
            point = {"mu": mu, "gamma0": gamma0, "samples": len(per_sample)}
            for name, series in (("storage", [v["storage"] for v in per_sample]),
                                 ("loss", [v["loss"] for v in per_sample]),
                                 ("loss_excess", excess),
                                 ("area", [v["area"] for v in per_sample]),
                                 ("ratio", ratio),
                                 ("ratio_exact", ratio_exact),
                                 ("dr", [v["dr"] for v in per_sample]),
                                 ("diffusion", [v["diffusion"] for v in per_sample])):
                point[name], point[name + "_se"] = mean_se(series)
            point["n_f"] = per_sample[0]["n_f"]
            point["phase_paper"] = phase(per_sample, use_dr=True)
            point["phase_diffusion"] = phase(per_sample, use_dr=False)
            points.append(point)

    fits = []
    for label, mus in [(f"mu = {m:g}", [m]) for m in spec["mu"]] + [("all mu", spec["mu"])]:
        chosen = [p for p in points if p["mu"] in mus and not same(p["gamma0"], G0_REFERENCE)
                  and p["area"] is not None and p["area"] < 0.6 and p["ratio"] is not None]
        collapse = linear_fit([p["area"] for p in chosen], [1 - p["ratio"] for p in chosen])
        chosen_loss = [p for p in points if p["mu"] in mus and p["area"] is not None
                       and p["area"] <= 0.6 and p["loss_excess"] is not None
                       and not same(p["gamma0"], G0_REFERENCE)]
        proportional = linear_fit([p["area"] for p in chosen_loss],
                                  [p["loss_excess"] for p in chosen_loss], through_origin=True)
        fits.append({"set": label, "collapse": collapse, "proportional": proportional})

    mspec, m0 = setup["msd"], setup["msd"]["msd_reference"]
    msd_rows, window_rows = [], []
    for gamma0 in mspec["gamma0"]:
        runs = [msd_jobs[(mspec["mu"][0], gamma0, s)]["cycles"] for s in range(samples)]
        for n in range(1, mspec["cycles"] + 1):
            dr = [r[n - 1]["dr"] for r in runs]
            msd = [r[n - 1]["msd"] for r in runs if r[n - 1].get("msd") is not None]
            msd_rows.append({"gamma0": gamma0, "cycle": n, "dr": statistics.fmean(dr),
                             "msd_n": n - m0 if msd else None,
                             "msd": statistics.fmean(msd) if msd else None})
        # The effect of a shorter D window: n_F = grid's window against the full 100.
        full = [diffusion(r, m0)[0] for r in runs]
        short_nf = min(N_F, spec["cycles"] - n0)
        short = [diffusion([c for c in r if c["cycle"] <= m0 + short_nf], m0)[0] for r in runs]
        window_rows.append({"gamma0": gamma0, "n_f_short": short_nf,
                            "d_full": mean_se(full)[0], "d_full_se": mean_se(full)[1],
                            "d_short": mean_se(short)[0], "d_short_se": mean_se(short)[1],
                            "dr_last": statistics.fmean(r[-1]["dr"] for r in runs) / gamma0})
    # Fig. 8: the paper's estimate (G' at gamma0 = 1e-4) against the linear response, per mu
    # over the same packings.
    g0_rows = []
    for mu in spec["mu"]:
        estimate = [values[(mu, G0_REFERENCE, s)]["storage"] for s in range(samples)
                    if (mu, G0_REFERENCE, s) in values]
        linear = [exact[(mu, s)] for s in range(samples)]
        gaps = [e / l["storage_modulus"] - 1 for e, l in zip(estimate, linear)]
        row = {"mu": mu, "samples": len(linear)}
        for name, series in (("estimate", estimate),
                             ("linear_response", [l["storage_modulus"] for l in linear]),
                             ("affine", [l["affine_modulus"] for l in linear]),
                             ("sliding_contacts", [l["sliding_contacts"] for l in linear]),
                             ("rattlers", [l["rattlers"] for l in linear])):
            row[name], row[name + "_se"] = mean_se(series)
        row["gap_min"], row["gap_max"] = (min(gaps), max(gaps)) if gaps else (None, None)
        g0_rows.append(row)
    cost = {"grid_particle_steps": sum(v["particle_steps"] for v in values.values()),
            "grid_wall": sum(v["wall"] for v in values.values())}
    msd_values = [job_values(e, k[1], m0, particles(preset)) for k, e in msd_jobs.items()]
    cost["msd_particle_steps"] = sum(v["particle_steps"] for v in msd_values)
    cost["msd_wall"] = sum(v["wall"] for v in msd_values)
    return points, fits, msd_rows, window_rows, g0_rows, cost


# ---------------------------------------------------------------------------------------
# Figures


def figures(preset, points, fits, msd_rows, g0_rows, grid_jobs, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    setup = PRESETS[preset]
    spec = setup["grid"]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    os.makedirs(out, exist_ok=True)
    written = []

    def save(fig, name):
        fig.tight_layout()
        path = os.path.join(out, name)
        fig.savefig(path, dpi=80)
        plt.close(fig)
        written.append(path)

    def per_mu(key, ylabel, name, logy=True, transform=lambda p, v: v):
        fig, ax = plt.subplots(figsize=(5.2, 3.8))
        for i, mu in enumerate(spec["mu"]):
            rows = [p for p in points if p["mu"] == mu and p[key] is not None]
            ax.errorbar([p["gamma0"] for p in rows], [transform(p, p[key]) for p in rows],
                        yerr=[p[key + "_se"] or 0 for p in rows], marker="o", ms=3, capsize=2,
                        color=colours[i % len(colours)], label=f"mu = {mu:g}")
        ax.set_xscale("log")
        if logy:
            ax.set_yscale("log")
        ax.set_xlabel("gamma0")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7)
        save(fig, name)

    # Figs. 1-2: dr(n) and MSD(n) at mu = 1.
    mspec = setup["msd"]
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    for i, gamma0 in enumerate(mspec["gamma0"]):
        rows = [r for r in msd_rows if r["gamma0"] == gamma0]
        ax.plot([r["cycle"] for r in rows], [r["dr"] for r in rows], lw=1,
                color=colours[i % len(colours)], label=f"gamma0 = {gamma0:g}")
    ax.set_yscale("log")
    ax.set_xlabel("cycle n")
    ax.set_ylabel("dr(n) (d0)")
    ax.set_title(f"mu = {mspec['mu'][0]:g}", fontsize=9)
    ax.legend(fontsize=7)
    save(fig, "fig01_dr.png")

    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    for i, gamma0 in enumerate(mspec["gamma0"]):
        rows = [r for r in msd_rows if r["gamma0"] == gamma0 and r["msd_n"] and r["msd_n"] > 0
                and r["msd"] and r["msd"] > 0]
        ax.plot([r["msd_n"] for r in rows], [r["msd"] for r in rows], lw=1,
                color=colours[i % len(colours)], label=f"gamma0 = {gamma0:g}")
    ns = [1, max(2, mspec["cycles"] - mspec["msd_reference"])]
    top = max((r["msd"] for r in msd_rows if r["msd"]), default=1.0)
    ax.plot(ns, [top / ns[1] * n for n in ns], "k--", lw=0.8, label="slope 1")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"n (cycles after n0 = {mspec['msd_reference']})")
    ax.set_ylabel("MSD(n) (d0^2)")
    ax.set_title(f"mu = {mspec['mu'][0]:g}", fontsize=9)
    ax.legend(fontsize=7)
    save(fig, "fig02_msd.png")

    # Figs. 3-5: non-affine trajectories over the last two cycles.
    for number, mu in zip((3, 4, 5), TRAJECTORY_MU):
        fig, axes = plt.subplots(1, 2, figsize=(6.4, 3.4))
        for ax, gamma0 in zip(axes, TRAJECTORY_GAMMA0):
            key = next((k for k in grid_jobs if k[0] == mu and same(k[1], gamma0) and k[2] == 0),
                       None)
            rows = grid_jobs[key].get("trajectories", []) if key else []
            if rows:
                particle = rows[0]["particle"]
                mine = [r for r in rows if r["particle"] == particle]
                half = len(mine) // 2
                x0, y0 = mine[0]["x"], mine[0]["y"]
                ax.plot([(r["x"] - x0) / gamma0 for r in mine[:half]],
                        [(r["y"] - y0) / gamma0 for r in mine[:half]], "-", lw=0.8,
                        color=colours[0], label="cycle before last")
                ax.plot([(r["x"] - x0) / gamma0 for r in mine[half:]],
                        [(r["y"] - y0) / gamma0 for r in mine[half:]], ".", ms=2,
                        color=colours[1], label="last cycle")
                ax.set_title(f"mu = {mu:g}, gamma0 = {gamma0:g}, particle {int(particle)}",
                             fontsize=8)
            ax.set_xlabel("(x~ - x~0) / gamma0 (d0)")
            ax.set_ylabel("(y~ - y~0) / gamma0 (d0)")
            ax.legend(fontsize=6)
        save(fig, f"fig{number:02d}_trajectories_mu{mu:g}.png")

    per_mu("area", "A / (gamma0 d0)^2", "fig06_loop_area.png")
    per_mu("ratio", "G' / G'_0", "fig07_storage_ratio.png", logy=False)

    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    mus = [r["mu"] for r in g0_rows]
    ax.errorbar(mus, [r["estimate"] for r in g0_rows],
                yerr=[r["estimate_se"] or 0 for r in g0_rows], marker="o", capsize=2,
                label=f"G' at gamma0 = {G0_REFERENCE:g} (the paper's estimate)")
    ax.errorbar(mus, [r["linear_response"] for r in g0_rows],
                yerr=[r["linear_response_se"] or 0 for r in g0_rows], marker="s", ms=4,
                capsize=2, ls="--", label="linear response (stiffness matrix)")
    ax.set_xscale("log")
    ax.set_xlabel("mu")
    ax.set_ylabel("G'_0 (kn)")
    ax.legend(fontsize=7)
    save(fig, "fig08_g0.png")

    per_mu("loss", "G'' (kn)", "fig09_loss_modulus.png")

    for name, key, ylabel, fit_key in (
            ("fig10_softening_vs_area.png", "ratio", "1 - G'/G'_0", "collapse"),
            ("fig11_loss_vs_area.png", "loss_excess", "G'' - G''(gamma0 = 1e-4) (kn)",
             "proportional")):
        fig, ax = plt.subplots(figsize=(5.2, 3.8))
        for i, mu in enumerate(spec["mu"]):
            rows = [p for p in points if p["mu"] == mu and p[key] is not None
                    and p["area"] is not None and p["area"] <= 0.6
                    and not same(p["gamma0"], G0_REFERENCE)]
            ys = [1 - p[key] if key == "ratio" else p[key] for p in rows]
            ax.errorbar([p["area"] for p in rows], ys, xerr=[p["area_se"] or 0 for p in rows],
                        yerr=[p[key + "_se"] or 0 for p in rows], fmt="o", ms=3, capsize=2,
                        color=colours[i % len(colours)], label=f"mu = {mu:g}")
        fit = next(f for f in fits if f["set"] == "all mu")[fit_key]
        if fit:
            xs = [0.0, 0.6]
            ax.plot(xs, [fit["intercept"] + fit["slope"] * x for x in xs], "k--", lw=0.8,
                    label=f"all mu: slope {fit['slope']:.3g}")
        ax.set_xlabel("A / (gamma0 d0)^2")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7)
        save(fig, name)

    fig, axes = plt.subplots(1, 2, figsize=(7.6, 3.6), sharey=True)
    style = {"reversible": ("o", colours[2]), "irreversible": ("x", colours[3]),
             "mixed": ("^", colours[1]), "unknown": ("s", "0.6")}
    for ax, key, title in ((axes[0], "phase_paper", "paper: dr/gamma0 < 0.01 and D < 1e-5"),
                           (axes[1], "phase_diffusion", "D < 1e-5 alone")):
        for verdict, (marker, colour) in style.items():
            rows = [p for p in points if p[key] == verdict]
            if rows:
                ax.scatter([p["mu"] for p in rows], [p["gamma0"] for p in rows], marker=marker,
                           color=colour, label=verdict, s=22)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("mu")
        ax.set_title(f"{title} (D over n = 10..{points[0]['n_f']})", fontsize=7)
        ax.legend(fontsize=6)
    axes[0].set_ylabel("gamma0")
    save(fig, "phase_diagram.png")
    return written


# ---------------------------------------------------------------------------------------
# Tables


def number(value, digits=4):
    return "" if value is None else f"{value:.{digits}g}"


def pm(value, se, digits=4):
    if value is None:
        return "-"
    return number(value, digits) + ("" if se is None else f" ± {se:.2g}")


def write_csv(path, rows):
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})


def flatten_fits(fits):
    rows = []
    for fit in fits:
        for kind in ("collapse", "proportional"):
            f = fit[kind] or {}
            rows.append({"set": fit["set"], "fit": kind, "n": f.get("n"),
                         "slope": f.get("slope"), "intercept": f.get("intercept"),
                         "r2": f.get("r2")})
    return rows


def tables(preset, points, fits, msd_rows, window_rows, g0_rows, cost, workdir):
    write_csv(os.path.join(workdir, "points.csv"), points)
    write_csv(os.path.join(workdir, "fits.csv"), flatten_fits(fits))
    write_csv(os.path.join(workdir, "msd.csv"), msd_rows)
    write_csv(os.path.join(workdir, "window.csv"), window_rows)
    write_csv(os.path.join(workdir, "g0.csv"), g0_rows)
    setup = PRESETS[preset]
    lines = [f"Preset `{preset}`: {' '.join(setup['protocol'])}, {setup['samples']} packings "
             f"per point; grid {setup['grid']['cycles']} cycles (MSD reference "
             f"{setup['grid']['msd_reference']}), mu = 1 runs {setup['msd']['cycles']} cycles "
             f"(reference {setup['msd']['msd_reference']}).", "",
             "### Grid points (mean ± standard error over packings)", "",
             "| mu | gamma0 | G' | G'' | G'' - G''(1e-4) | A/(g0 d0)^2 | G'/G'_0 | dr/gamma0 "
             "(last) | D (10..n_F) | phase (paper) | phase (D alone) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in points:
        lines.append(
            f"| {p['mu']:g} | {p['gamma0']:g} | {pm(p['storage'], p['storage_se'])} | "
            f"{pm(p['loss'], p['loss_se'])} | {pm(p['loss_excess'], p['loss_excess_se'])} | "
            f"{pm(p['area'], p['area_se'])} | {pm(p['ratio'], p['ratio_se'])} | "
            f"{pm(p['dr'], p['dr_se'], 3)} | {pm(p['diffusion'], p['diffusion_se'], 3)} "
            f"(n_F {p['n_f'] or '-'}) | {p['phase_paper']} | {p['phase_diffusion']} |")
    lines += ["", "### Fits (Fig. 10: 1 - G'/G'_0 = a + b A, A < 0.6; Fig. 11: G'' - G''(1e-4) "
              "= c A, A <= 0.6; gamma0 = 1e-4 itself left out)", "",
              "| set | Fig. 10 points | slope b | intercept a | R^2 | Fig. 11 points | c | R^2 |",
              "|---|---|---|---|---|---|---|---|"]
    for fit in fits:
        c, p = fit["collapse"] or {}, fit["proportional"] or {}
        lines.append(f"| {fit['set']} | {c.get('n', 0)} | {number(c.get('slope'))} | "
                     f"{number(c.get('intercept'))} | {number(c.get('r2'), 3)} | "
                     f"{p.get('n', 0)} | {number(p.get('slope'))} | {number(p.get('r2'), 3)} |")
    slopes = [f["collapse"]["slope"] for f in fits if f["set"] != "all mu" and f["collapse"]]
    if len(slopes) > 1:
        lines += ["", f"Per-mu slopes of Fig. 10: mean {statistics.fmean(slopes):.4g}, sd "
                  f"{statistics.stdev(slopes):.3g} ({len(slopes)} mu)."]
    lines += ["", f"### Fig. 8: G'_0, the paper's estimate (G' at gamma0 = {G0_REFERENCE:g}) and the "
              "linear response of the same packings (mean ± standard error)", "",
              "| mu | packings | G' at 1e-4 | linear response | gap per packing | affine part "
              "| sliding contacts | rattlers |", "|---|---|---|---|---|---|---|---|"]
    for r in g0_rows:
        gaps = ("-" if r["gap_min"] is None
                else f"{100 * r['gap_min']:+.2f}% .. {100 * r['gap_max']:+.2f}%")
        lines.append(f"| {r['mu']:g} | {r['samples']} | {pm(r['estimate'], r['estimate_se'])} | "
                     f"{pm(r['linear_response'], r['linear_response_se'])} | {gaps} | "
                     f"{pm(r['affine'], r['affine_se'])} | "
                     f"{pm(r['sliding_contacts'], r['sliding_contacts_se'], 2)} | "
                     f"{pm(r['rattlers'], r['rattlers_se'], 2)} |")
    lines += ["", f"### mu = {setup['msd']['mu'][0]:g}: dr, D and the D window", "",
              "| gamma0 | dr/gamma0 (last cycle) | D (10..100) | D (10..n_F short) | n_F short |",
              "|---|---|---|---|---|"]
    for w in window_rows:
        lines.append(f"| {w['gamma0']:g} | {number(w['dr_last'], 3)} | "
                     f"{pm(w['d_full'], w['d_full_se'], 3)} | {pm(w['d_short'], w['d_short_se'], 3)}"
                     f" | {w['n_f_short']} |")
    core_hours = (cost["grid_wall"] + cost["msd_wall"]) / 3600
    lines += ["", f"Cost: {cost['grid_particle_steps']:.3g} particle-steps in the grid and "
              f"{cost['msd_particle_steps']:.3g} in the mu = 1 runs; "
              f"{core_hours:.3g} core-hours of engine time (the cycles' wall seconds summed)."]
    text = "\n".join(lines) + "\n"
    with open(os.path.join(workdir, "tables.md"), "w") as f:
        f.write(text)
    return text


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), default="full")
    parser.add_argument("--granrheo", default="granrheo", help="the granrheo CLI")
    parser.add_argument("--workdir", default="reproduction",
                        help="tables, fetched data and (without --server) repro.db")
    parser.add_argument("--figures", default=None, help="PNG folder (default WORKDIR/figures)")
    parser.add_argument("--jobs", type=int, default=0, help="local workers (0: the cores)")
    parser.add_argument("--server", help="a granrheo server host:port (default: granrheo local)")
    parser.add_argument("--token-file", help="client token file for --server")
    parser.add_argument("--tls-ca", help="CA certificate of --server")
    args = parser.parse_args()
    os.makedirs(args.workdir, exist_ok=True)
    service = Service(args)
    setup = PRESETS[args.preset]

    fetched, sweep_ids = {}, {}
    for part, name in (("grid", "reproduction grid"), ("msd", "reproduction mu=1 MSD")):
        jobs = len(setup[part]["mu"]) * len(setup[part]["gamma0"]) * setup["samples"]
        sys.stderr.write(f"{name}: {jobs} jobs\n")
        sweep_id = service.run_sweep(sweep_arguments(args.preset, part, name))
        sweep_ids[part] = sweep_id
        fetched[part] = fetch_sweep(service, sweep_id, setup[part], setup["samples"],
                                    os.path.join(args.workdir, f"{args.preset}_{part}.json"),
                                    with_trajectories=part == "grid")
    exact = fetch_linear_response(service, args.preset, sweep_ids["grid"],
                                  os.path.join(args.workdir, f"{args.preset}_linear_response.json"))
    points, fits, msd_rows, window_rows, g0_rows, cost = analyse(
        args.preset, fetched["grid"], fetched["msd"], exact)
    written = figures(args.preset, points, fits, msd_rows, g0_rows, fetched["grid"],
                      args.figures or os.path.join(args.workdir, "figures"))
    print(tables(args.preset, points, fits, msd_rows, window_rows, g0_rows, cost, args.workdir))
    for path in written:
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
