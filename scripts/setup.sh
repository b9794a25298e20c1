#!/usr/bin/env bash
# The first command: from a fresh Debian 12 machine to a finished sweep.
#
# Installs the missing packages (scripts/install-deps.sh), configures and builds granrheo
# (CMake + Ninja, Release) and runs a small sweep on the embedded default: `granrheo local`
# starts a server, workers for the local cores and a SQLite file granrheo.db in the current
# folder, shows a progress bar and prints the G', G'', A table. Afterwards
#   build/client/granrheo status --db granrheo.db
#   build/client/granrheo results SWEEP --db granrheo.db
# read the same file.
#
# Requires: root when packages are missing. Environment:
#   GRANRHEO_BUILD_DIR    where to build (default: build/ in the source tree)
#   GRANRHEO_BUILD_JOBS   parallel build jobs (default: the number of cores)
#   GRANRHEO_LOCAL_FLAGS  replaces the sweep's protocol flags (N, omega, cycles), e.g. for a
#                         quicker check: "--N 64 --omega 0.1 --cycles 2"
set -euo pipefail

source_dir=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)
build_dir=${GRANRHEO_BUILD_DIR:-${source_dir}/build}
build_jobs=${GRANRHEO_BUILD_JOBS:-$(nproc)}

"${source_dir}/scripts/install-deps.sh"

export CCACHE_BASEDIR=${CCACHE_BASEDIR:-${source_dir}}
# An existing build folder keeps its configuration: ninja re-runs CMake itself when a
# CMakeLists.txt changed.
if [[ ! -f "${build_dir}/build.ninja" ]]; then
  cmake -S "${source_dir}" -B "${build_dir}" -G Ninja -DCMAKE_BUILD_TYPE=Release
fi
ninja -C "${build_dir}" -j "${build_jobs}" granrheo granrheo-server granrheo-worker

# The default sweep: 2 friction coefficients x 2 strain amplitudes, one sample each, sized to
# finish in a few minutes on 2 cores (docs/deploy.md has the measured time).
read -r -a protocol_flags <<<"${GRANRHEO_LOCAL_FLAGS:---N 1000 --omega 1e-3 --cycles 3}"
"${build_dir}/client/granrheo" local --db granrheo.db --mu 0.1,1 --gamma0 1e-3,1e-2 \
  "${protocol_flags[@]}"

echo
echo "setup: done. The sweep is stored in $(pwd -P)/granrheo.db; read it again with"
echo "  ${build_dir}/client/granrheo status --db granrheo.db"
echo "This was a smoke test: 3 cycles are a start-up transient, so its A and phase mean nothing"
echo "yet. Numbers that do need the periodic state (docs/accuracy.md, \"Regimes\"), e.g.:"
echo "  ${build_dir}/client/granrheo local --mu 0.1,1 --gamma0 1e-3,1e-2 --omega 1e-2 --cycles 80"
