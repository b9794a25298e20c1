# Placeholder until the engine sources land; the engine's owner replaces this file.
add_library(granrheo_engine INTERFACE)
target_include_directories(granrheo_engine INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
