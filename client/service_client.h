// How the service subcommands reach a server: the connection flags every one of them takes,
// the channel and bearer token, the in-process server of --db and `granrheo local`, and the
// one mapping from a failed call to an exit code (commands.h).
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "granrheo.grpc.pb.h"

namespace CLI {
class App;
}
namespace granrheo::server {
class Server;
}

namespace granrheo::client {

// A granrheo server inside this process on 127.0.0.1 with an ephemeral port and fresh random
// tokens, serving one SQLite file (client/embedded.cc). Shut down by the destructor.
class EmbeddedServer {
 public:
  // Throws CommandError(kExitServer) with the server's reason when it cannot start.
  explicit EmbeddedServer(const std::string& db_path);
  ~EmbeddedServer();
  EmbeddedServer(const EmbeddedServer&) = delete;
  EmbeddedServer& operator=(const EmbeddedServer&) = delete;

  std::string address() const;
  const std::string& client_token() const { return client_token_; }
  const std::string& worker_token() const { return worker_token_; }

 private:
  std::string client_token_, worker_token_;
  std::unique_ptr<server::Server> server_;
};

// Empty when `address` is host:port with a port in [1, 65535] (or a gRPC target with a scheme,
// unix:PATH or dns:///host:port), else why not, naming the address and the form it needs.
std::string server_address_problem(const std::string& address);

struct ConnectionFlags {
  std::string server;      // host:port; default GRANRHEO_SERVER, else 127.0.0.1:50051
  std::string token_file;  // a path; default: the token itself from GRANRHEO_TOKEN
  std::string tls_ca;      // PEM of the server's CA; empty: plaintext
  std::string db;          // non-empty: serve this SQLite file in-process instead of --server

  // Registers --server, --token-file, --tls-ca and --db on `command`.
  void add_to(CLI::App* command);
};

// A channel to the server the flags name (or to an in-process one on --db), with the client
// token attached to every call.
class ServiceConnection {
 public:
  // Throws CommandError(kExitUsage) when no token is given or a file cannot be read.
  explicit ServiceConnection(const ConnectionFlags& flags);
  // Connects to an already running server (the embedded one-machine mode).
  ServiceConnection(const std::string& address, const std::string& client_token);
  ~ServiceConnection();

  v1::SweepService::Stub& stub() { return *stub_; }
  // A context carrying the token, for a unary call with a deadline.
  std::unique_ptr<grpc::ClientContext> unary_context() const;
  // A context carrying the token and no deadline, for the Watch stream.
  std::unique_ptr<grpc::ClientContext> stream_context() const;

 private:
  void connect(const std::string& address, const std::string& tls_ca);

  std::unique_ptr<EmbeddedServer> embedded_;
  std::string token_;
  std::unique_ptr<v1::SweepService::Stub> stub_;
};

// Throws CommandError for a failed call: INVALID_ARGUMENT -> kExitUsage, UNAVAILABLE or
// DEADLINE_EXCEEDED -> kExitUnavailable, anything else -> kExitServer. `what` names the call.
// For a server named by --server or GRANRHEO_SERVER, the message says the likely fix: a server
// not running (connection refused), a TLS mismatch either way, a token refused (naming the
// file or variable it came from).
[[noreturn]] void throw_rpc_error(const grpc::Status& status, const std::string& what);
// Calls throw_rpc_error unless `status` is OK.
void check_rpc(const grpc::Status& status, const std::string& what);

}  // namespace granrheo::client
