#!/usr/bin/env python3
"""Speed of granrheo against LAMMPS on the same packing, side by side in one run.

For each N: `granrheo run --write-packing` prepares one packing (phi 0.87, mu 1); then
granrheo (`--packing`) and LAMMPS (bench/engine/shear.lmp, the SPEC.md mapping) shear it for
the same cycles, alternating, `--repeats` times each; the medians are compared. LAMMPS's
Verlet skin is chosen per N as the fastest of `--lammps-skins` (one run each before the timed
ones, printed under the row), so that LAMMPS is compared at its best. LAMMPS is timed
twice: without the per-step stress (its plain dynamics, as SPEC.md quotes it) and with
`compute pressure` every step (what granrheo always does: it accumulates sigma every step).

    bench/engine/lammps_compare.py --granrheo build/client/granrheo [--sizes 1000,4000]
        [--omega 1e-2] [--cycles 1] [--repeats 3] [--workdir /tmp/granrheo-lammps-compare]
        [--lammps-skins 0.1,0.2,0.3]

Both programs run single-threaded; pin the whole script to one core (`taskset -c 0`) on an
otherwise idle machine.
"""
import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SHEAR_INPUT = os.path.join(HERE, "shear.lmp")


def steps_per_cycle(omega, dt=0.05):
    return math.ceil(2 * math.pi / omega / dt)


def granrheo_rate(binary, packing, omega, cycles):
    """Steps per second of one granrheo run on the packing (shear only)."""
    out = subprocess.run(
        [binary, "run", "--packing", packing, "--mu", "1", "--gamma0", "0.01",
         "--omega", repr(omega), "--cycles", str(cycles), "--format", "json", "--quiet"],
        check=True, capture_output=True, text=True).stdout
    return json.loads(out)["steps_per_second"]


def lammps_rate(lmp, packing, omega, cycles, stress, workdir, skin):
    """Steps per second of LAMMPS's main loop ("Loop time of T on 1 procs for S steps")."""
    log = subprocess.run(
        [lmp, "-in", SHEAR_INPUT, "-log", "none", "-var", "skin", repr(skin),
         "-var", "data", packing, "-var", "mu", "1", "-var", "gamma0", "0.01",
         "-var", "omega", repr(omega), "-var", "steps_per_cycle", str(steps_per_cycle(omega)),
         "-var", "cycles", str(cycles), "-var", "stress", str(stress),
         "-var", "out", os.path.join(workdir, "lammps_cycles.txt")],
        check=True, capture_output=True, text=True, cwd=workdir).stdout
    match = re.search(r"Loop time of ([0-9.eE+-]+) on 1 procs for (\d+) steps", log)
    if not match:
        sys.exit("lammps_compare: no 'Loop time' line in LAMMPS's output:\n" + log[-2000:])
    return int(match.group(2)) / float(match.group(1))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--granrheo", required=True, help="the granrheo binary")
    parser.add_argument("--lmp", default="lmp", help="the LAMMPS binary")
    parser.add_argument("--sizes", default="1000", help="comma-separated N")
    parser.add_argument("--omega", type=float, default=1e-2)
    parser.add_argument("--cycles", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workdir", default="/tmp/granrheo-lammps-compare")
    parser.add_argument("--lammps-skins", default="0.1,0.2,0.3",
                        help="LAMMPS neighbour skins (d0) to try once each per N; the fastest "
                             "is used for the timed runs, so LAMMPS is compared at its best")
    args = parser.parse_args()
    os.makedirs(args.workdir, exist_ok=True)
    os.environ["OMP_NUM_THREADS"] = "1"

    print(f"# phi 0.87, mu 1, gamma0 0.01, omega {args.omega:g}, dt 0.05, {args.cycles} cycle(s) "
          f"of {steps_per_cycle(args.omega)} steps, median of {args.repeats} alternating runs")
    print(f"{'N':>7} {'granrheo p-steps/s':>19} {'LAMMPS p-steps/s':>17} {'ratio':>6} "
          f"{'LAMMPS+stress':>14} {'ratio':>6} {'LAMMPS skin':>11}")
    for n in [int(s) for s in args.sizes.split(",")]:
        packing = os.path.join(args.workdir, f"N{n}.data")
        if not os.path.exists(packing):
            subprocess.run(
                [args.granrheo, "run", "--N", str(n), "--mu", "1", "--gamma0", "0.01",
                 "--omega", "0.1", "--cycles", "1", "--write-packing", packing, "--quiet",
                 "--format", "json"], check=True, capture_output=True)
        skins = [float(s) for s in args.lammps_skins.split(",")]
        scan = {skin: lammps_rate(args.lmp, packing, args.omega, args.cycles, 0, args.workdir,
                                  skin) for skin in skins}
        skin = max(scan, key=scan.get)
        ours, plain, stressed = [], [], []
        for _ in range(args.repeats):
            ours.append(granrheo_rate(args.granrheo, packing, args.omega, args.cycles) * n)
            plain.append(lammps_rate(args.lmp, packing, args.omega, args.cycles, 0,
                                     args.workdir, skin) * n)
            stressed.append(lammps_rate(args.lmp, packing, args.omega, args.cycles, 1,
                                        args.workdir, skin) * n)
        g, l, ls = (statistics.median(v) for v in (ours, plain, stressed))
        print(f"{n:>7} {g:>19.3e} {l:>17.3e} {g / l:>6.2f} {ls:>14.3e} {g / ls:>6.2f} {skin:>11g}",
              flush=True)
        print("#   LAMMPS skin scan (p-steps/s): " +
              ", ".join(f"{s:g}: {r * n:.3e}" for s, r in scan.items()), flush=True)


if __name__ == "__main__":
    main()
