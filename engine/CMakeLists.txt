# The physics library. Sources are globbed so that every engine/src/*.cc (including files
# other engineers add, such as lammps_data.cc) is part of it without editing this file.
file(GLOB GRANRHEO_ENGINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(granrheo_engine STATIC ${GRANRHEO_ENGINE_SOURCES})
target_include_directories(granrheo_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                           PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
