# The fault suite's process-level tests (label faults; the GoogleTest fault tests carry the
# label too, in their own folders). Scripts exit 0 (passed), 77 (skipped, reason printed) or
# anything else (failed). Labelled e2e as well: they run the release binaries, not the
# sanitizer build.
add_test(NAME faults.netns
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/netns_test.sh $<TARGET_FILE:granrheo>
                 $<TARGET_FILE:granrheo-server> $<TARGET_FILE:granrheo-worker>)
set_tests_properties(faults.netns PROPERTIES LABELS "faults;e2e" TIMEOUT 600 SKIP_RETURN_CODE 77
                     RUN_SERIAL TRUE)
