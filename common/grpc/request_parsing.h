// How the server parses the messages of the Report stream. gRPC's own parser
// (grpc::GenericDeserialize in grpcpp/impl/codegen/proto_utils.h) fails bytes that are not a
// JobReport silently on a stream: Read() returns false exactly as at the stream's end, so the
// handler would end the call OK. The generated granrheo.grpc.pb.h includes this file
// (proto/CMakeLists.txt passes it to the gRPC plugin as additional_header_includes), so a
// JobReport parses through these traits instead, which leave a note the handler reads
// (take_unparsed_request) to end the stream with INVALID_ARGUMENT. Serialising is gRPC's own.
// (Calls with one request, unary or server-streaming, parse through gRPC's MessageLite
// traits, which cannot be specialised for one message: server/request_errors.h.)
// It is common/, not server/, code: every file that includes granrheo.grpc.pb.h (server, worker,
// CLI) compiles these traits, and one specialisation must hold in all of them.
#pragma once

#include <grpcpp/impl/codegen/proto_utils.h>

#include <utility>

#include "granrheo.pb.h"

namespace granrheo::common {

namespace internal {
// The type of the last streamed message whose bytes did not parse on this thread (a sync
// stream's Read() parses on the thread that calls it), or nullptr.
inline thread_local const char* unparsed_request = nullptr;
}  // namespace internal

// The full name of the message whose bytes failed to parse on this thread since the last
// call, or nullptr; clears the note. A stream handler calls it before Read() and again when
// Read() returns false, to tell bad bytes from the end of the stream.
inline const char* take_unparsed_request() {
  return std::exchange(internal::unparsed_request, nullptr);
}

template <class Message>
class StreamedRequestTraits {
 public:
  static grpc::Status Serialize(const grpc::protobuf::MessageLite& message,
                                grpc::ByteBuffer* buffer, bool* own_buffer) {
    return grpc::GenericSerialize<grpc::ProtoBufferWriter, Message>(message, buffer, own_buffer);
  }
  static grpc::Status Deserialize(grpc::ByteBuffer* buffer, grpc::protobuf::MessageLite* message) {
    grpc::Status status =
        grpc::GenericDeserialize<grpc::ProtoBufferReader, Message>(buffer, message);
    if (!status.ok()) internal::unparsed_request = Message::descriptor()->full_name().c_str();
    return status;
  }
};

}  // namespace granrheo::common

namespace grpc {
template <>
class SerializationTraits<::granrheo::v1::JobReport, void>
    : public ::granrheo::common::StreamedRequestTraits<::granrheo::v1::JobReport> {};
}  // namespace grpc
