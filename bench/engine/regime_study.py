#!/usr/bin/env python3
"""The protocol's errors in the paper's other regimes: G', G'' and A/(gamma0 d0)^2 against omega,
the cycles each needs to become periodic, dt = 0.05 against 0.025, and the spread between
independent packings (docs/accuracy.md, "Regimes"). A sibling of accuracy_study.py, whose helpers
it uses.

    bench/engine/regime_study.py run    --granrheo BIN [--N 1000] [--workdir D] [--jobs 2]
                                        [--slowest 3e-4]
    bench/engine/regime_study.py report [--workdir D] > tables.md

`run` prepares a packing per (mu, seed) with the engine's protocol and shears it with
`granrheo run --packing` for every run of the grid, cheapest first over --jobs processes, so that
a complete table down to omega = 1e-3 exists before the slow runs end; omegas below --slowest are
left out. Every run's JSON is kept in WORKDIR/runs and runs already there are skipped, so `run`
resumes, and `report` prints what is there.
"""
import concurrent.futures
import math
import os
import statistics

import accuracy_study as common

# (mu, gamma0): sliding-dominated, large-amplitude irreversible, and the smallest amplitude.
REGIMES = [(0.1, 1e-2), (0.1, 4e-2), (0.01, 1e-2), (0.01, 4e-2), (1.0, 0.2), (0.1, 1e-4),
           (1.0, 1e-4)]
# Cycles per omega at dt = 0.05: more where they are cheap, to see the start-up transient.
OMEGA_CYCLES = {1e-2: 30, 3e-3: 10, 1e-3: 6, 3e-4: 4, 1e-4: 2, 3e-5: 2, 1e-5: 2}
# dt = 0.025 against 0.05, and independent packings (seeds), at one omega over the first
# SHORT_CYCLES cycles; seed 1 at dt = 0.05 is the first SHORT_CYCLES of its omega run (the same
# bits: a run is deterministic).
SHORT_OMEGA, SHORT_CYCLES = 1e-2, 15
SEEDS = [1, 2, 3, 4]
# The regimes still in their start-up transient after 30 cycles at omega = 1e-2: run longer there.
LONG_REGIMES, LONG_CYCLES = [(0.1, 1e-2), (0.1, 4e-2)], 100
SAME_CYCLE = 2  # the cycle every run has (the slowest omegas run 2)
DT = 0.05
FINE_DT = 0.025


def run_name(mu, gamma0, omega, dt, seed, cycles):
    return f"mu{mu:g}_g{gamma0:g}_w{omega:g}_dt{dt:g}_s{seed}_c{cycles}.json"


def packing_path(args, mu, seed):
    return os.path.join(args.workdir, f"packing_N{args.N}_mu{mu:g}_seed{seed}.data")


def grid(slowest, regimes=REGIMES):
    """Every run as (mu, gamma0, omega, dt, seed, cycles)."""
    runs = set()
    for mu, gamma0 in regimes:
        for omega, cycles in OMEGA_CYCLES.items():
            if omega >= slowest * (1 - 1e-9):
                runs.add((mu, gamma0, omega, DT, 1, cycles))
        runs.add((mu, gamma0, SHORT_OMEGA, FINE_DT, 1, SHORT_CYCLES))
        for seed in SEEDS[1:]:
            runs.add((mu, gamma0, SHORT_OMEGA, DT, seed, SHORT_CYCLES))
        if (mu, gamma0) in LONG_REGIMES:
            runs.add((mu, gamma0, SHORT_OMEGA, DT, 1, LONG_CYCLES))
    return runs


def shear(args, mu, gamma0, omega, dt, seed, cycles):
    path = os.path.join(args.workdir, "runs", run_name(mu, gamma0, omega, dt, seed, cycles))
    if os.path.exists(path):
        return
    print(f"granrheo mu {mu:g} gamma0 {gamma0:g} omega {omega:g} dt {dt:g} seed {seed} "
          f"cycles {cycles} ...", flush=True)
    common.store_json(
        [args.granrheo, "run", "--packing", packing_path(args, mu, seed), "--mu", repr(mu),
         "--gamma0", repr(gamma0), "--omega", repr(omega), "--dt", repr(dt), "--cycles",
         str(cycles), "--format", "json", "--quiet"], path).check_returncode()


def cost(run):
    mu, gamma0, omega, dt, seed, cycles = run
    return common.steps_per_cycle(omega, dt) * cycles


def command_run(args):
    os.makedirs(os.path.join(args.workdir, "runs"), exist_ok=True)
    os.environ["OMP_NUM_THREADS"] = "1"
    regimes = [tuple(map(float, r.split(":"))) for r in args.regime] or REGIMES
    runs = sorted(grid(args.slowest, regimes), key=cost)
    for mu, seed in sorted({(r[0], r[4]) for r in runs}):
        common.prepare_packing(args.granrheo, packing_path(args, mu, seed), args.N, mu, seed)
    print(f"{len(runs)} runs, {sum(map(cost, runs)) * args.N:.3g} particle-steps", flush=True)
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        for future in [pool.submit(shear, args, *r) for r in runs]:
            future.result()


def cycles_to_periodic(run, key, target):
    """The first cycle from which every cycle's value lies within target of the late-cycle
    median (common.late_median); None when the last cycle itself is outside."""
    mean = common.late_median(run, key)
    values = [c[key] for c in run["cycles"]]
    first = None
    for index in range(len(values) - 1, -1, -1):
        if abs(values[index] - mean) > target * abs(mean):
            break
        first = index + 1
    return first


def typical(run):
    """A run's late values: the means of G', G'' and the median of A/(gamma0 d0)^2 over the
    last half of its cycles (A's mean follows single rattler spikes, docs/accuracy.md)."""
    values = common.late_means(run)
    values["loop_area"] = common.late_median(run, "loop_area")
    return values


def errors(a, b):
    return {key: common.relative(a[key], b[key]) for key, _ in common.QUANTITIES}


def command_report(args):
    def load(mu, gamma0, omega, dt, seed, cycles):
        return common.load(args, run_name(mu, gamma0, omega, dt, seed, cycles))

    keys = common.QUANTITIES
    n = None
    overview = []
    for mu, gamma0 in REGIMES:
        rows = [(omega, cycles, load(mu, gamma0, omega, DT, 1, cycles))
                for omega, cycles in OMEGA_CYCLES.items()]
        rows = [row for row in rows if row[2]]
        if not rows:
            print(f"### mu = {mu:g}, gamma0 = {gamma0:g}: not run yet\n")
            continue
        n = rows[0][2]["params"]["n_particles"]
        print(f"### mu = {mu:g}, gamma0 = {gamma0:g} (N = {n}, phi 0.87, seed 1)\n")
        print("Over the last half of each run's cycles at dt = "
              f"{DT}: the means of G', G'' and their sd, the median of A/(g0 d0)^2 (and its "
              "mean and sd); change = of these against the next faster omega; periodic from = "
              "the first cycle after which every cycle is within the target (G' 1%, G'' 5%, A 5%)"
              " of the late median (- : not even the last); early stop: the cycle at which the "
              "engine's early stop (its defaults, dr/g0 below 1e-3, or 1e-2) would end the run "
              "(- : not within it).\n")
        print("| omega | cycles | particle-steps | G' | sd | change | periodic from | G'' | sd "
              "| change | periodic from | A/(g0 d0)^2 median | mean | sd | change | periodic from "
              "| sliding fraction | dr/g0 last | early stop 1e-3 | early stop 1e-2 |")
        print("|---|---|---|" + "---|" * 17)
        previous = None
        for omega, cycles, run in rows:
            values = typical(run)
            half = run["cycles"][len(run["cycles"]) // 2:]
            cells = [f"{omega:g}", str(cycles), f"{run['steps'] * n:.3g}"]
            for key, _ in keys:
                series = [c[key] for c in half]
                sd = statistics.stdev(series) if len(series) > 1 else 0.0
                periodic = cycles_to_periodic(run, key, common.TARGET[key])
                cells.append(f"{values[key]:.5g}")
                if key == "loop_area":
                    cells.append(f"{statistics.mean(series):.4g}")
                cells += [f"{sd:.2g}",
                          common.pct(common.relative(values[key], previous[key])) if previous
                          else "-", str(periodic) if periodic else "-"]
            cells += [f"{statistics.mean(c['sliding_fraction'] for c in half):.3f}",
                      f"{run['cycles'][-1]['dr'] / gamma0:.3g}"]
            for tolerance in (1e-3, 1e-2):
                stop = common.early_stop_cycle(run["cycles"], "dr", gamma0, tolerance)
                cells.append(str(stop) if stop else "-")
            print("| " + " | ".join(cells) + " |")
            previous = values
        # The protocol's errors next to the spread between packings.
        coarse = load(mu, gamma0, SHORT_OMEGA, DT, 1, OMEGA_CYCLES[SHORT_OMEGA])
        coarse = dict(coarse, cycles=coarse["cycles"][:SHORT_CYCLES]) if coarse else None
        fine = load(mu, gamma0, SHORT_OMEGA, FINE_DT, 1, SHORT_CYCLES)
        samples = [coarse] + [load(mu, gamma0, SHORT_OMEGA, DT, seed, SHORT_CYCLES)
                              for seed in SEEDS[1:]]
        samples = [s for s in samples if s]
        print(f"\nProtocol errors and the spread between packings (late values as above, of the "
              f"first {SHORT_CYCLES} cycles at omega {SHORT_OMEGA:g}; the omega row compares the "
              "two slowest runs above):\n")
        print("| error | " + " | ".join(label for _, label in keys) + " |")
        print("|---|" + "---|" * len(keys))
        entry = {"mu": mu, "gamma0": gamma0, "slowest": rows[-1][0],
                 "values": typical(rows[-1][2]),
                 "periodic": [cycles_to_periodic(rows[0][2], key, common.TARGET[key])
                              for key, _ in keys]}
        if coarse and fine:
            entry["dt"] = errors(typical(coarse), typical(fine))
            print("| dt 0.05 against 0.025 | " + " | ".join(
                common.pct(entry["dt"][k]) for k, _ in keys) + " |")
        if len(rows) >= 2:
            entry["omega"] = errors(typical(rows[-2][2]), typical(rows[-1][2]))
            entry["omegas"] = (rows[-2][0], rows[-1][0])
            print(f"| omega {rows[-2][0]:g} against {rows[-1][0]:g} | " + " | ".join(
                common.pct(entry["omega"][k]) for k, _ in keys) + " |")
        if len(samples) >= 2:
            spread = [typical(s) for s in samples]
            cells, cells_se = [], []
            entry["spread"] = {}
            for key, _ in keys:
                values = [m[key] for m in spread]
                centre = statistics.mean(values)
                sd = statistics.stdev(values) / abs(centre)
                entry["spread"][key] = sd
                cells.append(f"{100 * sd:.2f}% (mean {centre:.4g})")
                cells_se.append(f"{100 * sd / math.sqrt(len(values)):.2f}%")
            print(f"| sd between {len(samples)} packings | " + " | ".join(cells) + " |")
            print("| standard error of their mean | " + " | ".join(cells_se) + " |")
        print()
        overview.append(entry)
    if n is None:
        print("regime_study: no runs in " + args.workdir)
        return
    print(f"### {LONG_CYCLES} cycles at omega = {SHORT_OMEGA:g}\n")
    print("Where 30 cycles did not reach the periodic state: the late values (last half of the "
          f"{LONG_CYCLES} cycles, as above) and the first cycle from which every cycle is "
          "within the target of the late median.\n")
    print("| mu | gamma0 | G' | periodic from | G'' | periodic from | A/(g0 d0)^2 | periodic from "
          "| G' at cycles 10, 30, 50, 70, 100 |")
    print("|---|---|---|---|---|---|---|---|---|")
    for mu, gamma0 in LONG_REGIMES:
        run = load(mu, gamma0, SHORT_OMEGA, DT, 1, LONG_CYCLES)
        if not run:
            print(f"| {mu:g} | {gamma0:g} | (not run yet) |||||||")
            continue
        values = typical(run)
        cells = [f"{mu:g}", f"{gamma0:g}"]
        for key, _ in keys:
            periodic = cycles_to_periodic(run, key, common.TARGET[key])
            cells += [f"{values[key]:.5g}", str(periodic) if periodic else "-"]
        cells.append(", ".join(f"{run['cycles'][k - 1]['storage_modulus']:.4g}"
                               for k in (10, 30, 50, 70, 100)))
        print("| " + " | ".join(cells) + " |")
    print()
    # The slow runs have few cycles, so their late values are still in the start-up transient
    # where the fast runs are not: the same cycle at every omega compares like with like.
    print(f"### Cycle {SAME_CYCLE} at every omega\n")
    print(f"G' / G'' of cycle {SAME_CYCLE} of each run (every run has it), so that the rate is "
          "compared at an equal number of cycles; the last column is the change of G' / G'' "
          "between the two slowest omegas.\n")
    omegas = list(OMEGA_CYCLES)
    print("| mu | gamma0 | " + " | ".join(f"omega {w:g}" for w in omegas) + " | last change |")
    print("|---|---|" + "---|" * (len(omegas) + 1))
    for mu, gamma0 in REGIMES:
        found = [(w, load(mu, gamma0, w, DT, 1, c)) for w, c in OMEGA_CYCLES.items()]
        cells = [f"{run['cycles'][SAME_CYCLE - 1]['storage_modulus']:.4g} / "
                 f"{run['cycles'][SAME_CYCLE - 1]['loss_modulus']:.3g}" if run else "-"
                 for _, run in found]
        runs = [run["cycles"][SAME_CYCLE - 1] for _, run in found if run]
        change = "-"
        if len(runs) >= 2:
            change = " / ".join(common.pct(common.relative(runs[-1][k], runs[-2][k]))
                                for k in ("storage_modulus", "loss_modulus"))
        print(f"| {mu:g} | {gamma0:g} | " + " | ".join(cells) + f" | {change} |")
    print()
    print("### Overview\n")
    print("Per regime: the late values at the slowest omega run; the errors of the protocol (dt: "
          "0.05 against 0.025; omega: the two slowest runs) next to the sd between packings, "
          "each as G' / G'' / A; periodic from: at omega = 1e-2 (30 cycles), G' / G'' / A.\n")
    print("| mu | gamma0 | slowest omega | G' | G'' | A/(g0 d0)^2 | dt error | omega change "
          "| sd between packings | periodic from |")
    print("|---|---|---|---|---|---|---|---|---|---|")

    def triple(entry, name):
        if name not in entry:
            return "-"
        return " / ".join(common.pct(entry[name][k]).lstrip("+") if name == "spread"
                          else common.pct(entry[name][k]) for k, _ in keys)

    for e in overview:
        v = e["values"]
        omega = (f" ({e['omegas'][0]:g} vs {e['omegas'][1]:g})" if "omegas" in e else "")
        print(f"| {e['mu']:g} | {e['gamma0']:g} | {e['slowest']:g} | {v['storage_modulus']:.4g} "
              f"| {v['loss_modulus']:.3g} | {v['loop_area']:.3g} | {triple(e, 'dt')} "
              f"| {triple(e, 'omega')}{omega} | {triple(e, 'spread')} | "
              + " / ".join(str(p) if p else "-" for p in e["periodic"]) + " |")


def main():
    def add_arguments(parser):
        parser.add_argument("--N", type=int, default=1000)
        parser.add_argument("--slowest", type=float, default=3e-4,
                            help="the smallest omega to run (from 1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5)")
        parser.add_argument("--regime", action="append", default=[], metavar="MU:GAMMA0",
                            help="run only these regimes (repeatable; default: all)")

    common.study_main(__doc__, command_run, command_report, "/tmp/granrheo-regimes", 2,
                      add_arguments)


if __name__ == "__main__":
    main()
