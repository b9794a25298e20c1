// Helpers of the server tests that talk gRPC over loopback: an in-process server on an
// ephemeral port, stubs, and contexts carrying a bearer token.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "granrheo.grpc.pb.h"
#include "server/server.h"
#include "tests/server/test_support.h"

namespace granrheo::server::testing {

inline constexpr const char* kClientToken = "client-secret-token-0123456789";
inline constexpr const char* kWorkerToken = "worker-secret-token-9876543210";

inline ServerOptions loopback_options(const ScratchDir& dir) {
  ServerOptions options;
  options.db_path = dir.file("granrheo.db");
  options.listen_address = "127.0.0.1:0";
  options.client_token = kClientToken;
  options.worker_token = kWorkerToken;
  return options;
}

inline std::shared_ptr<grpc::Channel> loopback_channel(int port) {
  return grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                             grpc::InsecureChannelCredentials());
}

// A context with `authorization: Bearer <token>` (none when token is empty) and a deadline.
inline std::unique_ptr<grpc::ClientContext> context_with(const std::string& token) {
  auto context = std::make_unique<grpc::ClientContext>();
  if (!token.empty()) context->AddMetadata("authorization", "Bearer " + token);
  context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  return context;
}

}  // namespace granrheo::server::testing
