# The service's load benchmark (docs/service.md "Load"): built, never run by ctest.
granrheo_add_binary(bench_service_load SOURCES bench_service_load.cc
                    LIBS granrheo_server_lib CLI11::CLI11 INCLUDES bench/service)
# The service's soak benchmark (docs/service.md "Soak"): a granrheo-server process under
# faults; ctest runs it at a small size (tests/server, label faults).
granrheo_add_binary(bench_service_soak SOURCES bench_service_soak.cc
                    LIBS granrheo_server_lib CLI11::CLI11 INCLUDES bench/service)
