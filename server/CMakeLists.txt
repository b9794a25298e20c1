# granrheo-server: everything but main.cc is granrheo_server_lib, which tests, the load
# benchmark and the embedded one-machine mode link. It never links the engine: it judges a job
# by the contract library, as the worker does.
find_package(OpenSSL REQUIRED)

add_library(granrheo_server_lib
  auth.cc
  db_lock.cc
  group_commit.cc
  log.cc
  job_queue.cc
  request_errors.cc
  results.cc
  server.cc
  services.cc
  sqlite.cc
  store.cc
  validation.cc)
granrheo_include_paths(granrheo_server_lib PUBLIC server)
target_link_libraries(granrheo_server_lib
  PUBLIC granrheo_contract granrheo_proto granrheo_common gRPC::grpc++ SQLite::SQLite3
  PRIVATE granrheo_common_grpc gRPC::grpc++_reflection spdlog::spdlog OpenSSL::Crypto)

granrheo_add_binary(granrheo-server SOURCES main.cc LIBS granrheo_server_lib spdlog::spdlog CLI11::CLI11)
