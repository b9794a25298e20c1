#!/usr/bin/env bash
# Checks that every tracked C++ file (*.cc, *.h) is formatted as the repository's .clang-format
# says (clang-format --dry-run --Werror). scripts/test.sh runs it as its first stage.
#
# Usage: check-format.sh [SOURCE_DIR] (default: the repository holding this script).
# Exits 0 when every file is formatted; 1 naming the files that drift and the command that
# formats them; 2 when it cannot check (no clang-format, or SOURCE_DIR is not a git checkout).
# Requires: Debian 12's clang-format (14; another version may format differently) and git.
# CLANG_FORMAT names another clang-format binary.
set -euo pipefail

source_dir=${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)}
clang_format=${CLANG_FORMAT:-clang-format}

if ! command -v "${clang_format}" >/dev/null; then
  echo "check-format: ${clang_format} not found (Debian package clang-format)" >&2
  exit 2
fi
if ! git -C "${source_dir}" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  echo "check-format: ${source_dir} is not a git checkout: cannot list the tracked files" >&2
  exit 2
fi
mapfile -d '' -t files < <(git -C "${source_dir}" ls-files -z -- '*.cc' '*.h')

cd "${source_dir}"
drifting=()
for file in "${files[@]}"; do
  if ! "${clang_format}" --dry-run --Werror "${file}" >/dev/null 2>&1; then
    drifting+=("${file}")
  fi
done

if ((${#drifting[@]} > 0)); then
  echo "check-format: ${#drifting[@]} of ${#files[@]} C++ files are not clang-formatted:" >&2
  printf '  %s\n' "${drifting[@]}" >&2
  echo "check-format: to format them, run in ${source_dir}:" >&2
  echo "  ${clang_format} -i ${drifting[*]}" >&2
  exit 1
fi
echo "check-format: all ${#files[@]} C++ files are clang-formatted ($("${clang_format}" --version))"
