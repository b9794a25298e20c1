# The API's generated code, as one library every service part links.
add_library(granrheo_proto granrheo.proto)
target_link_libraries(granrheo_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(granrheo_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET granrheo_proto LANGUAGE cpp)
protobuf_generate(TARGET granrheo_proto LANGUAGE grpc
                  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
                  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>")
# Generated code is not ours to warn about.
target_compile_options(granrheo_proto PRIVATE -w)
