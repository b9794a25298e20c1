// How the worker and the CLI reach granrheo-server: one channel maker (plaintext or TLS, the
// message cap, keepalive) and one way to carry the bearer token, whose metadata key the
// server's check (server/auth.cc) reads from here too. Tests and benchmarks that play a client
// build their own channels and metadata on purpose, so that they check the wire, not this.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <stdexcept>
#include <string>

namespace granrheo::common {

// The metadata key of a call's bearer token: `authorization: Bearer <token>`.
inline constexpr char kAuthorizationMetadata[] = "authorization";

// A channel that cannot be made. The message names the file.
class ChannelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A channel to `address` (host:port or any gRPC target): plaintext when `tls_ca_file` is
// empty, else TLS, the server's certificate checked against the CA certificates of that PEM
// file. Messages are capped at kMaxMessageBytes each way (common/message_limits.h, the
// server's own cap; gRPC's default of 4 MiB is less than a big sweep's results); a keepalive ping
// every 10 s, answered within 5 s, makes a call over a link that went dead fail within ~15 s
// instead of waiting for ever (the server allows such pings, server/server.cc). `arguments` carries
// the caller's other settings. Throws ChannelError naming the file when `tls_ca_file` cannot be
// read.
std::shared_ptr<grpc::Channel> make_channel(const std::string& address,
                                            const std::string& tls_ca_file,
                                            grpc::ChannelArguments arguments = {});

// Adds `token` to the call's metadata as its bearer token.
void add_bearer_token(grpc::ClientContext* context, const std::string& token);

}  // namespace granrheo::common
