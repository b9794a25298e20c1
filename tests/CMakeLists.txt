# Tests mirror the source folders; each folder's owner keeps its CMakeLists.txt. Every folder
# is required: a missing one fails the configure rather than dropping its tests.
foreach(dir engine common client server worker e2e deploy faults)
  add_subdirectory(${dir})
endforeach()
