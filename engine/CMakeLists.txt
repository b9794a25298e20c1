# The physics library. Sources are globbed so that every engine/src/*.cc (including files
# other engineers add, such as lammps_data.cc) is part of it without editing this file.
file(GLOB GRANRHEO_ENGINE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(granrheo_engine STATIC ${GRANRHEO_ENGINE_SOURCES})
target_include_directories(granrheo_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                           PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
# Eigen (header only) for the linear response's sparse solve; public because the tests use
# the stiffness terms (engine/src/linear_response.h) directly.
target_link_libraries(granrheo_engine PUBLIC granrheo_params Eigen3::Eigen Threads::Threads)
# The AVX2 code (force_loop_avx2.cc, and the target_clones of dynamics_loops.h) is compiled
# for x86-64 only, through function attributes rather than per-file flags, and chosen at run
# time; it is bit-identical to the scalar code, so every worker computes the same numbers
# either way.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  target_compile_definitions(granrheo_engine PRIVATE GRANRHEO_HAVE_AVX2_KERNEL=1)
endif()
