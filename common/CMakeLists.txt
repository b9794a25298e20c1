# What server, worker and CLI share beyond the API: token files, random ids, stop signals, the
# message cap, the rules for text that reaches logs and terminals, and the build's version. No
# gRPC, no SQLite, no logging: each program reports for itself (the CLI's table library links
# this without gRPC). The gRPC side of it, the channel and the bearer token, is
# granrheo_common_grpc below.
add_library(granrheo_common random_id.cc stop_signals.cc text.cc token_file.cc version.cc)
granrheo_include_paths(granrheo_common PUBLIC common)
target_link_libraries(granrheo_common PUBLIC Threads::Threads)

# The worker's and the CLI's channel to the server (grpc/connection.h). grpc/request_parsing.h
# belongs to granrheo_proto: the generated granrheo.grpc.pb.h includes it (proto/CMakeLists.txt).
add_library(granrheo_common_grpc grpc/connection.cc)
target_link_libraries(granrheo_common_grpc PUBLIC granrheo_common gRPC::grpc++)

# The build version (project version + git commit, common/build_version.cmake), regenerated at
# every build so that it never goes stale; the header changes, and version.cc (the one file
# that includes it) recompiles, only when the commit or the work tree's cleanliness does.
find_package(Git QUIET)
set(GRANRHEO_BUILD_VERSION_HEADER ${PROJECT_BINARY_DIR}/generated/common/build_version.h)
add_custom_target(granrheo_build_version
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${GRANRHEO_BUILD_VERSION_HEADER}
          -DVERSION=${PROJECT_VERSION} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
          -DGIT=${GIT_EXECUTABLE} -P ${CMAKE_CURRENT_SOURCE_DIR}/build_version.cmake
  BYPRODUCTS ${GRANRHEO_BUILD_VERSION_HEADER}
  COMMENT "Checking the build version"
  VERBATIM)
add_dependencies(granrheo_common granrheo_build_version)
target_include_directories(granrheo_common PRIVATE ${PROJECT_BINARY_DIR}/generated)
