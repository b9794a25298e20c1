# The service's load benchmark (docs/service.md "Load"): built, never run by ctest.
granrheo_add_binary(bench_service_load SOURCES bench_service_load.cc
                    LIBS granrheo_server_lib CLI11::CLI11)
