# The API's generated code, as one library every service part links.
add_library(granrheo_proto granrheo.proto)
target_link_libraries(granrheo_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_include_directories(granrheo_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
granrheo_include_paths(granrheo_proto PUBLIC common/grpc/request_parsing.h)
protobuf_generate(TARGET granrheo_proto LANGUAGE cpp)
# The gRPC code by hand rather than protobuf_generate, which passes no plugin options here:
# additional_header_includes makes granrheo.grpc.pb.h include common/grpc/request_parsing.h
# (why: there).
set(GRANRHEO_GRPC_SOURCES ${CMAKE_CURRENT_BINARY_DIR}/granrheo.grpc.pb.h
                          ${CMAKE_CURRENT_BINARY_DIR}/granrheo.grpc.pb.cc)
add_custom_command(
  OUTPUT ${GRANRHEO_GRPC_SOURCES}
  COMMAND protobuf::protoc
  ARGS --grpc_out=additional_header_includes=common/grpc/request_parsing.h:${CMAKE_CURRENT_BINARY_DIR}
       --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>
       -I ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/granrheo.proto
  DEPENDS granrheo.proto ${PROJECT_SOURCE_DIR}/common/grpc/request_parsing.h protobuf::protoc gRPC::grpc_cpp_plugin
  COMMENT "Running the gRPC plugin on granrheo.proto"
  VERBATIM)
target_sources(granrheo_proto PRIVATE ${GRANRHEO_GRPC_SOURCES})
# Generated code is not ours to warn about.
target_compile_options(granrheo_proto PRIVATE -w)
