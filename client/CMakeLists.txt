# The granrheo CLI: every client/*.cc but the table library goes into the one binary.
# run_command*.cc needs only the engine; the service subcommands and the embedded one-machine
# mode need the proto, server and worker libraries.
add_library(granrheo_client_table table.cc)
granrheo_include_paths(granrheo_client_table PUBLIC client/table.h)
target_link_libraries(granrheo_client_table PUBLIC granrheo_common nlohmann_json::nlohmann_json)

file(GLOB GRANRHEO_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(REMOVE_ITEM GRANRHEO_CLI_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/table.cc)
set(GRANRHEO_CLI_LIBS granrheo_client_table granrheo_engine granrheo_contract CLI11::CLI11 nlohmann_json::nlohmann_json
    granrheo_worker_lib granrheo_server_lib granrheo_proto granrheo_common_grpc)
# `granrheo dashboard` serves its page from the binary: client/dashboard/ as a generated header.
set(GRANRHEO_DASHBOARD_HTML ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/index.html)
set(GRANRHEO_DASHBOARD_JS ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/dashboard.js)
set(GRANRHEO_DASHBOARD_HEADER ${PROJECT_BINARY_DIR}/generated/client/dashboard_assets.h)
add_custom_command(
  OUTPUT ${GRANRHEO_DASHBOARD_HEADER}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${GRANRHEO_DASHBOARD_HEADER} -DHTML=${GRANRHEO_DASHBOARD_HTML}
          -DJS=${GRANRHEO_DASHBOARD_JS} -P ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/embed.cmake
  DEPENDS ${GRANRHEO_DASHBOARD_HTML} ${GRANRHEO_DASHBOARD_JS}
          ${CMAKE_CURRENT_SOURCE_DIR}/dashboard/embed.cmake
  COMMENT "Embedding the dashboard's page and script")
granrheo_add_binary(granrheo SOURCES ${GRANRHEO_CLI_SOURCES} ${GRANRHEO_DASHBOARD_HEADER}
                    LIBS ${GRANRHEO_CLI_LIBS} PkgConfig::HTTPLIB PkgConfig::YAMLCPP INCLUDES client)
target_include_directories(granrheo PRIVATE ${PROJECT_BINARY_DIR}/generated)
