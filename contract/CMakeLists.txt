# The contract: what a job is, in one place (docs/service.md "Adding a protocol field").
#
# granrheo_params: a job's parameters (Params), their allowed ranges (limits.h) and validate(),
# with one message per field. Physics-free and proto-free: the engine links it.
add_library(granrheo_params src/params.cc)
target_include_directories(granrheo_params PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)

# granrheo_contract: the translation between the API's messages (granrheo.proto) and Params,
# the canonical form of a job that is hashed, and the check of a whole job message. The server,
# the worker and the CLI link it, so that the server refuses exactly what a worker would.
add_library(granrheo_contract src/job_params.cc)
target_link_libraries(granrheo_contract PUBLIC granrheo_params granrheo_proto)
