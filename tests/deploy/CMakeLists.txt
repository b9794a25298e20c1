# Tests of what deploy/, scripts/ and README.md promise. They are scripts, not GoogleTest: each
# exits 0 (passed), 77 (SKIPPED, with the reason printed) or anything else (failed). All carry
# the label "deploy"; the real-Slurm test also "slurm", the README tour also "e2e".
set(GRANRHEO_DEPLOY_TEST_DIR ${CMAKE_CURRENT_SOURCE_DIR})
set(GRANRHEO_SYSTEM_PYTHON /usr/bin/python3)

# The built binaries' paths.
foreach(binary granrheo granrheo-server granrheo-worker)
  set(path_of_${binary} $<TARGET_FILE:${binary}>)
endforeach()

#   granrheo_add_script_test(NAME COMMAND cmd args... [LABELS l...] [TIMEOUT s])
function(granrheo_add_script_test name)
  cmake_parse_arguments(S "" "TIMEOUT" "COMMAND;LABELS" ${ARGN})
  if(NOT S_TIMEOUT)
    set(S_TIMEOUT 120)
  endif()
  add_test(NAME ${name} COMMAND ${S_COMMAND})
  set_tests_properties(${name} PROPERTIES LABELS "deploy;${S_LABELS}" TIMEOUT ${S_TIMEOUT}
                       SKIP_RETURN_CODE 77)
endfunction()

granrheo_add_script_test(deploy.shell_scripts
  COMMAND bash ${GRANRHEO_DEPLOY_TEST_DIR}/shell_scripts_test.sh ${PROJECT_SOURCE_DIR})
granrheo_add_script_test(deploy.install_deps
  COMMAND bash ${GRANRHEO_DEPLOY_TEST_DIR}/install_deps_test.sh ${PROJECT_SOURCE_DIR})
granrheo_add_script_test(deploy.format_check
  COMMAND bash ${GRANRHEO_DEPLOY_TEST_DIR}/format_check_test.sh ${PROJECT_SOURCE_DIR})
granrheo_add_script_test(deploy.systemd_units
  COMMAND bash ${GRANRHEO_DEPLOY_TEST_DIR}/systemd_units_test.sh ${PROJECT_SOURCE_DIR}/deploy/systemd
          ${path_of_granrheo-server} ${path_of_granrheo-worker})
granrheo_add_script_test(deploy.k8s_manifests
  COMMAND ${GRANRHEO_SYSTEM_PYTHON} ${GRANRHEO_DEPLOY_TEST_DIR}/k8s_manifests_test.py
          ${PROJECT_SOURCE_DIR}/deploy/k8s ${path_of_granrheo-server} ${path_of_granrheo-worker})
granrheo_add_script_test(deploy.container
  COMMAND ${GRANRHEO_SYSTEM_PYTHON} ${GRANRHEO_DEPLOY_TEST_DIR}/container_test.py
          ${PROJECT_SOURCE_DIR}/deploy/container/Containerfile ${PROJECT_SOURCE_DIR}/scripts/packages.txt
          ${path_of_granrheo} ${path_of_granrheo-server} ${path_of_granrheo-worker})

# Slurm's daemons listen on fixed ports: one such test on the machine at a time.
granrheo_add_script_test(deploy.slurm LABELS slurm TIMEOUT 600
  COMMAND bash ${GRANRHEO_DEPLOY_TEST_DIR}/slurm_test.sh ${path_of_granrheo-server}
          ${path_of_granrheo-worker} ${path_of_granrheo} ${PROJECT_SOURCE_DIR})
set_tests_properties(deploy.slurm PROPERTIES RESOURCE_LOCK slurm_ports)

granrheo_add_script_test(deploy.readme LABELS e2e TIMEOUT 900
  COMMAND ${GRANRHEO_SYSTEM_PYTHON} ${GRANRHEO_DEPLOY_TEST_DIR}/readme_test.py
          ${PROJECT_SOURCE_DIR} ${CMAKE_BINARY_DIR})
# The tour listens on the fixed ports the README shows.
set_tests_properties(deploy.readme PROPERTIES RESOURCE_LOCK "port_50051;port_50052")
