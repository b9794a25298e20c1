#!/usr/bin/env bash
# The second command: builds granrheo and runs its whole test suite; exits non-zero on any
# failure. CI runs it through .ci/run.
#
# Stages, in this order:
# 1. install the missing packages (scripts/install-deps.sh);
# 2. format: clang-format --dry-run --Werror on every tracked *.cc and *.h
#    (scripts/check-format.sh); it names the files that drift and the command that fixes them;
# 3. release: a Release build in build/ running every ctest test;
# 4. sanitize: an AddressSanitizer + UndefinedBehaviorSanitizer build in build-asan running the
#    tests except the slow multi-process ones (labels slurm, e2e, slow, deploy).
# A failing stage does not stop the later ones. The last line is the summary:
# "test.sh: N passed, N failed, N skipped" (the ctest counts of all stages).
#
# Requires: root when packages are missing (the Slurm test also needs root to start its
# daemons; without root it skips). Environment:
#   GRANRHEO_TEST_JOBS   parallel build jobs and ctest jobs (default 2)
#   GRANRHEO_SANITIZE    1 (default) runs the sanitizer stage, 0 skips it
set -euo pipefail

source_dir=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)
jobs=${GRANRHEO_TEST_JOBS:-2}
run_sanitizer_stage=${GRANRHEO_SANITIZE:-1}
sanitizer_excluded_labels='^(slurm|e2e|slow|deploy)$'
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-${source_dir}}

total_passed=0
total_failed=0
total_skipped=0
stage_failed=0
script_start=${SECONDS}

# Adds one ctest run's JUnit counts to the totals and prints them.
count_results() {
  local stage=$1 junit=$2
  local tests=0 failures=0 skipped=0 line
  if [[ -f "${junit}" ]]; then
    # ctest writes the <testsuite ...> attributes one per line. (No pipe into grep -m1: under
    # pipefail the writer's SIGPIPE would fail the line.)
    local flattened
    flattened=$(tr '\n\t' '  ' <"${junit}")
    line=$(grep -m1 -o '<testsuite [^>]*>' <<<"${flattened}" || true)
    tests=$(sed -n 's/.* tests="\([0-9]*\)".*/\1/p' <<<"${line}")
    failures=$(sed -n 's/.* failures="\([0-9]*\)".*/\1/p' <<<"${line}")
    skipped=$(sed -n 's/.* skipped="\([0-9]*\)".*/\1/p' <<<"${line}")
  fi
  local passed=$((${tests:-0} - ${failures:-0} - ${skipped:-0}))
  echo "test.sh [${stage}]: ${passed} passed, ${failures:-0} failed, ${skipped:-0} skipped"
  total_passed=$((total_passed + passed))
  total_failed=$((total_failed + ${failures:-0}))
  total_skipped=$((total_skipped + ${skipped:-0}))
}

# Configures (once) and builds one build folder, then runs ctest there. Extra arguments go to
# ctest.
build_and_test() {
  local stage=$1 build_dir=$2
  shift 2
  local stage_start=${SECONDS}
  echo "=== test.sh [${stage}]: build in ${build_dir}"
  if [[ ! -f "${build_dir}/build.ninja" ]]; then
    if ! cmake -S "${source_dir}" -B "${build_dir}" -G Ninja "${cmake_flags[@]}"; then
      echo "test.sh [${stage}]: CMake configure failed" >&2
      return 1
    fi
  fi
  if ! ninja -C "${build_dir}" -j "${jobs}"; then
    echo "test.sh [${stage}]: build failed" >&2
    return 1
  fi
  echo "=== test.sh [${stage}]: built in $((SECONDS - stage_start)) s; running ctest"
  local junit="${build_dir}/ctest-junit.xml"
  rm -f "${junit}"
  local ctest_status=0
  ctest --test-dir "${build_dir}" --output-on-failure --no-tests=error -j "${jobs}" \
    --output-junit "${junit}" "$@" || ctest_status=$?
  count_results "${stage}" "${junit}"
  echo "=== test.sh [${stage}]: finished in $((SECONDS - stage_start)) s"
  return "${ctest_status}"
}

"${source_dir}/scripts/install-deps.sh"

echo "=== test.sh [format]: clang-format --dry-run --Werror on the tracked C++ files"
if ! "${source_dir}/scripts/check-format.sh" "${source_dir}"; then
  echo "test.sh [format]: failed" >&2
  stage_failed=1
fi

cmake_flags=(-DCMAKE_BUILD_TYPE=Release)
build_and_test release "${source_dir}/build" || stage_failed=1

if [[ "${run_sanitizer_stage}" == 1 ]]; then
  cmake_flags=(-DCMAKE_BUILD_TYPE=Release -DGRANRHEO_SANITIZE=ON)
  # Leaks and undefined behaviour fail the test that caused them, with a stack trace.
  export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0}
  export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
  build_and_test sanitize "${source_dir}/build-asan" -LE "${sanitizer_excluded_labels}" \
    || stage_failed=1
fi

echo "=== test.sh: finished in $((SECONDS - script_start)) s"
if ((stage_failed)) && ((total_failed == 0)); then
  # A build or configure failure has no test counts: count it as one failure so the summary
  # can never read as a pass.
  total_failed=1
fi
echo "test.sh: ${total_passed} passed, ${total_failed} failed, ${total_skipped} skipped"
exit "${stage_failed}"
