#!/usr/bin/env bash
# Installs the Debian 12 packages of scripts/packages.txt that are not installed yet.
#
# Requires: Debian 12 (apt-get, dpkg-query). Needs root only when something is missing; when
# everything is present it changes nothing and needs no network. A non-root caller with
# missing packages gets the exact apt-get command to run and exit code 1.
set -euo pipefail

scripts_dir=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)
package_list="${scripts_dir}/packages.txt"

# packages.txt: one name per line; '#' starts a comment.
mapfile -t wanted < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "${package_list}" | grep -v '^$')

missing=()
for package in "${wanted[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "${package}" 2>/dev/null || true)
  if [[ "${status}" != "install ok installed" ]]; then
    missing+=("${package}")
  fi
done

if ((${#missing[@]} == 0)); then
  echo "install-deps: all ${#wanted[@]} packages of scripts/packages.txt are installed"
  exit 0
fi

echo "install-deps: missing ${#missing[@]} of ${#wanted[@]} packages: ${missing[*]}"
if [[ $(id -u) -ne 0 ]]; then
  echo "install-deps: installing packages needs root; run as root:" >&2
  echo "  apt-get update && apt-get install -y --no-install-recommends ${missing[*]}" >&2
  exit 1
fi

export DEBIAN_FRONTEND=noninteractive
apt-get update
apt-get install -y --no-install-recommends "${missing[@]}"
echo "install-deps: installed ${missing[*]}"
