// INVALID_ARGUMENT, not INTERNAL, for a call whose request bytes are not its message.
//
// The sync server parses a unary or server-streaming call's request before any handler runs
// (grpc::GenericDeserialize in grpcpp/impl/codegen/proto_utils.h) and answers a failure with
// INTERNAL, which tells the caller the server broke where the caller sent bad bytes. A unary
// handler parses through SerializationTraits<MessageLite>, shared with every other protobuf
// service in the process, so that parser cannot be replaced for our messages alone; a server
// interceptor sees the failure instead (the parsed request is null after POST_RECV_MESSAGE)
// and rewrites the status the call then sends. Messages on the Report stream are parsed by
// common/grpc/request_parsing.h.
#pragma once

#include <grpcpp/support/server_interceptor.h>

#include <memory>

namespace granrheo::server {

// For ServerBuilder::experimental().SetInterceptorCreators.
std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>
unparsed_request_interceptor_factory();

}  // namespace granrheo::server
