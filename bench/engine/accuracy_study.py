#!/usr/bin/env python3
"""Speed against error: G', G'' and A/(gamma0 d0)^2 over dt and omega on one packing, and
LAMMPS on the same packing as an external cross-check (docs/accuracy.md).

    bench/engine/accuracy_study.py run    --granrheo BIN [--N 256] [--cycles 10] [--workdir D]
                                          [--jobs 1]
    bench/engine/accuracy_study.py report [--workdir D] > tables.md

`run` prepares one packing (mu 0.5, phi 0.87, seed 1) with `granrheo run --write-packing`, then
shears it with `granrheo run --packing` for every (dt, omega) of the grid, cheapest first, and
runs LAMMPS (bench/engine/shear.lmp) on it at omega = 1e-3 next to granrheo's `--contact paper`,
`--contact lammps`, and `--contact lammps --equations newton` (the equations LAMMPS integrates). Every run's JSON is kept in WORKDIR/runs, and runs already there are
skipped, so `run` resumes after an interruption and `report` can print a partial table while
the slow runs go on. Everything is single-threaded; start it in the background (nohup).
"""
import argparse
import concurrent.futures
import json
import math
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SHEAR_INPUT = os.path.join(HERE, "shear.lmp")
MU = 0.5
GAMMA0 = 0.01
DTS = [0.1, 0.05, 0.025]
OMEGAS = [1e-2, 3e-3, 1e-3, 3e-4, 1e-4]
LAMMPS_OMEGA = 1e-3
LAMMPS_DT = 0.05
# Target errors: the accuracy a sweep of the paper's figures needs (G'/G'_0 and the loop
# areas are read to a few per cent, G'_0 to one per cent).
TARGET = {"storage_modulus": 0.01, "loss_modulus": 0.05, "loop_area": 0.05}
QUANTITIES = [("storage_modulus", "G'"), ("loss_modulus", "G''"), ("loop_area", "A/(g0 d0)^2")]


def steps_per_cycle(omega, dt):
    return math.ceil(2 * math.pi / omega / dt)


def run_name(dt, omega, contact="paper", equations="sllod"):
    suffix = "" if equations == "sllod" else f"_{equations}"
    return f"dt{dt:g}_omega{omega:g}_{contact}{suffix}.json"


def prepare_packing(binary, packing, n, mu, seed, extra=()):
    """The engine's own preparation (SPEC.md) of N disks at phi 0.87 with friction mu (and the
    preparation options in `extra`), written as a LAMMPS data file; skipped when the file
    exists. One cycle at omega = 0.1 is the cheapest shear that makes `granrheo run` write it."""
    if os.path.exists(packing):
        return
    print(f"preparing N = {n}, mu = {mu:g}, seed {seed} ...", flush=True)
    subprocess.run(
        [binary, "run", "--N", str(n), "--mu", repr(mu), "--gamma0", "0.01", "--omega", "0.1",
         "--cycles", "1", "--seed", str(seed), "--write-packing", packing + ".tmp", "--quiet",
         "--format", "json", *extra],
        check=True, capture_output=True)
    os.replace(packing + ".tmp", packing)


def store_json(command, path):
    """Runs `command` (a granrheo run with --format json) and stores its stdout at `path`,
    atomically, so that a study interrupted mid-run leaves no half-written result. Returns the
    finished process (its returncode is the caller's to judge; nothing is stored on failure)."""
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode == 0:
        with open(path + ".tmp", "w") as f:
            f.write(done.stdout)
        os.replace(path + ".tmp", path)
    return done


def granrheo(args, packing, dt, omega, cycles, contact="paper", equations="sllod"):
    path = os.path.join(args.workdir, "runs", run_name(dt, omega, contact, equations))
    if os.path.exists(path):
        return
    print(f"granrheo dt {dt:g} omega {omega:g} contact {contact} equations {equations} ...",
          flush=True)
    done = store_json(
        [args.granrheo, "run", "--packing", packing, "--mu", str(MU), "--gamma0", str(GAMMA0),
         "--dt", repr(dt), "--omega", repr(omega), "--cycles", str(cycles), "--contact", contact,
         "--equations", equations, "--format", "json", "--quiet"], path)
    if done.returncode == 2 and "--dt" in done.stderr:
        # dt above limits::max_dt (dt = 0.1 since that limit exists): the table keeps the
        # rows an older build measured, if the workdir has them.
        print(f"  refused: {done.stderr.strip()}", flush=True)
        return
    done.check_returncode()


def lammps_name(sllod_start):
    start = "_sllod_start" if sllod_start else ""
    return f"lammps_omega{LAMMPS_OMEGA:g}{start}.json"


def lammps(args, packing, cycles, sllod_start):
    """LAMMPS's per-cycle G'_n = 2 <sigma sin> / gamma0, G''_n = 2 <sigma cos> / gamma0."""
    path = os.path.join(args.workdir, "runs", lammps_name(sllod_start))
    if os.path.exists(path):
        return
    print(f"LAMMPS (sllod_start {sllod_start}) ...", flush=True)
    table = os.path.join(args.workdir, f"lammps_cycles_{sllod_start}.txt")
    subprocess.run(
        [args.lmp, "-in", SHEAR_INPUT,
         "-log", os.path.join(args.workdir, f"lammps_{sllod_start}.log"),
         "-var", "data", packing, "-var", "mu", str(MU), "-var", "gamma0", str(GAMMA0),
         "-var", "omega", repr(LAMMPS_OMEGA),
         "-var", "steps_per_cycle", str(steps_per_cycle(LAMMPS_OMEGA, LAMMPS_DT)),
         "-var", "cycles", str(cycles), "-var", "stress", "1", "-var", "out", table,
         "-var", "sllod_start", str(sllod_start)],
        check=True, capture_output=True, text=True, cwd=args.workdir)
    cycles_out = []
    with open(table) as f:
        for line in f:
            if line.startswith("#"):
                continue
            columns = line.split()  # step, <sigma sin>, <sigma cos>, <sigma>[, <Z>]
            cycle = {"cycle": len(cycles_out) + 1,
                     "storage_modulus": 2 * float(columns[1]) / GAMMA0,
                     "loss_modulus": 2 * float(columns[2]) / GAMMA0}
            if len(columns) > 4:
                cycle["contacts"] = float(columns[4])
            cycles_out.append(cycle)
    with open(path, "w") as f:
        json.dump({"cycles": cycles_out}, f)


def command_run(args):
    os.makedirs(os.path.join(args.workdir, "runs"), exist_ok=True)
    os.environ["OMP_NUM_THREADS"] = "1"
    packing = os.path.join(args.workdir, f"packing_N{args.N}_mu{MU:g}.data")
    prepare_packing(args.granrheo, packing, args.N, MU, 1)
    # Every run with its cost in steps; the LAMMPS cross-check at its dt and omega.
    tasks = [(steps_per_cycle(omega, dt), granrheo, (args, packing, dt, omega, args.cycles))
             for omega in OMEGAS for dt in DTS]
    cross_check_steps = steps_per_cycle(LAMMPS_OMEGA, LAMMPS_DT)
    tasks += [(cross_check_steps, granrheo,
               (args, packing, LAMMPS_DT, LAMMPS_OMEGA, args.cycles, "lammps")),
              (cross_check_steps, granrheo,
               (args, packing, LAMMPS_DT, LAMMPS_OMEGA, args.cycles, "lammps", "newton")),
              (cross_check_steps, lammps, (args, packing, args.cycles, 0)),
              (cross_check_steps, lammps, (args, packing, args.cycles, 1))]
    if args.jobs <= 1:
        # Cheapest first, so that a partial table exists early.
        for _, function, function_args in sorted(tasks, key=lambda task: task[0]):
            function(*function_args)
    else:
        # Dearest first over --jobs processes: the shortest time to the whole table.
        with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
            futures = [pool.submit(function, *function_args) for _, function, function_args in
                       sorted(tasks, key=lambda task: -task[0])]
            for future in futures:
                future.result()


def load(args, name):
    path = os.path.join(args.workdir, "runs", name)
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def relative(value, reference):
    return (value - reference) / abs(reference) if reference else float("nan")


def pct(x):
    return "-" if x is None or math.isnan(x) else f"{100 * x:+.2f}%"


def late_mean(run, key):
    """Mean over the last half of a run's cycles, where the start-up transient has died out."""
    half = run["cycles"][len(run["cycles"]) // 2:]
    return statistics.mean(c[key] for c in half)


# The early stop's defaults (params.h EarlyStop) that early_stop_cycle replays.
EARLY_MODULUS, EARLY_CYCLES = 1e-3, 3


def early_stop_cycle(rows, key, gamma0, tolerance):
    """The cycle at which the engine's early-stop rule (simulation.cc) fires with rows[key] /
    gamma0 as its displacement measure; None when it does not within the rows (per-cycle dicts
    with cycle, storage_modulus, loss_modulus and key)."""
    streak = 0
    for previous, row in zip(rows, rows[1:]):
        g1 = abs(row["storage_modulus"])
        periodic = (row[key] / gamma0 < tolerance
                    and abs(row["storage_modulus"] - previous["storage_modulus"]) < EARLY_MODULUS * g1
                    and abs(row["loss_modulus"] - previous["loss_modulus"]) < EARLY_MODULUS * g1)
        streak = streak + 1 if periodic else 0
        if streak >= EARLY_CYCLES:
            return row["cycle"]
    return None


def late_median(run, key):
    """Median over late_mean's cycles: blind to the single cycles in which a rattler's flight
    makes A/(gamma0 d0)^2 spike (docs/accuracy.md, "The phase criterion")."""
    return statistics.median(c[key] for c in run["cycles"][len(run["cycles"]) // 2:])


def late_means(run):
    return {key: late_mean(run, key) for key, _ in QUANTITIES} if run else None


def command_report(args):
    runs = {(dt, omega): load(args, run_name(dt, omega)) for dt in DTS for omega in OMEGAS}
    reference = runs[(min(DTS), min(OMEGAS))]
    n = next((r["params"]["n_particles"] for r in runs.values() if r), None)
    if n is None:
        sys.exit("accuracy_study: no runs in " + args.workdir)
    cycles = next(r["params"]["cycles"] for r in runs.values() if r)
    print(f"N = {n}, mu = {MU}, gamma0 = {GAMMA0}, phi = 0.87, seed 1, {cycles} cycles per run;"
          f" values of the last cycle; drift = change over the last cycle; errors relative to"
          f" dt = {min(DTS)}, omega = {min(OMEGAS):g}"
          + ("" if reference else " (reference run not finished: errors left out)") + ".\n")
    print("| dt | omega | particle-steps | wall s | G' | drift | err | G'' | drift | err "
          "| A/(g0 d0)^2 | drift | err |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for omega in OMEGAS:
        for dt in DTS:
            r = runs[(dt, omega)]
            if not r:
                print(f"| {dt} | {omega:g} | (not run yet) |||||||||||")
                continue
            cells = [f"{dt}", f"{omega:g}", f"{r['steps'] * n:.3g}", f"{r['wall_seconds']:.0f}"]
            last, previous = r["cycles"][-1], r["cycles"][-2] if len(r["cycles"]) > 1 else None
            for key, _ in QUANTITIES:
                cells.append(f"{last[key]:.5g}")
                cells.append(pct(relative(last[key], previous[key])) if previous else "-")
                cells.append(pct(relative(last[key], reference[key])) if reference else "-")
            print("| " + " | ".join(cells) + " |")

    # Cycle-to-cycle scatter: a small packing keeps rearranging now and then, so the last cycle
    # alone can mislead; the mean and standard deviation over the last half of the cycles show
    # how far a single cycle's number is from the run's typical value.
    reference_means = late_means(reference)
    print("\nMean and standard deviation over the last half of the cycles, and the error of the "
          "mean against the reference's mean:\n")
    print("| dt | omega | " + " | ".join(f"{label} mean | sd | err" for _, label in QUANTITIES)
          + " |")
    print("|---|---|" + "---|---|---|" * len(QUANTITIES))
    for omega in OMEGAS:
        for dt in DTS:
            r = runs[(dt, omega)]
            if not r:
                continue
            half = r["cycles"][len(r["cycles"]) // 2:]
            cells = [f"{dt}", f"{omega:g}"]
            for key, _ in QUANTITIES:
                values = [c[key] for c in half]
                mean = statistics.mean(values)
                cells += [f"{mean:.5g}",
                          f"{statistics.stdev(values) if len(values) > 1 else 0:.2g}",
                          pct(relative(mean, reference_means[key])) if reference_means else "-"]
            print("| " + " | ".join(cells) + " |")

    # Does a number still move between the two smallest omegas by more than its target?
    print("\nChange of the late-cycle means between omega = 3e-4 and 1e-4 (dt = 0.025) against "
          "the target error:\n")
    slow, slower = late_means(runs[(min(DTS), OMEGAS[-2])]), late_means(runs[(min(DTS), OMEGAS[-1])])
    for key, label in QUANTITIES:
        if slow and slower:
            change = relative(slow[key], slower[key])
            verdict = ("still moves by more than its target: not converged in omega"
                       if abs(change) > TARGET[key] else "within its target")
            print(f"- {label}: {pct(change)} (target {100 * TARGET[key]:.0f}%): {verdict}")
        else:
            print(f"- {label}: runs not finished")

    # Linear extrapolation to omega -> 0 from two fast runs against one slow run of similar
    # or larger cost, at dt = 0.05. Both estimate the quasi-static limit, so both are measured
    # against its best estimate: the extrapolation of the two slowest runs at the smallest dt.
    def extrapolate(fast_run, fast, slow_run, slow):
        return {key: (fast * slow_run[key] - slow * fast_run[key]) / (fast - slow)
                for key, _ in QUANTITIES}

    limit = (extrapolate(slow, OMEGAS[-2], slower, OMEGAS[-1]) if slow and slower else None)
    print("\nExtrapolation of the late-cycle means to omega -> 0 (linear in omega, dt = 0.05) "
          "against single runs, errors "
          f"relative to the omega -> 0 limit from omega = {OMEGAS[-2]:g}, {OMEGAS[-1]:g} at dt = "
          f"{min(DTS)}" + (": " + ", ".join(f"{l} = {limit[k]:.5g}" for k, l in QUANTITIES)
                           if limit else " (not finished)") + ":\n")
    print("| runs | cost (particle-steps) | " + " | ".join(f"err {l}" for _, l in QUANTITIES)
          + " |")
    print("|---|---|" + "---|" * len(QUANTITIES))
    for fast, slower_omega in zip(OMEGAS, OMEGAS[1:]):
        run_a, run_b = runs[(0.05, fast)], runs[(0.05, slower_omega)]
        if not (run_a and run_b and limit):
            continue
        a, b = late_means(run_a), late_means(run_b)
        extrapolated = extrapolate(a, fast, b, slower_omega)
        cost = (run_a["steps"] + run_b["steps"]) * n
        print(f"| extrapolated from {fast:g} and {slower_omega:g} | {cost:.3g} | "
              + " | ".join(pct(relative(extrapolated[k], limit[k])) for k, _ in QUANTITIES)
              + " |")
        print(f"| single run at {slower_omega:g} | {run_b['steps'] * n:.3g} | "
              + " | ".join(pct(relative(b[k], limit[k])) for k, _ in QUANTITIES) + " |")

    # LAMMPS at omega = 1e-3 against granrheo's two contact laws under SLLOD, and the LAMMPS
    # law under Newton's equations (what fix deform ... remap v integrates), cycle by cycle,
    # for both LAMMPS starts (from rest, as fix deform drives it, and with the SLLOD profile).
    variants = [("lammps", "sllod", "--contact lammps"), ("lammps", "newton", "lammps + newton"),
                ("paper", "sllod", "--contact paper")]
    ours = {(law, eq): load(args, run_name(LAMMPS_DT, LAMMPS_OMEGA, law, eq))
            for law, eq, _ in variants}
    for sllod_start in (0, 1):
        theirs = load(args, lammps_name(sllod_start))
        start = ("with the SLLOD profile gamma0 omega y added to the start velocities"
                 if sllod_start else "started from rest (fix deform's box-driven start)")
        print(f"\nLAMMPS {start}, against granrheo at omega = {LAMMPS_OMEGA:g}, dt = "
              f"{LAMMPS_DT}, per cycle (diff = granrheo / LAMMPS - 1):\n")
        present = [(law, eq, label) for law, eq, label in variants if ours[(law, eq)]]
        if not (theirs and present):
            print("(runs not finished)")
            continue
        header = "| cycle |"
        for quantity in ("G'", "G''"):
            header += f" LAMMPS {quantity} |" + "".join(f" {label} | diff |"
                                                     for _, _, label in present)
        print(header)
        print("|---|" + "---|" * (2 * (1 + 2 * len(present))))
        worst = {}
        for index, theirs_cycle in enumerate(theirs["cycles"]):
            cells = [str(theirs_cycle["cycle"])]
            for key in ("storage_modulus", "loss_modulus"):
                cells.append(f"{theirs_cycle[key]:.6g}")
                for law, eq, _ in present:
                    value = ours[(law, eq)]["cycles"][index][key]
                    diff = relative(value, theirs_cycle[key])
                    worst[(law, eq, key)] = max(worst.get((law, eq, key), 0.0), abs(diff))
                    cells += [f"{value:.6g}", pct(diff)]
            print("| " + " | ".join(cells) + " |")
        print("\nLargest |diff| over all cycles: " + "; ".join(
            f"{label}: G' {100 * worst[(law, eq, 'storage_modulus')]:.3f}%, "
            f"G'' {100 * worst[(law, eq, 'loss_modulus')]:.2f}%" for law, eq, label in present)
            + ".")


def study_main(doc, command_run, command_report, workdir, jobs, add_arguments=None):
    """The command line every study shares: `run` (needs --granrheo) or `report`, a work
    directory, --jobs; add_arguments(parser) adds a study's own options."""
    parser = argparse.ArgumentParser(description=doc.split("\n")[0])
    parser.add_argument("command", choices=["run", "report"])
    parser.add_argument("--granrheo", help="the granrheo binary (for run)")
    parser.add_argument("--jobs", type=int, default=jobs,
                        help="runs at a time (each single-threaded; one per core)")
    parser.add_argument("--workdir", default=workdir)
    if add_arguments:
        add_arguments(parser)
    args = parser.parse_args()
    if args.command == "run":
        if not args.granrheo:
            parser.error("run needs --granrheo")
        command_run(args)
    else:
        command_report(args)


def main():
    def add_arguments(parser):
        parser.add_argument("--lmp", default="lmp", help="the LAMMPS binary")
        parser.add_argument("--N", type=int, default=256)
        parser.add_argument("--cycles", type=int, default=10)

    study_main(__doc__, command_run, command_report, "/tmp/granrheo-accuracy", 1, add_arguments)


if __name__ == "__main__":
    main()
