#!/usr/bin/env bash
# Runs shellcheck (every severity) on the project's shell scripts: the set-up and test commands,
# .ci/run, the Slurm batch script, these tests and the fault suite's scripts.
#
# Usage: shell_scripts_test.sh SOURCE_DIR. Exits 77 (SKIPPED) without shellcheck.
set -euo pipefail

source_dir=$1
command -v shellcheck >/dev/null ||
  { echo "SKIPPED: shellcheck not found (Debian package shellcheck)"; exit 77; }

cd "${source_dir}"
scripts=(scripts/*.sh .ci/run deploy/slurm/*.sbatch tests/deploy/*.sh tests/faults/*.sh)
shellcheck --shell=bash "${scripts[@]}"
echo "shellcheck: ${#scripts[@]} scripts clean"
