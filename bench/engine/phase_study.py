#!/usr/bin/env python3
"""What dr/gamma0 per cycle measures in a reversible state: the displacement of every particle
between cycle ends, from the stroboscopic frames of `granrheo run --trajectory` (docs/accuracy.md,
"The phase criterion").

    bench/engine/phase_study.py run    --granrheo BIN [--workdir D] [--jobs 2]
    bench/engine/phase_study.py report [--workdir D] [--figure PNG] > tables.md

`run` prepares the packings (the engine's own protocol, accuracy_study.prepare_packing) and shears
each for the grid below with `--trajectory F --frames-per-cycle 0`: the extended XYZ frames at
t = 0 and at every cycle end, where gamma(nT) = 0, so the frames are in the square box and the
displacement of a particle over a cycle is the minimum image of the difference of its wrapped
positions (it is the non-affine one there). Runs already stored (their JSON) are skipped; dearest
first over --jobs processes. `report` reads the frames: per cycle the mean |displacement| (checked
against the engine's own dr), the same with the centre-of-mass displacement removed, how the sum
is shared between particles, the contact number of the movers, and whether the displacements
accumulate (MSD from a late reference frame) or come and go.
"""
import concurrent.futures
import json
import os

import numpy as np

import accuracy_study as common

# (N, seed, mu, gamma0, omega, cycles, relax): mu = 1, gamma0 = 1e-3 is the point in question;
# the others vary one thing each (omega, N, packing, gamma0 down to an almost unsheared control,
# and the preparation's final kinetic temperature `relax`, --prep-relax-temperature).
RELAX = 1e-8  # the engine's default
RUNS = [
    (1000, 1, 1.0, 1e-3, 1e-2, 40, RELAX),
    (1000, 1, 1.0, 1e-3, 3e-3, 20, RELAX),
    (1000, 1, 1.0, 1e-3, 1e-3, 12, RELAX),
    (256, 1, 1.0, 1e-3, 1e-2, 40, RELAX),
    (256, 1, 1.0, 1e-3, 1e-3, 20, RELAX),
    (1000, 2, 1.0, 1e-3, 1e-2, 40, RELAX),
    (1000, 1, 1.0, 1e-2, 1e-2, 40, RELAX),
    (1000, 1, 1.0, 1e-4, 1e-2, 40, RELAX),
    (1000, 1, 1.0, 1e-6, 1e-2, 40, RELAX),
    (256, 1, 1.0, 1e-3, 1e-2, 40, 1e-12),
    (1000, 1, 1.0, 1e-3, 1e-2, 40, 1e-12),
    # Where the paper sees finite dr (gamma0 >= 0.1 at mu = 1) or loops (mu = 0.1): what a
    # robust measure of periodicity must still call not periodic.
    (1000, 1, 1.0, 4e-2, 1e-2, 20, RELAX),
    (1000, 1, 1.0, 0.1, 1e-2, 20, RELAX),
    (1000, 1, 1.0, 0.2, 1e-2, 20, RELAX),
    (1000, 1, 0.1, 1e-2, 1e-2, 20, RELAX),
    (1000, 1, 0.1, 4e-2, 1e-2, 20, RELAX),
]
# Runs whose last cycle is one where A/(gamma0 d0)^2 spikes in the 40-cycle run of the same
# packing and amplitude (cycle 16 at 1e-4, 24 at 1e-3): every particle's trajectory is sampled
# over the last two cycles, so that A_i of the last cycle can be split between rattlers and the
# network. Runs are deterministic, so the frames of the 40-cycle run give these runs' z.
LOOP_RUNS = [
    ((1000, 1, 1.0, 1e-4, 1e-2, 40, RELAX), 16),
    ((1000, 1, 1.0, 1e-3, 1e-2, 40, RELAX), 24),
]
LOOP_SAMPLES = 200
# The preparation's step budget for the runs at a lower relax temperature.
RELAX_MAX_STEPS = 50_000_000


# Late-cycle means in the summary, each divided by gamma0.
SUMMARY_KEYS = ("dr", "median", "rattler_part", "translation", "backbone_residual",
                "dr_translation_removed", "robust_median", "robust_q90")


def relax_suffix(relax):
    return "" if relax == RELAX else f"_T{relax:g}"


def run_label(n, seed, mu, gamma0, omega, cycles, relax):
    return f"N{n}_s{seed}_mu{mu:g}_g{gamma0:g}_w{omega:g}_c{cycles}{relax_suffix(relax)}"


def packing_path(args, n, mu, seed, relax):
    return os.path.join(args.workdir, f"packing_N{n}_mu{mu:g}_seed{seed}{relax_suffix(relax)}.data")


def shear(args, n, seed, mu, gamma0, omega, cycles, relax):
    label = run_label(n, seed, mu, gamma0, omega, cycles, relax)
    path = os.path.join(args.workdir, "runs", label + ".json")
    if os.path.exists(path):
        return
    print(f"granrheo {label} ...", flush=True)
    done = common.store_json(
        [args.granrheo, "run", "--packing", packing_path(args, n, mu, seed, relax), "--mu",
         repr(mu),
         "--gamma0", repr(gamma0), "--omega", repr(omega), "--cycles", str(cycles),
         "--trajectory", os.path.join(args.workdir, "runs", label + ".xyz"),
         "--frames-per-cycle", "0", "--format", "json", "--quiet"], path)
    done.check_returncode()


def loop_label(run, cycles):
    return run_label(*run[:5], cycles, run[6]) + "_loops"


def shear_loops(args, run, cycles):
    n, seed, mu, gamma0, omega, _, relax = run
    path = os.path.join(args.workdir, "runs", loop_label(run, cycles) + ".json")
    if os.path.exists(path):
        return
    print(f"granrheo {loop_label(run, cycles)} ...", flush=True)
    common.store_json(
        [args.granrheo, "run", "--packing", packing_path(args, n, mu, seed, relax), "--mu",
         repr(mu), "--gamma0", repr(gamma0), "--omega", repr(omega), "--cycles", str(cycles),
         "--trajectory-particles", ",".join(map(str, range(n))), "--trajectory-samples",
         str(LOOP_SAMPLES), "--format", "json", "--quiet"], path).check_returncode()


def command_run(args):
    os.makedirs(os.path.join(args.workdir, "runs"), exist_ok=True)
    os.environ["OMP_NUM_THREADS"] = "1"
    for n, seed, mu, relax in sorted({(r[0], r[1], r[2], r[6]) for r in RUNS}):
        extra = ([] if relax == RELAX else
                 ["--prep-relax-temperature", repr(relax), "--prep-relax-max-steps",
                  str(RELAX_MAX_STEPS)])
        common.prepare_packing(args.granrheo, packing_path(args, n, mu, seed, relax), n, mu,
                               seed, extra)
    runs = sorted(RUNS, key=lambda r: -r[0] * r[5] * common.steps_per_cycle(r[4], 0.05))
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for future in ([pool.submit(shear, args, *r) for r in runs]
                       + [pool.submit(shear_loops, args, *r) for r in LOOP_RUNS]):
            future.result()


def read_frames(path):
    """The frames of an extended XYZ file: (box length, positions (N, 2), diameters (N,))."""
    frames = []
    with open(path) as f:
        while True:
            header = f.readline()
            if not header:
                return frames
            n = int(header)
            comment = f.readline()
            length = float(comment.split('Lattice="')[1].split()[0])
            rows = np.loadtxt([f.readline() for _ in range(n)], usecols=(1, 2, 4))
            frames.append((length, rows[:, :2], 2 * rows[:, 2]))


def minimum_image(d, length):
    return d - length * np.round(d / length)


def contact_numbers(positions, diameters, length):
    """Contacts per particle (centre distance below the mean of the diameters), square box."""
    d = minimum_image(positions[:, None, :] - positions[None, :, :], length)
    r = np.hypot(d[..., 0], d[..., 1])
    touching = r < 0.5 * (diameters[:, None] + diameters[None, :])
    np.fill_diagonal(touching, False)
    return touching.sum(axis=1)


def analyse(args, label):
    with open(os.path.join(args.workdir, "runs", label + ".json")) as f:
        result = json.load(f)
    frames = read_frames(os.path.join(args.workdir, "runs", label + ".xyz"))
    length = frames[0][0]
    positions = np.array([p for _, p, _ in frames])
    diameters = frames[0][2]
    steps = minimum_image(np.diff(positions, axis=0), length)  # (cycles, N, 2)
    # Unwrapped cycle-end positions: the frames' wraps undone by the per-cycle minimum images
    # (a particle moves far less than L / 2 per cycle here).
    unwrapped = positions[0] + np.concatenate([np.zeros((1,) + steps.shape[1:]),
                                               np.cumsum(steps, axis=0)])
    rows = []
    for k, step in enumerate(steps):
        cycle = result["cycles"][k]
        size = np.hypot(step[:, 0], step[:, 1])
        # The centre of mass's displacement (m_i proportional to d_i^2).
        drift = np.average(step, axis=0, weights=diameters ** 2)
        z = contact_numbers(positions[k], diameters, length)
        rattler = z < 3
        # The rigid translation of the particles with three contacts or more (their centre of
        # mass), and what is left of their displacements without it.
        translation = np.average(step[~rattler], axis=0, weights=diameters[~rattler] ** 2)
        residual = np.hypot(*(step - translation).T)
        # The same without contact numbers: the translation estimated by the componentwise
        # median displacement, and quantiles of what is left.
        robust = np.hypot(*(step - np.median(step, axis=0)).T)
        order = np.sort(size)[::-1]
        total = size.sum()
        rows.append({
            "cycle": k + 1,
            "dr_engine": cycle["dr"],
            "dr": size.mean(),
            "drift": float(np.hypot(*drift)),
            "median": float(np.median(size)),
            "top1": order[:max(1, len(order) // 100)].sum() / total,
            "top10": order[:max(1, len(order) // 10)].sum() / total,
            "rattlers": rattler.mean(),
            "rattler_part": size[rattler].sum() / len(size),
            "translation": float(np.hypot(*translation)),
            "backbone_residual": residual[~rattler].mean(),
            "dr_translation_removed": residual.mean(),
            "robust_median": float(np.median(robust)),
            "robust_q90": float(np.percentile(robust, 90)),
            "z_top1": z[np.argsort(size)[::-1][:max(1, len(size) // 100)]].mean(),
            "storage_modulus": cycle["storage_modulus"],
            "loss_modulus": cycle["loss_modulus"],
            "kinetic_temperature": cycle["kinetic_temperature"],
        })
    return result, rows, unwrapped, steps, diameters, length


def loop_areas(trajectories, cycle_samples):
    """A_i of every particle over the last sampled cycle (SPEC.md: trapezoid rule relative to
    the cycle's start, closed by the straight segment back to it), indexed by particle id."""
    areas = {}
    for trajectory in trajectories:
        x = np.array(trajectory["x"][-cycle_samples - 1:])
        y = np.array(trajectory["y"][-cycle_samples - 1:])
        x, y = x - x[0], y - y[0]
        loop = np.sum(0.5 * (x[1:] + x[:-1]) * np.diff(y))
        areas[trajectory["particle"]] = loop - 0.5 * x[-1] * y[-1]
    return np.array([areas[k] for k in range(len(areas))])


def report_loops(args):
    print("Where A/(g0 d0)^2 comes from in a cycle where it spikes: A_i of every particle over "
          f"the last cycle from its trajectory ({LOOP_SAMPLES} samples per cycle), split by the "
          "contact number at the cycle's start.\n")
    print("| mu | gamma0 | omega | cycle | A engine | A from trajectories | part of z<3 | part of "
          "z>=3 | A of z>=3 alone (their mean) | largest single A_i share |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for run, cycles in LOOP_RUNS:
        path = os.path.join(args.workdir, "runs", loop_label(run, cycles) + ".json")
        frames_path = os.path.join(args.workdir, "runs", run_label(*run) + ".xyz")
        if not (os.path.exists(path) and os.path.exists(frames_path)):
            print(f"| {loop_label(run, cycles)}: not run yet |")
            continue
        with open(path) as f:
            result = json.load(f)
        gamma0 = run[3]
        frames = read_frames(frames_path)
        length, positions, diameters = frames[cycles - 1]
        z = contact_numbers(positions, diameters, length)
        size = np.abs(loop_areas(result["trajectories"], LOOP_SAMPLES)) / gamma0 ** 2
        n = len(size)
        rattler = z < 3
        print(f"| {run[2]:g} | {gamma0:g} | {run[4]:g} | {cycles} "
              f"| {result['cycles'][-1]['loop_area']:.4g} | {size.sum() / n:.4g} "
              f"| {size[rattler].sum() / n:.4g} | {size[~rattler].sum() / n:.4g} "
              f"| {size[~rattler].mean():.4g} | {size.max() / size.sum():.2f} |")
    print()


def command_report(args):
    summary = []
    curves = {}
    for r in RUNS:
        n, seed, mu, gamma0, omega, cycles, relax = r
        label = run_label(*r)
        if not os.path.exists(os.path.join(args.workdir, "runs", label + ".json")):
            print(f"{label}: not run yet\n")
            continue
        result, rows, unwrapped, steps, diameters, length = analyse(args, label)
        print(f"N = {n}, seed {seed}, mu = {mu:g}, gamma0 = {gamma0:g}, omega = {omega:g}, "
              f"prepared to T_K < {relax:g}, {cycles} cycles: per cycle, displacements between cycle ends in d0, divided by "
              "gamma0 where marked /g0.\n")
        print("| cycle | dr/g0 engine | dr/g0 frames | centre of mass/g0 | median/g0 "
              "| top 1% share | z<3 fraction | z<3 part of dr/g0 | z of top 1% "
              "| z>=3 translation/g0 | z>=3 rest/g0 | dr/g0 translation removed | G' | T_K |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        shown = [row for row in rows if row["cycle"] <= 3 or row["cycle"] % 5 == 0
                 or row["cycle"] == len(rows)]
        for row in shown:
            print(f"| {row['cycle']} | {row['dr_engine'] / gamma0:.4g} | {row['dr'] / gamma0:.4g} "
                  f"| {row['drift'] / gamma0:.2g} | {row['median'] / gamma0:.3g} "
                  f"| {row['top1']:.2f} | {row['rattlers']:.3f} "
                  f"| {row['rattler_part'] / gamma0:.3g} | {row['z_top1']:.1f} "
                  f"| {row['translation'] / gamma0:.3g} | {row['backbone_residual'] / gamma0:.2g} "
                  f"| {row['dr_translation_removed'] / gamma0:.3g} "
                  f"| {row['storage_modulus']:.5g} | {row['kinetic_temperature']:.2g} |")
        # Do the late displacements accumulate? MSD from the frame at half the run against
        # the sum of the per-cycle squared displacements over the same cycles: equal for a
        # random walk (steps uncorrelated), far below it where the steps come and go.
        half = len(steps) // 2
        late = steps[half:]
        reached = unwrapped[-1] - unwrapped[half]
        squared = np.sum(reached ** 2, axis=1)
        walked = np.sum(late ** 2, axis=(0, 2))
        msd, walk = float(np.mean(squared)), float(np.mean(walked))
        backbone = contact_numbers(unwrapped[half], diameters, length) >= 3
        ratio_backbone = squared[backbone].mean() / walked[backbone].mean()
        drift = np.average(reached, axis=0, weights=diameters ** 2)
        print(f"\nOver cycles {half + 1}-{len(steps)}: MSD between their ends {msd:.3g} d0^2, "
              f"sum of the per-cycle squared displacements {walk:.3g} d0^2 (ratio {msd / walk:.3g}"
              f"; 1 for uncorrelated steps, {len(late)} for steps that repeat; particles with "
              f"z >= 3: ratio {ratio_backbone:.3g}), centre-of-mass displacement "
              f"{np.hypot(*drift):.3g} d0.\n")
        late_rows = rows[half:]
        summary.append((r, [np.mean([x[key] for x in late_rows]) / gamma0
                            for key in SUMMARY_KEYS] + [msd / walk, ratio_backbone,
                                                        common.late_mean(result, "loop_area"),
                                                        common.late_median(result, "loop_area")]))
        curves[label] = (r, rows, steps[-1], result)
    print("The early stop (simulation.cc: dr/gamma0 below DR, and G', G'' changing by less than "
          f"{common.EARLY_MODULUS:g} G' from the cycle before, for {common.EARLY_CYCLES} cycles in a row) replayed "
          "on each run's cycles with the engine's dr, and with the median displacement after "
          "removing the median translation in its place: the cycle it would stop at (- : not "
          "within the run).\n")
    print("The last three columns: the robust stop at DR = 1e-3, its G', G'' against their means "
          "over the last half of the whole run, its A/(g0 d0)^2 against the median over those "
          "cycles (a few cycles carry spikes of A; see the summary).\n")
    print("| N | seed | prepared to T_K < | mu | gamma0 | omega | cycles | "
          + " | ".join(f"dr, DR {t:g} | robust, DR {t:g}" for t in EARLY_DR)
          + " | err G' | err G'' | err A |")
    print("|---|---|---|---|---|---|---|" + "---|---|" * len(EARLY_DR) + "---|---|---|")
    for r, rows, result in curves_rows(curves):
        cells = [str(v) if not isinstance(v, float) else f"{v:g}" for v in r]
        cells = cells[:2] + [cells[6]] + cells[2:6]
        for tolerance in EARLY_DR:
            for key in ("dr", "robust_median"):
                stop = common.early_stop_cycle(rows, key, r[3], tolerance)
                cells.append(str(stop) if stop else "-")
        stop = common.early_stop_cycle(rows, "robust_median", r[3], EARLY_DR[0])
        late = common.late_means(result)
        late["loop_area"] = common.late_median(result, "loop_area")
        for key, _ in common.QUANTITIES:
            cells.append(common.pct(common.relative(result["cycles"][stop - 1][key], late[key]))
                         if stop else "-")
        print("| " + " | ".join(cells) + " |")
    print()
    report_loops(args)
    print("Summary over the last half of each run's cycles:\n")
    print("| N | seed | prepared to T_K < | mu | gamma0 | omega | cycles | dr/g0 | median/g0 | z<3 part/g0 "
          "| z>=3 translation/g0 | z>=3 rest/g0 | dr/g0 translation removed "
          "| median/g0 median removed | 90% quantile/g0 median removed "
          "| MSD / sum of squared steps | the same, z>=3 | A/(g0 d0)^2 mean | A/(g0 d0)^2 median |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (n, seed, mu, gamma0, omega, cycles, relax), values in summary:
        print(f"| {n} | {seed} | {relax:g} | {mu:g} | {gamma0:g} | {omega:g} | {cycles} | "
              + " | ".join(f"{v:.3g}" for v in values) + " |")
    if args.figure and curves:
        figure(args.figure, curves)


# The dr tolerances the early stop is replayed with.
EARLY_DR = (1e-3, 1e-2)


def curves_rows(curves):
    return [(r, rows, result) for r, rows, _, result in curves.values()]


def figure(path, curves):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (left, right) = plt.subplots(1, 2, figsize=(8, 3.4), dpi=90)
    for (n, seed, mu, gamma0, omega, cycles, relax), rows, last, _ in curves.values():
        if gamma0 != 1e-3 or mu != 1.0:
            continue
        label = f"N {n}, seed {seed}, omega {omega:g}" + (
            "" if relax == RELAX else f", T_K < {relax:g}")
        line, = left.semilogy([x["cycle"] for x in rows], [x["dr"] / gamma0 for x in rows],
                              label=label)
        left.semilogy([x["cycle"] for x in rows], [x["robust_median"] / gamma0 for x in rows],
                      ls=":", color=line.get_color())
        rank = np.arange(1, len(last) + 1) / len(last)
        size = np.sort(np.hypot(last[:, 0], last[:, 1]))[::-1] / gamma0
        right.loglog(rank, size, color=line.get_color(), lw=1)
        rest = np.sort(np.hypot(*(last - np.median(last, axis=0)).T))[::-1] / gamma0
        right.loglog(rank, rest, color=line.get_color(), ls=":", lw=1)
    left.axhline(0.01, color="k", ls="--", lw=0.8)
    left.set_xlabel("cycle n")
    left.set_ylabel("per cycle / gamma0 (d0)", fontsize=8)
    left.set_title("mu = 1, gamma0 = 1e-3. solid: dr; dotted: median |dr_i - median|;\n"
                   "dashed: the paper's threshold", fontsize=8)
    left.legend(fontsize=6)
    right.axhline(0.01, color="k", ls="--", lw=0.8)
    right.set_xlabel("rank / N (largest first)")
    right.set_ylabel("displacement / gamma0 (d0)", fontsize=8)
    right.set_title("last cycle, per particle. solid: |dr_i|;\n"
                    "dotted: |dr_i - median translation|", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def main():
    def add_arguments(parser):
        parser.add_argument("--figure", help="PNG of dr/gamma0 against the cycle (for report)")

    common.study_main(__doc__, command_run, command_report, "/tmp/granrheo-phase", 2,
                      add_arguments)


if __name__ == "__main__":
    main()
