granrheo_add_test(server_store_test SOURCES store_test.cc LIBS granrheo_server_lib LABELS server)
granrheo_add_test(server_job_queue_test SOURCES job_queue_test.cc LIBS granrheo_server_lib LABELS server)
granrheo_add_test(server_group_commit_test SOURCES group_commit_test.cc LIBS granrheo_server_lib
                  LABELS server)
granrheo_add_test(server_validation_test SOURCES validation_test.cc LIBS granrheo_server_lib LABELS server)
granrheo_add_test(server_results_test SOURCES results_test.cc LIBS granrheo_server_lib LABELS server)
granrheo_add_test(server_auth_test SOURCES auth_test.cc LIBS granrheo_server_lib LABELS server)
granrheo_add_test(server_service_test SOURCES service_test.cc LIBS granrheo_server_lib LABELS server)
granrheo_add_test(server_restart_test SOURCES restart_test.cc LIBS granrheo_server_lib LABELS server)
target_compile_definitions(server_restart_test PRIVATE
                           GRANRHEO_SERVER_BINARY="$<TARGET_FILE:granrheo-server>")
add_dependencies(server_restart_test granrheo-server)
# What the server refuses so that a job's numbers are its own (label faults: the fault suite).
granrheo_add_test(server_trust_test SOURCES trust_test.cc LIBS granrheo_server_lib LABELS server faults)
# Hostile input and broken files (tokens, ids, names, bad bytes, damaged or shared databases,
# too many streams): the fault-injection suite.
granrheo_add_test(server_hardening_test SOURCES hardening_test.cc
                  LIBS granrheo_server_lib granrheo_client_table LABELS server faults)
# The soak benchmark at a small size (label faults, ~20 s): 50 workers, two kill -9 of the
# server, worker kills and, when root, three disk-full episodes on the database's own tmpfs
# (enough concurrent commits for group-commit failures to matter); it fails on a lost or
# wrongly attributed row, a foreign checkpoint, a contradicting report, an unfinished sweep or
# fewer than the two server kills.
add_test(NAME service_soak_small
         COMMAND bench_service_soak --server $<TARGET_FILE:granrheo-server> --workers 50 --mu 5
                 --gamma0 10 --samples 10 --cycles 10 --cycle-ms 100 --lease-seconds 2
                 --server-kill-every 4 --server-kills 2 --worker-kill-every 1
                 --disk-full-every 4 --disk-full-seconds 2 --tmpfs-mib 32 --max-seconds 150)
set_tests_properties(service_soak_small PROPERTIES LABELS faults TIMEOUT 240)
