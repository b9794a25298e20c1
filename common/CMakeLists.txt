# What server, worker and CLI share beyond the API: token files, the rules for text that
# reaches logs and terminals, and the build's version. No gRPC, no SQLite, no logging: each
# program reports for itself.
add_library(granrheo_common text.cc token_file.cc version.cc)
target_include_directories(granrheo_common PUBLIC ${PROJECT_SOURCE_DIR})
# Only version.cc sees the definition, so a new version rebuilds one file.
set_source_files_properties(version.cc PROPERTIES
  COMPILE_DEFINITIONS GRANRHEO_VERSION="${PROJECT_VERSION}")
