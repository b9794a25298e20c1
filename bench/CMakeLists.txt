# Benchmarks print the figures the docs quote; they are built, not run by ctest, except the
# soak at a small size (tests/server, test service_soak_small).
foreach(dir engine service)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
