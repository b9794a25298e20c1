#!/usr/bin/env python3
"""What a second thread gives one job, against what the machine's two cores give two jobs.

On a shared host the speed of a core moves with what the other tenants do, and a two-thread
job waits for its slower thread at every phase of every step. So each round here runs, back
to back on the same cached packing (bench_engine, one cycle each):

  alone     one one-thread job, the other core idle;
  pair      two one-thread jobs at once, pinned to cores 0 and 1 (their rates added: what the
            two cores deliver to independent work at that moment);
  threads   one job on --threads threads;

and prints per round the rates and two ratios: threads / alone (the speed-up a user sees)
and threads / pair (the share of the two cores' throughput the threaded step gets). The
medians over the rounds close the table. Two columns show what the host did in the round:
balance, the slower of the pair's two jobs over the faster (below 1 when one core ran
slower than the other while both were busy), and steal, the time the hypervisor reported
taking from this machine's CPUs (/proc/stat) while the threaded job ran, in milliseconds.

    bench/engine/threads_study.py --bench build/bench/engine/bench_engine [--sizes 16000]
        [--threads 2] [--rounds 5] [--cache /tmp/granrheo-bench-packings]

Run it on an otherwise idle machine with (at least) two cores.
"""
import argparse
import os
import statistics
import subprocess
import sys


def start_run(bench, n, threads, cache, cpu=None):
    """Starts one bench_engine run (one cycle, no channels); read_rate() gives its rate."""
    command = [bench, "--sizes", str(n), "--channels", "off", "--threads", str(threads),
               "--repeats", "1", "--cache", cache]
    if cpu is not None:
        command = ["taskset", "-c", str(cpu)] + command
    return subprocess.Popen(command, stdout=subprocess.PIPE, text=True)


def read_rate(process):
    out, _ = process.communicate()
    if process.returncode != 0:
        sys.exit("threads_study: bench_engine failed:\n" + out)
    row = out.strip().splitlines()[-1].split()
    return float(row[5])  # the particle-steps/s column


def stolen_ms():
    """The steal time of all CPUs so far (/proc/stat's eighth column), in ms; None if absent."""
    try:
        with open("/proc/stat") as stat:
            fields = stat.readline().split()
        return int(fields[8]) * 1000.0 / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bench", required=True, help="the bench_engine binary")
    parser.add_argument("--sizes", default="16000", help="comma-separated N")
    parser.add_argument("--threads", type=int, default=2, help="threads of the threaded job")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--cache", default="/tmp/granrheo-bench-packings",
                        help="bench_engine's folder of prepared packings")
    args = parser.parse_args()
    if args.rounds < 1:
        sys.exit("threads_study: --rounds must be >= 1")
    sizes = [int(part) for part in args.sizes.split(",")]
    print(f"# threads_study: bench_engine one cycle per run, {args.rounds} rounds; rates in "
          f"particle-steps/s; threads = one job on {args.threads} threads")
    print(f"{'N':>7} {'round':>6} {'alone':>10} {'pair':>10} {'threads':>10} "
          f"{'threads/alone':>14} {'threads/pair':>13} {'balance':>8} {'steal ms':>9}")
    for n in sizes:
        read_rate(start_run(args.bench, n, 1, args.cache))  # prepares the packing if not cached
        speedups, shares = [], []
        for k in range(1, args.rounds + 1):
            alone = read_rate(start_run(args.bench, n, 1, args.cache))
            first = start_run(args.bench, n, 1, args.cache, cpu=0)
            second = start_run(args.bench, n, 1, args.cache, cpu=1)
            rates = (read_rate(first), read_rate(second))
            pair = sum(rates)
            stolen_before = stolen_ms()
            threaded = read_rate(start_run(args.bench, n, args.threads, args.cache))
            stolen_after = stolen_ms()
            steal = ("n/a" if stolen_before is None or stolen_after is None
                     else f"{stolen_after - stolen_before:.0f}")
            speedups.append(threaded / alone)
            shares.append(threaded / pair)
            print(f"{n:>7} {k:>6} {alone:>10.3e} {pair:>10.3e} {threaded:>10.3e} "
                  f"{threaded / alone:>14.2f} {threaded / pair:>13.2f} "
                  f"{min(rates) / max(rates):>8.2f} {steal:>9}", flush=True)
        print(f"{n:>7} {'median':>6} {'':>10} {'':>10} {'':>10} "
              f"{statistics.median(speedups):>14.2f} {statistics.median(shares):>13.2f}",
              flush=True)


if __name__ == "__main__":
    main()
