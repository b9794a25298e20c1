# The worker: the lease loop and engine driver as a library (the embedded one-machine mode of
# the CLI links it too), and the granrheo-worker binary around it.
add_library(granrheo_worker_lib worker.cc job_report.cc)
granrheo_include_paths(granrheo_worker_lib PUBLIC worker)
# spdlog is public: the embedded mode sets the log level of the worker it runs.
target_link_libraries(granrheo_worker_lib PUBLIC granrheo_engine granrheo_contract granrheo_proto gRPC::grpc++
                      spdlog::spdlog PRIVATE granrheo_common granrheo_common_grpc Threads::Threads)

granrheo_add_binary(granrheo-worker SOURCES main.cc
                    LIBS granrheo_worker_lib granrheo_common CLI11::CLI11 spdlog::spdlog)
