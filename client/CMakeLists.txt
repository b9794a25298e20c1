# The granrheo CLI. run_command.cc needs only the engine; the service subcommands and the
# embedded one-machine mode need the proto, server and worker libraries.
add_library(granrheo_client_table table.cc)
target_include_directories(granrheo_client_table PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(granrheo_client_table PUBLIC nlohmann_json::nlohmann_json)

set(GRANRHEO_CLI_SOURCES main.cc run_command.cc service_commands.cc)
set(GRANRHEO_CLI_LIBS granrheo_client_table granrheo_engine CLI11::CLI11 nlohmann_json::nlohmann_json)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/embedded.cc)
  list(APPEND GRANRHEO_CLI_SOURCES embedded.cc)
endif()
foreach(lib granrheo_proto granrheo_server_lib granrheo_worker_lib)
  if(TARGET ${lib})
    list(APPEND GRANRHEO_CLI_LIBS ${lib})
  endif()
endforeach()
granrheo_add_binary(granrheo SOURCES ${GRANRHEO_CLI_SOURCES} LIBS ${GRANRHEO_CLI_LIBS})
