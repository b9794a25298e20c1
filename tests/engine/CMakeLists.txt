# One test binary per *_test.cc file, so a new engine test is one new file.
file(GLOB GRANRHEO_ENGINE_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(test_source ${GRANRHEO_ENGINE_TESTS})
  get_filename_component(test_name ${test_source} NAME_WE)
  granrheo_add_test(engine_${test_name} SOURCES ${test_source} LIBS granrheo_engine)
endforeach()
