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
#    tests except the slow multi-process ones (labels slurm, e2e, slow, deploy);
# 5. tsan: a ThreadSanitizer build in build-tsan (-DGRANRHEO_TSAN=ON) of only the three
#    binaries and the tests that run threads, running the labels common, server, worker and e2e
#    among them. The point is the multi-process tests: service_e2e, cli_e2e, hardening_e2e and
#    bench.sweep_quick spawn the build-tsan binaries (server, workers, CLI), so races in each
#    program show under real traffic. In-process it runs the tests whose subject is threads:
#    server_job_queue_test and server_group_commit_test (concurrent reports, the group commit),
#    worker_loop_test (the lease loop against an in-process server), worker_packing_cache_test
#    (slots sharing a packing), common_test (the stop-signal thread), engine_threads_test and
#    engine_thread_team_test (label threads: one job's step on several threads,
#    Dynamics::set_threads, and the team's hand-out of parts, ThreadTeam::run_parts).
#    Not built, to keep the stage near 10 minutes cold on 2 cores: the other server, worker and
#    common tests (single-threaded logic, or the gRPC services over loopback, which the e2e
#    tests drive in the real server), service_grid_test (label cli: the CLI's grid parser, no
#    threads), dashboard_browser_test (headless chromium, not instrumented) and
#    lammps_crosscheck_test (one engine run against LAMMPS).
#    Not run: reproduction.tiny (24 jobs of `granrheo local`, 3 minutes under TSan for the
#    threads Cli.LocalThenStatusAndResultsReadTheSameFile runs in seconds), deploy.readme (the
#    README's commands on fixed ports, with the binaries the e2e tests run) and faults.netns
#    (root only, serial; its faults are the network's, not threads').
#    A race ends the process that has it (halt_on_error); its report also goes to
#    build-tsan/tsan-reports/, which fails the stage even where a test does not check a spawned
#    process's exit status. scripts/tsan.supp suppresses what Debian's uninstrumented gRPC,
#    abseil and OpenSSL order out of TSan's sight.
# A failing stage does not stop the later ones. The last line is the summary:
# "test.sh: N passed, N failed, N skipped" (the ctest counts of all stages).
#
# Requires: root when packages are missing (the Slurm test also needs root to start its
# daemons; without root it skips). Environment:
#   GRANRHEO_TEST_JOBS      parallel build jobs and ctest jobs (default 2)
#   GRANRHEO_RELEASE_STAGE  1 (default) runs the release stage, 0 skips it
#   GRANRHEO_SANITIZE       1 (default) runs the sanitize stage, 0 skips it
#   GRANRHEO_TSAN_STAGE     1 (default) runs the tsan stage, 0 skips it
#   TSAN_OPTIONS            appended to the tsan stage's own options (so it can override them)
set -euo pipefail

source_dir=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)
jobs=${GRANRHEO_TEST_JOBS:-2}
run_release_stage=${GRANRHEO_RELEASE_STAGE:-1}
run_sanitizer_stage=${GRANRHEO_SANITIZE:-1}
run_tsan_stage=${GRANRHEO_TSAN_STAGE:-1}
sanitizer_excluded_labels='^(slurm|e2e|slow|deploy)$'
tsan_labels='^(common|server|worker|e2e|threads)$'
tsan_excluded_labels='^(slurm|deploy|browser|lammps|reproduction)$'
tsan_excluded_tests='^faults[.]netns$'
# The tsan stage's ninja targets: the binaries the process-level tests spawn and the tests that
# run threads (a test whose target is not here does not run there: unbuilt, it has no labels).
tsan_targets=(granrheo granrheo-server granrheo-worker
              service_e2e_test cli_e2e_test hardening_e2e_test
              server_job_queue_test server_group_commit_test
              worker_loop_test worker_packing_cache_test common_test engine_threads_test
              engine_thread_team_test)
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

# Configures (once) with cmake_flags and builds one build folder (ninja_targets, or everything
# when empty), then runs ctest there. Extra arguments go to ctest.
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
  if ! ninja -C "${build_dir}" -j "${jobs}" "${ninja_targets[@]}"; then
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

ninja_targets=()
if [[ "${run_release_stage}" == 1 ]]; then
  cmake_flags=(-DCMAKE_BUILD_TYPE=Release)
  build_and_test release "${source_dir}/build" || stage_failed=1
fi

if [[ "${run_sanitizer_stage}" == 1 ]]; then
  cmake_flags=(-DCMAKE_BUILD_TYPE=Release -DGRANRHEO_SANITIZE=ON)
  # Leaks and undefined behaviour fail the test that caused them, with a stack trace.
  export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0}
  export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
  build_and_test sanitize "${source_dir}/build-asan" -LE "${sanitizer_excluded_labels}" \
    || stage_failed=1
fi

if [[ "${run_tsan_stage}" == 1 ]]; then
  tsan_build_dir="${source_dir}/build-tsan"
  tsan_reports="${tsan_build_dir}/tsan-reports"
  rm -rf "${tsan_reports}"
  mkdir -p "${tsan_reports}"
  cmake_flags=(-DCMAKE_BUILD_TYPE=Release -DGRANRHEO_TSAN=ON)
  ninja_targets=("${tsan_targets[@]}")
  # A race ends the process that has it (exit 66) with both threads' stacks, and the report
  # goes to a file of its own per process (tsan.PID), which the stage checks below.
  tsan_options="halt_on_error=1:second_deadlock_stack=1:log_path=${tsan_reports}/tsan"
  tsan_options+=":suppressions=${source_dir}/scripts/tsan.supp"
  export TSAN_OPTIONS="${tsan_options}${TSAN_OPTIONS:+:${TSAN_OPTIONS}}"
  tsan_failed=0
  build_and_test tsan "${tsan_build_dir}" -L "${tsan_labels}" -LE "${tsan_excluded_labels}" \
    -E "${tsan_excluded_tests}" || tsan_failed=1
  mapfile -t tsan_report_files < <(find "${tsan_reports}" -type f | sort)
  if ((${#tsan_report_files[@]} > 0)); then
    # Each report names both threads' stacks: the first in full, then one line per kind.
    echo "test.sh [tsan]: ThreadSanitizer reports from ${#tsan_report_files[@]} processes" \
      "in ${tsan_reports}; the first:" >&2
    cat "${tsan_report_files[0]}" >&2
    echo "test.sh [tsan]: every report's summary, with its count:" >&2
    cat "${tsan_report_files[@]}" | grep '^SUMMARY:' | sed 's/+0x[0-9a-f]*//g' | sort | uniq -c \
      | sort -rn >&2 || true
    tsan_failed=1
  fi
  ((tsan_failed == 0)) || stage_failed=1
fi

echo "=== test.sh: finished in $((SECONDS - script_start)) s"
if ((stage_failed)) && ((total_failed == 0)); then
  # A build or configure failure has no test counts: count it as one failure so the summary
  # can never read as a pass.
  total_failed=1
fi
echo "test.sh: ${total_passed} passed, ${total_failed} failed, ${total_skipped} skipped"
exit "${stage_failed}"
