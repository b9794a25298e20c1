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

# (N, seed, mu, gamma0, omega, cycles): mu = 1, gamma0 = 1e-3 is the point in question; the
# others vary one thing each (omega, N, packing, gamma0 down to an almost unsheared control).
RUNS = [
    (1000, 1, 1.0, 1e-3, 1e-2, 40),
    (1000, 1, 1.0, 1e-3, 3e-3, 20),
    (1000, 1, 1.0, 1e-3, 1e-3, 12),
    (256, 1, 1.0, 1e-3, 1e-2, 40),
    (256, 1, 1.0, 1e-3, 1e-3, 20),
    (1000, 2, 1.0, 1e-3, 1e-2, 40),
    (1000, 1, 1.0, 1e-2, 1e-2, 40),
    (1000, 1, 1.0, 1e-4, 1e-2, 40),
    (1000, 1, 1.0, 1e-6, 1e-2, 40),
]


def run_label(n, seed, mu, gamma0, omega, cycles):
    return f"N{n}_s{seed}_mu{mu:g}_g{gamma0:g}_w{omega:g}_c{cycles}"


def packing_path(args, n, mu, seed):
    return os.path.join(args.workdir, f"packing_N{n}_mu{mu:g}_seed{seed}.data")


def shear(args, n, seed, mu, gamma0, omega, cycles):
    label = run_label(n, seed, mu, gamma0, omega, cycles)
    path = os.path.join(args.workdir, "runs", label + ".json")
    if os.path.exists(path):
        return
    print(f"granrheo {label} ...", flush=True)
    done = common.store_json(
        [args.granrheo, "run", "--packing", packing_path(args, n, mu, seed), "--mu", repr(mu),
         "--gamma0", repr(gamma0), "--omega", repr(omega), "--cycles", str(cycles),
         "--trajectory", os.path.join(args.workdir, "runs", label + ".xyz"),
         "--frames-per-cycle", "0", "--format", "json", "--quiet"], path)
    done.check_returncode()


def command_run(args):
    os.makedirs(os.path.join(args.workdir, "runs"), exist_ok=True)
    os.environ["OMP_NUM_THREADS"] = "1"
    for n, seed, mu in sorted({(r[0], r[1], r[2]) for r in RUNS}):
        common.prepare_packing(args.granrheo, packing_path(args, n, mu, seed), n, mu, seed)
    runs = sorted(RUNS, key=lambda r: -r[0] * r[5] * common.steps_per_cycle(r[4], 0.05))
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for future in [pool.submit(shear, args, *r) for r in runs]:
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
        relative = step - drift
        size_relative = np.hypot(relative[:, 0], relative[:, 1])
        z = contact_numbers(positions[k], diameters, length)
        order = np.sort(size)[::-1]
        total = size.sum()
        rattler = z < 3
        rows.append({
            "cycle": k + 1,
            "dr_engine": cycle["dr"],
            "dr": size.mean(),
            "dr_no_drift": size_relative.mean(),
            "drift": float(np.hypot(*drift)),
            "median": float(np.median(size)),
            "top1": order[:max(1, len(order) // 100)].sum() / total,
            "top10": order[:max(1, len(order) // 10)].sum() / total,
            "rattlers": rattler.mean(),
            "rattler_share": size[rattler].sum() / total,
            "dr_backbone": size[~rattler].mean(),
            "z_top1": z[np.argsort(size)[::-1][:max(1, len(size) // 100)]].mean(),
            "z_top10": z[np.argsort(size)[::-1][:max(1, len(size) // 10)]].mean(),
            "z_mean": z.mean(),
            "storage_modulus": cycle["storage_modulus"],
            "kinetic_temperature": cycle["kinetic_temperature"],
        })
    return result, rows, unwrapped, steps, diameters, length


def command_report(args):
    summary = []
    curves = {}
    for r in RUNS:
        n, seed, mu, gamma0, omega, cycles = r
        label = run_label(*r)
        if not os.path.exists(os.path.join(args.workdir, "runs", label + ".json")):
            print(f"{label}: not run yet\n")
            continue
        result, rows, unwrapped, steps, diameters, length = analyse(args, label)
        print(f"N = {n}, seed {seed}, mu = {mu:g}, gamma0 = {gamma0:g}, omega = {omega:g}, "
              f"{cycles} cycles: per cycle, displacements between cycle ends in d0, divided by "
              "gamma0 where marked /g0.\n")
        print("| cycle | dr/g0 engine | dr/g0 frames | dr/g0 no drift | drift/g0 | median/g0 "
              "| top 1% share | top 10% share | z<3 fraction | z<3 share | dr/g0 of z>=3 | z of top 1% "
              "| z of top 10% | z mean | G' | T_K |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        shown = [row for row in rows if row["cycle"] <= 3 or row["cycle"] % 5 == 0
                 or row["cycle"] == len(rows)]
        for row in shown:
            print(f"| {row['cycle']} | {row['dr_engine'] / gamma0:.4g} | {row['dr'] / gamma0:.4g} "
                  f"| {row['dr_no_drift'] / gamma0:.4g} | {row['drift'] / gamma0:.3g} "
                  f"| {row['median'] / gamma0:.3g} | {row['top1']:.2f} | {row['top10']:.2f} "
                  f"| {row['rattlers']:.3f} | {row['rattler_share']:.2f} "
                  f"| {row['dr_backbone'] / gamma0:.3g} | {row['z_top1']:.2f} | {row['z_top10']:.2f} "
                  f"| {row['z_mean']:.3f} | {row['storage_modulus']:.5g} "
                  f"| {row['kinetic_temperature']:.2g} |")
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
                            for key in ("dr", "dr_no_drift", "median", "dr_backbone")]
                        + [np.mean([x[key] for x in late_rows]) for key in ("top1", "top10")]
                        + [msd / walk, ratio_backbone]))
        curves[label] = (r, rows, steps[-1])
    print("Summary over the last half of each run's cycles:\n")
    print("| N | seed | gamma0 | omega | cycles | dr/g0 | dr/g0 no drift | median/g0 "
          "| dr/g0 of z>=3 | top 1% share | top 10% share | MSD / sum of squared steps | the same, "
          "z>=3 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (n, seed, mu, gamma0, omega, cycles), values in summary:
        print(f"| {n} | {seed} | {gamma0:g} | {omega:g} | {cycles} | "
              + " | ".join(f"{v:.3g}" for v in values[:4]) + " | "
              + " | ".join(f"{v:.2f}" for v in values[4:6]) + f" | {values[6]:.3g} | {values[7]:.3g} |")
    if args.figure and curves:
        figure(args.figure, curves)


def figure(path, curves):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (left, right) = plt.subplots(1, 2, figsize=(8, 3.4), dpi=90)
    for (n, seed, mu, gamma0, omega, cycles), rows, last in curves.values():
        if gamma0 != 1e-3:
            continue
        label = f"N {n}, seed {seed}, omega {omega:g}"
        line, = left.semilogy([x["cycle"] for x in rows], [x["dr"] / gamma0 for x in rows],
                              label=label)
        left.semilogy([x["cycle"] for x in rows], [x["median"] / gamma0 for x in rows], ls=":",
                      color=line.get_color())
        size = np.sort(np.hypot(last[:, 0], last[:, 1]))[::-1] / gamma0
        right.loglog(np.arange(1, len(size) + 1) / len(size), size, color=line.get_color(),
                     label=label)
    left.axhline(0.01, color="k", ls="--", lw=0.8)
    left.set_xlabel("cycle n")
    left.set_ylabel("dr / gamma0 (d0): mean (solid), median (dotted)", fontsize=8)
    left.set_title("mu = 1, gamma0 = 1e-3; dashed: the paper's threshold", fontsize=8)
    left.legend(fontsize=6)
    right.axhline(0.01, color="k", ls="--", lw=0.8)
    right.set_xlabel("rank / N (largest first)")
    right.set_ylabel("|r_i(nT) - r_i((n-1)T)| / gamma0 (d0), last cycle", fontsize=8)
    right.set_title("per-particle displacement over the last cycle", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def main():
    def add_arguments(parser):
        parser.add_argument("--figure", help="PNG of dr/gamma0 against the cycle (for report)")

    common.study_main(__doc__, command_run, command_report, "/tmp/granrheo-phase", 2,
                      add_arguments)


if __name__ == "__main__":
    main()
