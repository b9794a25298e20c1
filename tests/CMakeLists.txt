# Tests mirror the source folders; each folder's owner keeps its CMakeLists.txt.
foreach(dir engine common client server worker e2e deploy faults)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
