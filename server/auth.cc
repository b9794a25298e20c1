#include "server/auth.h"

#include <openssl/crypto.h>
#include <openssl/evp.h>

#include <cctype>
#include <stdexcept>

#include "common/grpc/connection.h"
#include "common/text.h"
#include "common/token_file.h"

namespace granrheo::server {

namespace {

const char* role_name(Role role) { return role == Role::kClient ? "client" : "worker"; }

}  // namespace

Authenticator::Digest Authenticator::digest(std::string_view token) {
  Digest result{};
  unsigned int length = 0;
  if (EVP_Digest(token.data(), token.size(), result.data(), &length, EVP_sha256(), nullptr) != 1) {
    throw std::runtime_error("SHA-256 of a token failed");
  }
  return result;
}

Authenticator::Authenticator(const std::string& client_token, const std::string& worker_token) {
  if (client_token.empty()) throw std::invalid_argument("the client token is empty");
  if (worker_token.empty()) throw std::invalid_argument("the worker token is empty");
  // A token gRPC metadata cannot carry would make every client abort on its first call.
  if (const std::string problem = common::token_problem(client_token); !problem.empty()) {
    throw std::invalid_argument("the client token " + problem);
  }
  if (const std::string problem = common::token_problem(worker_token); !problem.empty()) {
    throw std::invalid_argument("the worker token " + problem);
  }
  if (client_token == worker_token) {
    throw std::invalid_argument("the client and worker tokens must differ (two roles)");
  }
  client_digest_ = digest(client_token);
  worker_digest_ = digest(worker_token);
}

grpc::Status Authenticator::check(const grpc::ServerContext& context, Role needed) const {
  const auto& metadata = context.client_metadata();
  const auto header = metadata.find(common::kAuthorizationMetadata);
  if (header == metadata.end()) {
    return {grpc::StatusCode::UNAUTHENTICATED, "missing 'authorization: Bearer <token>' metadata"};
  }
  const std::string_view value(header->second.data(), header->second.size());
  constexpr std::string_view kScheme = "bearer ";
  bool scheme_ok = value.size() > kScheme.size();
  for (size_t i = 0; scheme_ok && i < kScheme.size(); ++i) {
    scheme_ok = std::tolower(static_cast<unsigned char>(value[i])) == kScheme[i];
  }
  if (!scheme_ok) {
    return {grpc::StatusCode::UNAUTHENTICATED, "authorization metadata is not 'Bearer <token>'"};
  }
  // Comparing fixed-size digests with CRYPTO_memcmp takes the same time whatever the token,
  // so response times leak neither its content nor its length.
  const Digest given = digest(common::trim_whitespace(value.substr(kScheme.size())));
  const bool is_client = CRYPTO_memcmp(given.data(), client_digest_.data(), given.size()) == 0;
  const bool is_worker = CRYPTO_memcmp(given.data(), worker_digest_.data(), given.size()) == 0;
  if (!is_client && !is_worker) {
    return {grpc::StatusCode::UNAUTHENTICATED, "invalid token"};
  }
  const Role role = is_client ? Role::kClient : Role::kWorker;
  if (role != needed) {
    return {grpc::StatusCode::PERMISSION_DENIED, std::string("this call needs the ") +
                                                     role_name(needed) + " role; the token is a " +
                                                     role_name(role) + " token"};
  }
  return grpc::Status::OK;
}

}  // namespace granrheo::server
