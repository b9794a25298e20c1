granrheo_add_test(worker_job_params_test SOURCES job_params_test.cc
                  LIBS granrheo_worker_lib granrheo_common LABELS worker)
granrheo_add_test(worker_loop_test SOURCES worker_loop_test.cc LIBS granrheo_worker_lib
                  LABELS worker TIMEOUT 300)
granrheo_add_test(worker_packing_cache_test SOURCES packing_cache_test.cc LIBS granrheo_worker_lib
                  LABELS worker)
# The server's sweep checks against the engine's own, job by job.
granrheo_add_test(server_agreement_test SOURCES server_agreement_test.cc
                  LIBS granrheo_worker_lib granrheo_server_lib LABELS worker)
