# One test binary per *_test.cc file, so a new engine test is one new file.
file(GLOB GRANRHEO_ENGINE_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
# threads_test and thread_team_test run the engine's threads: label `threads`, which the
# ThreadSanitizer stage runs (scripts/test.sh).
foreach(test_source ${GRANRHEO_ENGINE_TESTS})
  get_filename_component(test_name ${test_source} NAME_WE)
  set(test_labels "")
  if(test_name STREQUAL "threads_test" OR test_name STREQUAL "thread_team_test")
    set(test_labels threads)
  endif()
  granrheo_add_test(engine_${test_name} SOURCES ${test_source} LIBS granrheo_engine
                    INCLUDES engine/src LABELS ${test_labels})
endforeach()

# determinism_test compares one job's bits across processes and builds: job_bits under this
# engine, and job_bits_baseline under the engine compiled once more without its AVX2 code (no
# target_clones, no AVX2 force loop), which is the code a worker without AVX2 runs.
file(GLOB GRANRHEO_ENGINE_BASELINE_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/engine/src/*.cc)
add_library(granrheo_engine_baseline STATIC ${GRANRHEO_ENGINE_BASELINE_SOURCES})
target_include_directories(granrheo_engine_baseline PUBLIC ${PROJECT_SOURCE_DIR}/engine/include
                                                    PRIVATE ${PROJECT_SOURCE_DIR}/engine/src)
target_link_libraries(granrheo_engine_baseline PUBLIC granrheo_params Eigen3::Eigen Threads::Threads)
foreach(variant job_bits job_bits_baseline)
  add_executable(${variant} ${CMAKE_CURRENT_SOURCE_DIR}/job_bits_main.cc)
  granrheo_include_paths(${variant} PRIVATE tests)
endforeach()
target_link_libraries(job_bits PRIVATE granrheo_engine)
target_link_libraries(job_bits_baseline PRIVATE granrheo_engine_baseline)
add_dependencies(engine_determinism_test job_bits job_bits_baseline)
target_compile_definitions(engine_determinism_test PRIVATE
  GRANRHEO_JOB_BITS="$<TARGET_FILE:job_bits>"
  GRANRHEO_JOB_BITS_BASELINE="$<TARGET_FILE:job_bits_baseline>")
