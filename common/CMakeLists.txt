# What server, worker and CLI share beyond the API: token files and the rules for text that
# reaches logs and terminals. No gRPC, no SQLite, no logging: each program reports for itself.
add_library(granrheo_common text.cc token_file.cc)
target_include_directories(granrheo_common PUBLIC ${PROJECT_SOURCE_DIR})
