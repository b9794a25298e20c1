#!/usr/bin/env python3
"""What a sweep costs through the service: wall time, jobs per hour, the scaling from 1 to 2
workers, and the server's share of the CPU.

A fixed small sweep (by default 2 mu x 3 gamma0 x 2 samples, N = 1000, omega = 1e-3, 4
cycles: 12 jobs sharing 2 packings) runs on a fresh granrheo-server with W granrheo-worker
processes of one job each, for each W of --workers; `--repeats` times, the W alternating. The
server and the workers are separate processes so that their CPU time is read apart
(each process's rusage when it ends: the workers exit when the queue is empty, the server
when stopped). Per W it prints the median wall
time from submit to the sweep's end, jobs per hour, the scaling
(jobs/h at W) / (W x jobs/h at 1), the server's CPU seconds over the workers', and the
workers' CPU over wall x W (how busy the cores were).

    bench/service/sweep_bench.py --build build [--workers 1,2] [--repeats 3]
        [--mu 0.1,1] [--gamma0 1e-3,1e-2,3e-2] [--samples 2] [--N 1000] [--omega 1e-3]
        [--cycles 4] [--workdir /tmp/granrheo-sweep-bench]

Run it on an otherwise idle machine with at least max(--workers) cores; `--quick` is a
seconds-long smoke run (N 64, omega 0.1, 2 cycles).
"""
import argparse
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import time

def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def reap(process):
    """Waits for the child and returns its CPU seconds (user + system, all its threads)."""
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    return usage.ru_utime + usage.ru_stime


def write_token(path):
    with open(path, "w") as f:
        f.write(os.urandom(16).hex())


def one_run(args, workers, jobs, run_dir):
    shutil.rmtree(run_dir, ignore_errors=True)
    os.makedirs(run_dir)
    client_token = os.path.join(run_dir, "client.token")
    worker_token = os.path.join(run_dir, "worker.token")
    write_token(client_token)
    write_token(worker_token)
    address = f"127.0.0.1:{free_port()}"
    binary = lambda name: os.path.join(args.build, name)
    server = subprocess.Popen(
        [binary("server/granrheo-server"), "--db", os.path.join(run_dir, "sweeps.db"),
         "--listen", address, "--client-token-file", client_token,
         "--worker-token-file", worker_token],
        stdout=subprocess.DEVNULL, stderr=open(os.path.join(run_dir, "server.log"), "w"))
    cli = [binary("client/granrheo")]
    connection = ["--server", address, "--token-file", client_token]
    try:
        for _ in range(150):
            if subprocess.run(cli + ["status"] + connection, capture_output=True).returncode == 0:
                break
            time.sleep(0.2)
        else:
            sys.exit("sweep_bench: the server did not answer; see " + run_dir + "/server.log")
        start = time.monotonic()
        sweep = subprocess.run(
            cli + ["submit", "--mu", args.mu, "--gamma0", args.gamma0, "--samples",
                   str(args.samples), "--N", str(args.N), "--omega", repr(args.omega),
                   "--cycles", str(args.cycles)] + connection,
            check=True, capture_output=True, text=True).stdout.strip()
        worker_processes = [
            subprocess.Popen(
                [binary("worker/granrheo-worker"), "--server", address, "--token-file",
                 worker_token, "--jobs", "1", "--exit-when-idle", "--worker-id", f"w{k}"],
                stdout=subprocess.DEVNULL,
                stderr=open(os.path.join(run_dir, f"worker{k}.log"), "w"))
            for k in range(workers)]
        subprocess.run(cli + ["watch", sweep] + connection, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wall = time.monotonic() - start
        worker_cpu = sum(reap(process) for process in worker_processes)
        status = json.loads(subprocess.run(
            cli + ["status", sweep, "--format", "json"] + connection,
            check=True, capture_output=True, text=True).stdout)[0]
        if status["done"] != jobs:
            sys.exit(f"sweep_bench: {status['done']} of {jobs} jobs done: {status}")
        server.terminate()
        server_cpu = reap(server)
        return wall, server_cpu, worker_cpu
    finally:
        if server.returncode is None:
            server.kill()
            server.wait()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", required=True, help="the build folder (build/)")
    parser.add_argument("--workers", default="1,2", help="worker counts to compare")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--mu", default="0.1,1")
    parser.add_argument("--gamma0", default="1e-3,1e-2,3e-2")
    parser.add_argument("--samples", type=int, default=2)
    parser.add_argument("--N", type=int, default=1000)
    parser.add_argument("--omega", type=float, default=1e-3)
    parser.add_argument("--cycles", type=int, default=4)
    parser.add_argument("--workdir", default="/tmp/granrheo-sweep-bench")
    parser.add_argument("--quick", action="store_true",
                        help="a smoke run: N 64, omega 0.1, 2 cycles, 1 repeat")
    args = parser.parse_args()
    if args.quick:
        args.N, args.omega, args.cycles, args.repeats = 64, 0.1, 2, 1
    counts = [int(w) for w in args.workers.split(",")]
    jobs = len(args.mu.split(",")) * len(args.gamma0.split(",")) * args.samples
    print(f"# sweep_bench: {args.mu} x {args.gamma0} x {args.samples} samples = {jobs} jobs, "
          f"N {args.N}, omega {args.omega:g}, {args.cycles} cycles, {args.repeats} repeats "
          f"(median), workers alternating")
    runs = {w: [] for w in counts}
    for repeat in range(args.repeats):
        for w in counts:
            runs[w].append(one_run(args, w, jobs, os.path.join(args.workdir, f"w{w}-r{repeat}")))
    base = None
    print(f"{'workers':>8} {'wall s':>9} {'jobs/h':>9} {'scaling':>8} {'server cpu':>11} "
          f"{'server/workers':>15} {'cores busy':>11}")
    for w in counts:
        wall = statistics.median(r[0] for r in runs[w])
        server = statistics.median(r[1] for r in runs[w])
        workers_cpu = statistics.median(r[2] for r in runs[w])
        per_hour = jobs / wall * 3600
        if base is None:
            base = per_hour / w
        print(f"{w:>8} {wall:>9.1f} {per_hour:>9.1f} {per_hour / (w * base):>8.3f} "
              f"{server:>10.2f}s {server / workers_cpu:>14.2%} "
              f"{workers_cpu / (wall * w):>10.1%}")


if __name__ == "__main__":
    main()
