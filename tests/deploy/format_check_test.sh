#!/usr/bin/env bash
# scripts/check-format.sh (scripts/test.sh's format stage) on a scratch git tree with the
# repository's .clang-format:
# - two formatted files: it exits 0;
# - one of them mis-formatted: it exits 1 naming that file only, with the command that
#   formats it, and after that command it passes again;
# - a folder that is not a git checkout: it exits 2 saying so.
#
# Usage: format_check_test.sh SOURCE_DIR. Exits 77 (SKIPPED) without clang-format or git.
set -euo pipefail

source_dir=$1
fail() { echo "FAILED: $*"; exit 1; }
for tool in clang-format git; do
  command -v "${tool}" >/dev/null || { echo "SKIPPED: ${tool} not found"; exit 77; }
done

scratch=$(mktemp -d)
trap 'rm -rf "${scratch}"' EXIT
tree="${scratch}/tree"
mkdir -p "${tree}/scripts" "${tree}/server"
cp "${source_dir}/scripts/check-format.sh" "${tree}/scripts/"
cp "${source_dir}/.clang-format" "${tree}/"
printf '#pragma once\n\nint lease_seconds();\n' >"${tree}/server/lease.h"
formatted_source=$'#include "server/lease.h"\n\nint lease_seconds() { return 30; }\n'
printf '%s' "${formatted_source}" >"${tree}/server/lease.cc"
git -C "${tree}" init -q
git -C "${tree}" add .

status=0
output=$("${tree}/scripts/check-format.sh" "${tree}" 2>&1) || status=$?
((status == 0)) || fail "formatted files: expected exit 0, got ${status}: ${output}"
grep -q "all 2 C++ files are clang-formatted" <<<"${output}" || fail "formatted files: ${output}"

drifting_source=$'#include "server/lease.h"\n\nint   lease_seconds( ) {return 30;}\n'
printf '%s' "${drifting_source}" >"${tree}/server/lease.cc"
git -C "${tree}" add server/lease.cc
status=0
output=$("${tree}/scripts/check-format.sh" "${tree}" 2>&1) || status=$?
((status == 1)) || fail "a mis-formatted file: expected exit 1, got ${status}: ${output}"
grep -q "1 of 2 C++ files are not clang-formatted" <<<"${output}" ||
  fail "the count of drifting files is missing: ${output}"
grep -qx "  server/lease.cc" <<<"${output}" || fail "the drifting file is not named: ${output}"
! grep -q "lease.h" <<<"${output}" || fail "a formatted file is named: ${output}"
fix=$(grep -x "  clang-format -i server/lease.cc" <<<"${output}") ||
  fail "no command that formats the file: ${output}"
(cd "${tree}" && eval "${fix}")
"${tree}/scripts/check-format.sh" "${tree}" >/dev/null 2>&1 ||
  fail "still failing after the printed command: $(cat "${tree}/server/lease.cc")"

mkdir "${scratch}/not-git"
status=0
output=$(GIT_CEILING_DIRECTORIES="${scratch}" "${tree}/scripts/check-format.sh" \
  "${scratch}/not-git" 2>&1) || status=$?
((status == 2)) || fail "not a git checkout: expected exit 2, got ${status}: ${output}"
grep -q "not a git checkout" <<<"${output}" || fail "not a git checkout: ${output}"
echo "check-format: passes formatted files, names a drifting one with the command that fixes it"
