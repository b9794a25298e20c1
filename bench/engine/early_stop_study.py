#!/usr/bin/env python3
"""What the early stop saves in each regime, and what it costs in G', G'' and A/(gamma0 d0)^2
(docs/accuracy.md, "The early stop").

    bench/engine/early_stop_study.py run    --granrheo BIN [--workdir D] [--jobs 2] [--cycles 40]
    bench/engine/early_stop_study.py report [--workdir D]

`run` shears one engine-prepared packing per (mu, seed 1) at N = 1000, phi 0.87, omega = 1e-2
for --cycles cycles in each regime of the regime study (plus mu = 1 at gamma0 = 1e-3 and 1e-2),
once without the early stop and once with it (the engine's defaults, and with DR = 1e-2), and
keeps every run's JSON in WORKDIR (runs already there are skipped). `report` prints, per regime
and tolerance, the cycle the engine stopped at, the cycles it saved, the same rule replayed on
the full run's cycles (a check that the documented rule is the engine's), and the stop cycle's
G', G'' and A against the late values of the full run (means of G', G'' and the median of A
over its last half).
"""
import argparse
import concurrent.futures
import json
import os
import statistics
import subprocess

REGIMES = [(1.0, 1e-4), (1.0, 1e-3), (1.0, 1e-2), (1.0, 0.2), (0.1, 1e-4), (0.1, 1e-2),
           (0.1, 4e-2), (0.01, 1e-2), (0.01, 4e-2)]
DR_TOLERANCES = [1e-3, 1e-2]  # the default, and ten times it
MODULUS, AREA, CONSECUTIVE = 1e-3, 0.05, 3  # the engine's defaults (params.h EarlyStop)


def name(mu, gamma0, dr):
    return f"mu{mu:g}_g{gamma0:g}_" + (f"stop{dr:g}" if dr else "full") + ".json"


def run_one(args, mu, gamma0, dr):
    path = os.path.join(args.workdir, name(mu, gamma0, dr))
    if os.path.exists(path):
        return path
    command = [args.granrheo, "run", "--N", "1000", "--omega", "1e-2", "--cycles",
               str(args.cycles), "--mu", f"{mu:g}", "--gamma0", f"{gamma0:g}", "--seed", "1",
               "--format", "json", "--quiet"]
    if dr:
        command += ["--early-stop", "--early-stop-dr", f"{dr:g}"]
    out = subprocess.run(command, capture_output=True, text=True, check=True).stdout
    with open(path + ".tmp", "w") as f:
        f.write(out)
    os.replace(path + ".tmp", path)
    return path


def replay(cycles, gamma0, dr_tolerance):
    """params.h's rule on a run's cycles: the 1-based stop cycle, or None."""
    streak = 0
    for previous, c in zip(cycles, cycles[1:]):
        g1 = abs(c["storage_modulus"])
        periodic = (c["dr_robust"] / gamma0 < dr_tolerance
                    and abs(c["storage_modulus"] - previous["storage_modulus"]) < MODULUS * g1
                    and abs(c["loss_modulus"] - previous["loss_modulus"]) < MODULUS * g1
                    and abs(c["loop_area"] - previous["loop_area"]) < AREA * abs(c["loop_area"]))
        streak = streak + 1 if periodic else 0
        if streak >= CONSECUTIVE:
            return c["cycle"]
    return None


def report(args):
    print("| mu | gamma0 | DR | engine stops at | cycles saved | replayed rule | G' err | "
          "G'' err | A err | dr_robust/g0 at stop | dr/g0 at stop |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for mu, gamma0 in REGIMES:
        full_path = os.path.join(args.workdir, name(mu, gamma0, None))
        if not os.path.exists(full_path):
            continue
        with open(full_path) as f:
            cycles = json.load(f)["cycles"]
        late = cycles[len(cycles) // 2:]
        g1 = statistics.fmean(c["storage_modulus"] for c in late)
        g2 = statistics.fmean(c["loss_modulus"] for c in late)
        area = statistics.median(c["loop_area"] for c in late)
        for dr in DR_TOLERANCES:
            path = os.path.join(args.workdir, name(mu, gamma0, dr))
            if not os.path.exists(path):
                continue
            with open(path) as f:
                stopped = json.load(f)
            last = stopped["cycles"][-1]
            replayed = replay(cycles, gamma0, dr)
            if stopped["early_stopped"]:
                errors = [f"{100 * (last[k] / ref - 1):+.2f}%" for k, ref in
                          (("storage_modulus", g1), ("loss_modulus", g2), ("loop_area", area))]
                stop = str(last["cycle"])
            else:
                errors, stop = ["", "", ""], "-"
            print(f"| {mu:g} | {gamma0:g} | {dr:g} | {stop} | {stopped['cycles_saved']} | "
                  f"{replayed or '-'} | {' | '.join(errors)} | "
                  f"{last['dr_robust'] / gamma0:.3g} | {last['dr'] / gamma0:.3g} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("command", choices=["run", "report"])
    parser.add_argument("--granrheo", default="build/client/granrheo")
    parser.add_argument("--workdir", default="/tmp/granrheo-early-stop")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--cycles", type=int, default=40)
    args = parser.parse_args()
    os.makedirs(args.workdir, exist_ok=True)
    if args.command == "report":
        report(args)
        return
    runs = [(mu, gamma0, dr) for mu, gamma0 in REGIMES for dr in DR_TOLERANCES + [None]]
    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        for path in pool.map(lambda r: run_one(args, *r), runs):
            print("done", path, flush=True)


if __name__ == "__main__":
    main()
