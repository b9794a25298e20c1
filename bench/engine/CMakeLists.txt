# Engine benchmarks: built with the project, run by hand (never by ctest); docs/speed.md and
# docs/accuracy.md quote what they print, with the commands.
granrheo_add_binary(bench_engine SOURCES bench_engine.cc LIBS granrheo_engine)
granrheo_add_binary(memory_probe SOURCES memory_probe.cc)  # no engine: the machine alone
