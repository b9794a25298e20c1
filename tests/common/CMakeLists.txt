# The build version's script (common/build_version.cmake) on scratch git trees.
find_package(Git QUIET)
if(GIT_FOUND)
  add_test(NAME common.build_version
           COMMAND ${CMAKE_COMMAND} -DSCRIPT=${PROJECT_SOURCE_DIR}/common/build_version.cmake
                   -DGIT=${GIT_EXECUTABLE} -DWORK=${CMAKE_CURRENT_BINARY_DIR}/build_version_scratch
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/build_version_test.cmake)
  set_tests_properties(common.build_version PROPERTIES LABELS build TIMEOUT 60)
endif()

# What server, worker and CLI share (common/): ids, token loading, stop signals, channels.
granrheo_add_test(common_test SOURCES random_id_test.cc stop_signals_test.cc token_file_test.cc LIBS granrheo_common LABELS common)
granrheo_add_test(common_connection_test SOURCES connection_test.cc
                  LIBS granrheo_common_grpc granrheo_proto LABELS common)
