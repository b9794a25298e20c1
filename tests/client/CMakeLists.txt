# `granrheo run` tested as a user runs it: the real binary as a subprocess.
granrheo_add_test(run_command_test SOURCES run_command_test.cc LIBS nlohmann_json::nlohmann_json)
target_compile_definitions(run_command_test PRIVATE GRANRHEO_CLI="$<TARGET_FILE:granrheo>")
add_dependencies(run_command_test granrheo)
# The tables' CSV and JSON on their own.
granrheo_add_test(client_table_test SOURCES table_test.cc LIBS granrheo_client_table)
