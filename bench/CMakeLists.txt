# Benchmarks print the figures the docs quote; they are built, never run by ctest.
foreach(dir engine service)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
