# common/build_version.cmake on scratch trees: the project version alone without git, in a
# tree inside another repository, and without a git program; "+g<commit>" in a checkout,
# ".dirty" once a tracked file changes (an untracked one does not count); and a rerun with
# nothing changed leaves the header untouched (so nothing recompiles).
# Run as: cmake -DSCRIPT=common/build_version.cmake -DGIT=/usr/bin/git -DWORK=scratch-dir
#         -P build_version_test.cmake
cmake_minimum_required(VERSION 3.25)
file(REMOVE_RECURSE "${WORK}")
set(tree "${WORK}/tree")
set(header "${WORK}/build_version.h")
file(WRITE "${tree}/a.txt" "a\n")

# Runs the script on `source` with `git` and checks the version it wrote.
function(expect_version source git expected what)
  execute_process(COMMAND "${CMAKE_COMMAND}" -DOUTPUT=${header} -DVERSION=0.1.0
                          -DSOURCE_DIR=${source} -DGIT=${git} -P "${SCRIPT}"
                  RESULT_VARIABLE failed)
  if(failed)
    message(FATAL_ERROR "${what}: build_version.cmake failed")
  endif()
  file(READ "${header}" text)
  if(NOT text MATCHES "#define GRANRHEO_BUILD_VERSION \"([^\"]*)\"")
    message(FATAL_ERROR "${what}: no GRANRHEO_BUILD_VERSION in:\n${text}")
  endif()
  if(NOT CMAKE_MATCH_1 STREQUAL expected)
    message(FATAL_ERROR "${what}: \"${CMAKE_MATCH_1}\", expected \"${expected}\"")
  endif()
  message(STATUS "${what}: ${CMAKE_MATCH_1}")
endfunction()

function(git)
  execute_process(COMMAND "${GIT}" -C "${tree}" -c user.name=test -c user.email=test@example.org
                          -c commit.gpgsign=false ${ARGN}
                  OUTPUT_VARIABLE out OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE failed)
  if(failed)
    message(FATAL_ERROR "git ${ARGN} failed")
  endif()
  set(git_out "${out}" PARENT_SCOPE)
endfunction()

expect_version("${tree}" "${GIT}" "0.1.0" "a tree without .git")
git(init -q)
git(add a.txt)
git(commit -q -m one)
git(rev-parse --short=7 HEAD)
set(commit "${git_out}")
expect_version("${tree}" "${GIT}" "0.1.0+g${commit}" "a clean checkout")

file(TIMESTAMP "${header}" before "%s" UTC)
execute_process(COMMAND "${CMAKE_COMMAND}" -E sleep 1.1)
expect_version("${tree}" "${GIT}" "0.1.0+g${commit}" "the same commit again")
file(TIMESTAMP "${header}" after "%s" UTC)
if(NOT before STREQUAL after)
  message(FATAL_ERROR "an unchanged version rewrote the header (${before} -> ${after})")
endif()

file(WRITE "${tree}/untracked.txt" "u\n")
expect_version("${tree}" "${GIT}" "0.1.0+g${commit}" "an untracked file")
file(APPEND "${tree}/a.txt" "b\n")
expect_version("${tree}" "${GIT}" "0.1.0+g${commit}.dirty" "a changed tracked file")
expect_version("${tree}" "" "0.1.0" "no git program")
file(WRITE "${tree}/copied/b.txt" "b\n")
expect_version("${tree}/copied" "${GIT}" "0.1.0" "a tree inside another repository")
file(REMOVE_RECURSE "${WORK}")
