# Benchmarks print the figures the docs quote; they are built, not run by ctest, except the
# soak at a small size (tests/server, test service_soak_small) and the sweep benchmark's quick
# form (tests/e2e, bench.sweep_quick).
add_subdirectory(engine)
add_subdirectory(service)
