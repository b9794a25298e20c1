#!/usr/bin/env bash
# scripts/install-deps.sh on two package lists, without installing anything:
# - the real list on this machine (the suite was built, so every package is there): it says
#   so and exits 0;
# - a list with a package that is not installed, run as an unprivileged user: it exits 1,
#   names the missing package and prints the apt-get command to run as root.
#
# Usage: install_deps_test.sh SOURCE_DIR
set -euo pipefail

source_dir=$1
fail() { echo "FAILED: $*"; exit 1; }

output=$("${source_dir}/scripts/install-deps.sh")
grep -q "are installed" <<<"${output}" || fail "on the real list: ${output}"

scratch=$(mktemp -d)
trap 'rm -rf "${scratch}"' EXIT
chmod 0755 "${scratch}"
mkdir "${scratch}/scripts"
cp "${source_dir}/scripts/install-deps.sh" "${scratch}/scripts/"
printf '# test list\nbash   # installed everywhere\ngranrheo-no-such-package\n' \
  >"${scratch}/scripts/packages.txt"
chmod -R a+rX "${scratch}"

run_unprivileged=("${scratch}/scripts/install-deps.sh")
if [[ $(id -u) -eq 0 ]]; then
  run_unprivileged=(setpriv --reuid=nobody --regid=nogroup --clear-groups "${run_unprivileged[@]}")
fi
status=0
output=$("${run_unprivileged[@]}" 2>&1) || status=$?
((status == 1)) || fail "expected exit 1 for a missing package as non-root, got ${status}: ${output}"
grep -q "missing 1 of 2 packages: granrheo-no-such-package" <<<"${output}" ||
  fail "the missing package is not named: ${output}"
grep -q "apt-get install -y --no-install-recommends granrheo-no-such-package" <<<"${output}" ||
  fail "no apt-get command to run as root: ${output}"
echo "install-deps: reports a complete list, and names what is missing with the command to run"
