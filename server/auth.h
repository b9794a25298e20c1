// Bearer-token authentication with two roles (SERVICE.md "Security"): every SweepService and
// WorkerService method calls Authenticator::check first. Health and reflection stay open.
#pragma once

#include <grpcpp/grpcpp.h>

#include <array>
#include <string>

namespace granrheo::server {

enum class Role { kClient, kWorker };

class Authenticator {
 public:
  // Throws std::invalid_argument when a token is empty, holds a byte gRPC metadata cannot
  // carry (common::token_problem), or both roles share one token (then a client could act as
  // a worker).
  Authenticator(const std::string& client_token, const std::string& worker_token);

  // OK when the call's `authorization: Bearer <token>` metadata holds `needed`'s token;
  // UNAUTHENTICATED when it is missing or matches no role; PERMISSION_DENIED when it is the
  // other role's. Tokens are compared in constant time and never appear in a message.
  grpc::Status check(const grpc::ServerContext& context, Role needed) const;

 private:
  using Digest = std::array<unsigned char, 32>;
  static Digest digest(std::string_view token);
  Digest client_digest_;
  Digest worker_digest_;
};

}  // namespace granrheo::server
