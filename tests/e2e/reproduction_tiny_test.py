#!/usr/bin/env python3
"""The reproduction driver end to end on its tiny preset (64 disks, omega = 0.1) through
`granrheo local`: every figure is written as a PNG, every CSV table parses with the columns and
the row count the grid gives (g0.csv: the linear response of every mu's packings next to the
paper's estimate), tables.md has its four tables, and a second run computes nothing (the service
shares the stored jobs) and gives the same tables.

    reproduction_tiny_test.py SOURCE_DIR GRANRHEO_BINARY
"""
import csv
import os
import sqlite3
import subprocess
import sys
import tempfile

source, granrheo = sys.argv[1], sys.argv[2]
driver = os.path.join(source, "bench", "reproduction", "reproduce.py")
sys.path.insert(0, os.path.dirname(driver))
import reproduce  # noqa: E402  (the presets: what the tables must hold)

FIGURES = ["fig01_dr.png", "fig02_msd.png", "fig03_trajectories_mu0.1.png",
           "fig04_trajectories_mu0.5.png", "fig05_trajectories_mu1.png", "fig06_loop_area.png",
           "fig07_storage_ratio.png", "fig08_g0.png", "fig09_loss_modulus.png",
           "fig10_softening_vs_area.png", "fig11_loss_vs_area.png", "phase_diagram.png"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def fail(message):
    print(f"FAILED: {message}")
    sys.exit(1)


def run(workdir):
    done = subprocess.run([sys.executable, driver, "--preset", "tiny", "--granrheo", granrheo,
                           "--workdir", workdir, "--jobs", "2"], capture_output=True, text=True,
                          timeout=600)
    if done.returncode != 0:
        fail(f"driver exit {done.returncode}\n{done.stdout}\n{done.stderr}")
    return done


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


with tempfile.TemporaryDirectory() as workdir:
    first = run(workdir)
    tiny = reproduce.PRESETS["tiny"]
    for name in FIGURES:
        path = os.path.join(workdir, "figures", name)
        if not os.path.exists(path):
            fail(f"{name} not written")
        with open(path, "rb") as f:
            if f.read(8) != PNG_MAGIC:
                fail(f"{name} is not a PNG")
        if os.path.getsize(path) > 200_000:
            fail(f"{name} is {os.path.getsize(path)} bytes: figures are kept small")
    points = rows(os.path.join(workdir, "points.csv"))
    expected = len(tiny["grid"]["mu"]) * len(tiny["grid"]["gamma0"])
    if len(points) != expected:
        fail(f"points.csv has {len(points)} rows, expected {expected}")
    for point in points:
        for column in ("storage", "loss", "area", "phase_paper", "phase_diffusion"):
            if point[column] == "":
                fail(f"points.csv: no {column} at mu {point['mu']} gamma0 {point['gamma0']}")
        float(point["storage"]), float(point["area"])
        if point["phase_paper"] not in ("reversible", "irreversible", "mixed", "unknown"):
            fail(f"points.csv: phase {point['phase_paper']!r}")
    fits = rows(os.path.join(workdir, "fits.csv"))
    if len(fits) != 2 * (len(tiny["grid"]["mu"]) + 1):
        fail(f"fits.csv has {len(fits)} rows")
    msd = rows(os.path.join(workdir, "msd.csv"))
    if len(msd) != len(tiny["msd"]["gamma0"]) * tiny["msd"]["cycles"]:
        fail(f"msd.csv has {len(msd)} rows")
    window = rows(os.path.join(workdir, "window.csv"))
    if len(window) != len(tiny["msd"]["gamma0"]) or any(w["d_full"] == "" for w in window):
        fail(f"window.csv: {window}")
    g0 = rows(os.path.join(workdir, "g0.csv"))
    if [float(r["mu"]) for r in g0] != tiny["grid"]["mu"]:
        fail(f"g0.csv rows: {[r['mu'] for r in g0]}")
    for r in g0:
        if not (0 < float(r["linear_response"]) < float(r["affine"])):
            fail(f"g0.csv: linear response {r['linear_response']} not in (0, affine "
                 f"{r['affine']}) at mu {r['mu']}")
        if r["estimate"] == "" or int(r["samples"]) != tiny["samples"]:
            fail(f"g0.csv: {r}")
    with open(os.path.join(workdir, "tables.md")) as f:
        tables = f.read()
    for heading in ("### Grid points", "### Fits", "### Fig. 8", "### mu = 1: dr, D and the D window"):
        if heading not in tables:
            fail(f"tables.md lacks {heading!r}")
    table_lines = [line for line in tables.splitlines() if line.startswith("| ")]
    if len(table_lines) < expected + 2:
        fail(f"tables.md has {len(table_lines)} table lines")

    # Rerun: every job is shared with the stored one (no job and no cycle row is added), and
    # the numbers, fetched again from the service rather than the driver's cache, are the same.
    def stored():
        with sqlite3.connect(os.path.join(workdir, "repro.db")) as db:
            return [db.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0] for t in ("jobs", "cycles")]
    before = stored()
    for part in ("grid", "msd", "linear_response"):
        os.remove(os.path.join(workdir, f"tiny_{part}.json"))
    run(workdir)
    if stored() != before:
        fail(f"a rerun computed again: jobs, cycle rows {before} -> {stored()}")
    if rows(os.path.join(workdir, "points.csv")) != points or rows(
            os.path.join(workdir, "g0.csv")) != g0:
        fail("a rerun gave other numbers")
print("reproduction driver: 12 figures, 5 CSV tables and tables.md written; a rerun agrees")
