# The CLI's grid parser on its own (no processes).
granrheo_add_test(service_grid_test SOURCES grid_test.cc ${PROJECT_SOURCE_DIR}/client/service_sweep.cc
  ${PROJECT_SOURCE_DIR}/client/protocol_options.cc ${PROJECT_SOURCE_DIR}/client/sweep_file.cc
  ${PROJECT_SOURCE_DIR}/client/did_you_mean.cc
                  LIBS granrheo_worker_lib granrheo_client_table CLI11::CLI11 PkgConfig::YAMLCPP
                  LABELS cli INCLUDES client)

# End-to-end tests: real granrheo-server, granrheo-worker and granrheo processes on loopback.
add_library(granrheo_e2e_harness STATIC harness.cc)
granrheo_include_paths(granrheo_e2e_harness PUBLIC tests)
# granrheo_proto: tests compare the CLI's tables with the API's descriptors.
target_link_libraries(granrheo_e2e_harness PUBLIC GTest::gtest SQLite::SQLite3 granrheo_proto)
target_compile_definitions(granrheo_e2e_harness PUBLIC
  GRANRHEO_SERVER_BINARY="$<TARGET_FILE:granrheo-server>"
  GRANRHEO_WORKER_BINARY="$<TARGET_FILE:granrheo-worker>"
  GRANRHEO_CLI_BINARY="$<TARGET_FILE:granrheo>")
foreach(test service_e2e cli_e2e)
  granrheo_add_test(${test}_test SOURCES ${test}_test.cc
                    LIBS granrheo_e2e_harness nlohmann_json::nlohmann_json
                    LABELS e2e TIMEOUT 300)
  # The tests run the binaries: build them first.
  add_dependencies(${test}_test granrheo-server granrheo-worker granrheo)
endforeach()
# Hostile input and broken surroundings of the real programs: the fault-injection suite.
granrheo_add_test(hardening_e2e_test SOURCES hardening_e2e_test.cc
                  LIBS granrheo_e2e_harness SQLite::SQLite3 LABELS e2e faults TIMEOUT 300)
add_dependencies(hardening_e2e_test granrheo-server granrheo-worker granrheo)
# `granrheo dashboard` in Debian's headless chromium (fails without chromium).
granrheo_add_test(dashboard_browser_test SOURCES dashboard_browser_test.cc
                  LIBS granrheo_e2e_harness nlohmann_json::nlohmann_json PkgConfig::HTTPLIB
                  LABELS e2e browser TIMEOUT 400)
add_dependencies(dashboard_browser_test granrheo-server granrheo-worker granrheo)
# granrheo against LAMMPS on one packing (skips without lmp).
granrheo_add_test(lammps_crosscheck_test SOURCES lammps_crosscheck_test.cc
                  LIBS granrheo_e2e_harness nlohmann_json::nlohmann_json
                  LABELS e2e lammps TIMEOUT 300)
target_compile_definitions(lammps_crosscheck_test PRIVATE
  GRANRHEO_SHEAR_LMP="${PROJECT_SOURCE_DIR}/bench/engine/shear.lmp")
add_dependencies(lammps_crosscheck_test granrheo)

# The paper-reproduction driver (bench/reproduction) on its tiny preset through `granrheo local`.
add_test(NAME reproduction.tiny
         COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/e2e/reproduction_tiny_test.py
                 ${PROJECT_SOURCE_DIR} $<TARGET_FILE:granrheo>)
set_tests_properties(reproduction.tiny PROPERTIES LABELS "e2e;reproduction" TIMEOUT 600)

# The sweep benchmark (bench/service/sweep_bench.py) on its seconds-long smoke run, so that it
# keeps working: server, workers and CLI as separate processes, 1 and 2 workers.
add_test(NAME bench.sweep_quick
         COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/bench/service/sweep_bench.py
                 --build ${CMAKE_BINARY_DIR} --quick --workdir ${CMAKE_CURRENT_BINARY_DIR}/sweep_bench)
set_tests_properties(bench.sweep_quick PROPERTIES LABELS "e2e" TIMEOUT 300)
