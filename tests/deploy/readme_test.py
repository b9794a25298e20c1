#!/usr/bin/python3
"""Runs README.md's commands, so that the README cannot drift from the code.

Every fenced ```sh block of README.md is a command block; no other shell-like fence
(bash, console, shell) is allowed, so that no command escapes this test. A block may be
marked on the line before it:
  <!-- readme-test: setup -->  the first command and its follow-up: run first, with
                               GRANRHEO_BUILD_DIR pointing at this build (already built, so
                               setup.sh only checks packages and runs its sweep) and a smaller
                               sweep through GRANRHEO_LOCAL_FLAGS;
  <!-- readme-test: ci -->     the second command: .ci/run must run exactly it (CI does);
  <!-- readme-test: slurm -->  run by the test deploy.slurm on a real Slurm, which reads it
                               from README.md itself.
The setup blocks and then the unmarked blocks run in order in one bash (set -euo pipefail), in
a fresh temporary folder laid out like the source tree (build/, scripts/, deploy/, bench/ linked in),
with HOME there too; background processes the blocks start are stopped at the end.

Usage: readme_test.py SOURCE_DIR BUILD_DIR
"""
import os
import pathlib
import re
import shlex
import subprocess
import sys
import tempfile

from script_test import require_built

source_dir = pathlib.Path(sys.argv[1]).resolve()
build_dir = pathlib.Path(sys.argv[2]).resolve()
readme = (source_dir / "README.md").read_text()

require_built(*(build_dir / binary for binary in
                 ("client/granrheo", "server/granrheo-server", "worker/granrheo-worker")))

FENCE = re.compile(r"^```(\S*)\s*$")
MARK = re.compile(r"^<!-- readme-test: (\w+) -->$")
lines = readme.splitlines()
blocks = []  # (mark or None, first line number, text)
errors = []
index = 0
while index < len(lines):
    fence = FENCE.match(lines[index])
    if not fence:
        index += 1
        continue
    language = fence.group(1)
    start = index + 1
    end = start
    while end < len(lines) and lines[end].strip() != "```":
        end += 1
    previous = next((lines[i] for i in range(index - 1, -1, -1) if lines[i].strip()), "")
    mark = MARK.match(previous.strip())
    if language == "sh":
        blocks.append((mark.group(1) if mark else None, start + 1, "\n".join(lines[start:end])))
    elif language in ("bash", "shell", "console", "zsh"):
        errors.append(f"README.md:{start}: a ```{language} block is not run by any test; use ```sh")
    elif mark:
        errors.append(f"README.md:{start}: a readme-test mark on a ```{language} block")
    index = end + 1

marks = [mark for mark, _, _ in blocks]
for mark in set(marks) - {None, "setup", "ci", "slurm"}:
    errors.append(f"README.md: unknown mark readme-test: {mark}")
for needed in ("setup", "ci", "slurm"):
    if needed not in marks:
        errors.append(f"README.md: no block marked readme-test: {needed}")

# The second command is what CI runs: .ci/run must execute it and nothing else of substance.
ci_run = (source_dir / ".ci" / "run").read_text()
for _, line, text in (b for b in blocks if b[0] == "ci"):
    command = text.strip()
    if len(command.splitlines()) != 1 or command.split()[0] not in ci_run:
        errors.append(f"README.md:{line}: .ci/run does not run `{command}`")
if errors:
    print("FAILED:\n" + "\n".join(errors))
    sys.exit(1)

with tempfile.TemporaryDirectory(prefix="granrheo-readme-") as folder:
    work = pathlib.Path(folder)
    for name in ("scripts", "deploy", "bench"):
        (work / name).symlink_to(source_dir / name)
    (work / "build").symlink_to(build_dir)
    (work / "home").mkdir()
    script = ["set -euo pipefail",
              # Stop what the blocks left running in the background, by PID. A job that ended
              # by itself between `jobs -p` and `kill` makes kill fail: `|| true`, or errexit
              # would end the trap with status 1 after every command had passed.
              "trap 'status=$?; for pid in $(jobs -p); do kill $pid 2>/dev/null || true; done; "
              "wait; exit $status' EXIT"]
    ordered = [b for b in blocks if b[0] == "setup"] + [b for b in blocks if b[0] is None]
    for _, line, text in ordered:
        script.append(f"echo {shlex.quote(f'+++ README.md:{line}')}")
        script.append(text)
    environment = {key: value for key, value in os.environ.items()
                   if not key.startswith("GRANRHEO_")}
    environment.update(HOME=str(work / "home"), GRANRHEO_BUILD_DIR=str(build_dir),
                       GRANRHEO_BUILD_JOBS="1",
                       GRANRHEO_LOCAL_FLAGS="--N 64 --omega 0.1 --cycles 2")
    result = subprocess.run(["bash", "-c", "\n".join(script)], cwd=work, env=environment,
                            stdin=subprocess.DEVNULL, timeout=840)
    if result.returncode != 0:
        print(f"FAILED: README.md's commands exited with {result.returncode}")
        sys.exit(1)
    for expected in ("granrheo.db", "job.json", "results.csv", "cycles.csv"):
        if not (work / expected).is_file() or not (work / expected).stat().st_size:
            print(f"FAILED: the tour left {expected} empty")
            sys.exit(1)
print(f"README.md: {len(ordered)} blocks ran; {marks.count('ci')} run by .ci/run, "
      f"{marks.count('slurm')} by deploy.slurm")
