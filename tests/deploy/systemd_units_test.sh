#!/usr/bin/env bash
# `systemd-analyze verify` on deploy/systemd's units, with the installed binary paths
# (/usr/local/bin/...) pointed at this build's binaries, since verify checks that every
# ExecStart= program exists. Any warning fails the test, and so does a verify that cannot tell
# a broken unit from a good one (checked first, on a copy with its ExecStart= removed). Every
# flag an ExecStart= passes must also be in that binary's --help, which verify cannot know.
#
# Usage: systemd_units_test.sh UNIT_DIR SERVER_BIN WORKER_BIN
# Exits 77 (SKIPPED) when systemd-analyze is not installed.
set -euo pipefail

unit_dir=$1
server_bin=$2
worker_bin=$3

command -v systemd-analyze >/dev/null ||
  { echo "SKIPPED: systemd-analyze not found (Debian package systemd)"; exit 77; }
for binary in "${server_bin}" "${worker_bin}"; do
  [[ -x "${binary}" ]] || { echo "SKIPPED: ${binary} is not built"; exit 77; }
done

scratch=$(mktemp -d)
trap 'rm -rf "${scratch}"' EXIT
mkdir "${scratch}/bin" "${scratch}/units" "${scratch}/broken"
ln -s "${server_bin}" "${scratch}/bin/granrheo-server"
ln -s "${worker_bin}" "${scratch}/bin/granrheo-worker"

units=()
for unit in "${unit_dir}"/*.service; do
  name=$(basename "${unit}")
  sed "s#/usr/local/bin/#${scratch}/bin/#g" "${unit}" >"${scratch}/units/${name}"
  units+=("${scratch}/units/${name}")
done
((${#units[@]} == 2)) || { echo "FAILED: expected 2 units in ${unit_dir}, found ${#units[@]}"; exit 1; }

# The tool must reject a unit without ExecStart=, or a pass below would mean nothing.
sed '/^ExecStart=/,/[^\\]$/d' "${units[0]}" >"${scratch}/broken/granrheo-broken.service"
if systemd-analyze verify "${scratch}/broken/granrheo-broken.service" >/dev/null 2>&1; then
  echo "FAILED: systemd-analyze verify accepted a unit with no ExecStart=; it checks nothing here"
  exit 1
fi

status=0
output=$(systemd-analyze verify "${units[@]}" 2>&1) || status=$?
if ((status != 0)) || [[ -n "${output}" ]]; then
  echo "FAILED: systemd-analyze verify (exit ${status}):"
  echo "${output}"
  exit 1
fi
for unit in "${units[@]}"; do
  # The ExecStart= command with its continuation lines joined.
  command_line=$(sed -n '/^ExecStart=/,/[^\\]$/p' "${unit}" | tr -d '\\\n')
  read -r -a words <<<"${command_line#ExecStart=}"
  binary=${words[0]}
  help_text=$("${binary}" --help)
  for word in "${words[@]:1}"; do
    [[ "${word}" == --* ]] || continue
    grep -q -- "${word}\b" <<<"${help_text}" ||
      { echo "FAILED: $(basename "${unit}") passes ${word}, which $(basename "${binary}") --help lacks"; exit 1; }
  done
done
echo "systemd-analyze verify: ${#units[@]} units clean: $(basename -a "${units[@]}" | tr '\n' ' ')"
