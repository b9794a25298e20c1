#include "client/service_client.h"

#include <grpc/support/log.h>

#include <CLI/CLI.hpp>
#include <charconv>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>

#include "client/commands.h"
#include "common/grpc/connection.h"
#include "common/token_file.h"

namespace granrheo::client {
namespace {

constexpr int kUnaryCallSeconds = 30;
constexpr auto kUnaryCallTimeout = std::chrono::seconds(kUnaryCallSeconds);
constexpr const char* kDefaultServer = "127.0.0.1:50051";

// Where the calls of this process go and which token they carry, for the hints of
// throw_rpc_error: set by the ServiceConnection to a server named by --server or
// GRANRHEO_SERVER (the CLI makes one per command), unset for an in-process server.
struct CallOrigin {
  std::string address;
  bool tls = false;
  std::string token_source;      // "--token-file PATH" or "GRANRHEO_TOKEN"
  bool token_is_a_path = false;  // GRANRHEO_TOKEN's value names an existing file
};
std::optional<CallOrigin> call_origin;

bool contains(const std::string& text, const char* part) {
  return text.find(part) != std::string::npos;
}

// Why a call that failed with UNAVAILABLE or DEADLINE_EXCEEDED failed, and what to do, from
// gRPC's message (which names the cause only in its text).
std::string unreachable_hint(const grpc::Status& status, const CallOrigin& origin) {
  const std::string& message = status.error_message();
  const std::string& address = origin.address;
  if (status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
    return "no answer from " + address + " within " + std::to_string(kUnaryCallSeconds) +
           " s: is the address right, and the server not overloaded?";
  }
  if (contains(message, "Connection refused")) {
    return "nothing listens at " + address + ": is the server running at " + address +
           "? (--server or GRANRHEO_SERVER names it)";
  }
  // OpenSSL's reasons, as gRPC passes them on ("Ssl handshake failed: SSL_ERROR_SSL: ...").
  if (origin.tls && contains(message, "wrong version number")) {
    return address +
           " does not speak TLS: leave --tls-ca out (a server started without "
           "--tls-cert serves plaintext, on loopback only)";
  }
  if (origin.tls && contains(message, "certificate verify failed")) {
    return "the certificate of " + address +
           " is not signed by the CA in --tls-ca, or is not "
           "for this host name: give the CA that signed the server's certificate";
  }
  if (origin.tls && contains(message, "andshake")) {
    return "the TLS handshake with " + address +
           " failed: is it a TLS server, and is --tls-ca "
           "the CA that signed its certificate?";
  }
  if (!origin.tls &&
      (contains(message, "Socket closed") || contains(message, "Connection reset"))) {
    return address +
           " closed the connection: if the server serves TLS (every server "
           "beyond loopback does), give --tls-ca with the CA that signed its certificate";
  }
  return "is the server running at " + address + "?";
}

// What to do about a refused token: where it came from, and the two ways of giving one.
std::string token_hint(const grpc::Status& status, const CallOrigin& origin) {
  std::string hint = "the server at " + origin.address + " refused the token from " +
                     origin.token_source + " (" + status.error_message() + ")";
  if (origin.token_is_a_path) {
    return hint +
           "; GRANRHEO_TOKEN holds the token itself, and its value is the path of a "
           "file: give --token-file with that path instead";
  }
  return hint +
         ": give the client token (the server's --client-token-file), not the worker "
         "token; GRANRHEO_TOKEN holds the token itself, --token-file the path of a file "
         "holding it";
}

// The client token from `token_file` or, when that is empty, GRANRHEO_TOKEN, printing its
// warnings on stderr; empty when neither gives one. Throws CommandError(kExitUsage) naming
// the file or variable when the token is unusable.
std::string load_client_token(const std::string& token_file) {
  common::LoadedToken loaded;
  try {
    loaded = common::load_token(token_file, {"GRANRHEO_TOKEN"});
  } catch (const common::TokenError& error) {
    throw CommandError(kExitUsage,
                       (token_file.empty() ? "" : "--token-file: ") + std::string(error.what()));
  }
  for (const std::string& warning : loaded.warnings) {
    std::fprintf(stderr, "granrheo: warning: %s\n", warning.c_str());
  }
  return loaded.token;
}

}  // namespace

std::string server_address_problem(const std::string& address) {
  // gRPC targets with a scheme (unix:/run/granrheo.sock, dns:///host:port) are gRPC's to check.
  if (address.rfind("unix:", 0) == 0 || contains(address, "://")) return "";
  const size_t colon = address.rfind(':');
  const size_t bracket = address.rfind(']');
  const std::string example = std::string(" (host:port, e.g. ") + kDefaultServer + ")";
  if (colon == std::string::npos || (bracket != std::string::npos && colon < bracket)) {
    return "'" + address + "' has no port" + example;
  }
  if (colon == 0) return "'" + address + "' has no host" + example;
  const std::string port = address.substr(colon + 1);
  int number = 0;
  const auto [end, error] = std::from_chars(port.data(), port.data() + port.size(), number);
  if (port.empty() || error != std::errc() || end != port.data() + port.size() || number < 1 ||
      number > 65535) {
    return "the port of '" + address + "' must be a number in [1, 65535]" + example;
  }
  return "";
}

void ConnectionFlags::add_to(CLI::App* command) {
  command
      ->add_option(
          "--server", server,
          std::string("server host:port (default: GRANRHEO_SERVER, else ") + kDefaultServer + ")")
      ->check(CLI::Validator(server_address_problem, "HOST:PORT"));
  command->add_option("--token-file", token_file,
                      "path of a file holding the client token (default: the environment "
                      "variable GRANRHEO_TOKEN, which holds the token itself, not a path; "
                      "GRANRHEO_TOKEN_FILE is read by deploy/slurm's script alone, for the "
                      "worker token)");
  command->add_option("--tls-ca", tls_ca, "PEM file of the CA that signed the server");
  command->add_option("--db", db,
                      "read this SQLite file directly through an in-process server (no server "
                      "needs to be running)");
}

ServiceConnection::ServiceConnection(const ConnectionFlags& flags) {
  if (!flags.db.empty()) {
    if (!flags.server.empty()) {
      throw CommandError(kExitUsage, "--db and --server exclude each other");
    }
    // Reading a file that is not there would create an empty database: refuse instead.
    if (!std::filesystem::exists(flags.db)) {
      throw CommandError(kExitUsage, "--db: no such file " + flags.db);
    }
    embedded_ = std::make_unique<EmbeddedServer>(flags.db);
    token_ = embedded_->client_token();
    connect(embedded_->address(), "");
    return;
  }
  std::string address = flags.server;
  if (address.empty()) {
    const char* from_environment = std::getenv("GRANRHEO_SERVER");
    address = from_environment ? from_environment : kDefaultServer;
    if (const std::string problem = server_address_problem(address); !problem.empty()) {
      throw CommandError(kExitUsage, "GRANRHEO_SERVER: " + problem);
    }
  }
  token_ = load_client_token(flags.token_file);
  if (token_.empty()) {
    throw CommandError(kExitUsage,
                       "no client token: give --token-file PATH (a file holding it) or set "
                       "GRANRHEO_TOKEN to the token itself");
  }
  CallOrigin origin{address, !flags.tls_ca.empty(), "GRANRHEO_TOKEN", false};
  if (!flags.token_file.empty()) {
    origin.token_source = "--token-file " + flags.token_file;
  } else {
    std::error_code ignored;
    origin.token_is_a_path = std::filesystem::is_regular_file(token_, ignored);
  }
  connect(address, flags.tls_ca);
  call_origin = origin;
}

ServiceConnection::ServiceConnection(const std::string& address, const std::string& client_token)
    : token_(client_token) {
  connect(address, "");
}

ServiceConnection::~ServiceConnection() { call_origin.reset(); }

void ServiceConnection::connect(const std::string& address, const std::string& tls_ca) {
  // gRPC's own log lines ("Handshake failed with fatal error SSL_ERROR_SSL ...") would repeat,
  // raw, what throw_rpc_error explains; GRPC_VERBOSITY in the environment keeps them.
  if (std::getenv("GRPC_VERBOSITY") == nullptr) gpr_set_log_function([](gpr_log_func_args*) {});
  // A watch over a link that goes dead ends with UNAVAILABLE within ~15 s (make_channel's
  // keepalive) instead of waiting for ever.
  try {
    stub_ = v1::SweepService::NewStub(common::make_channel(address, tls_ca));
  } catch (const common::ChannelError& error) {
    throw CommandError(kExitUsage, std::string("--tls-ca: ") + error.what());
  }
}

std::unique_ptr<grpc::ClientContext> ServiceConnection::stream_context() const {
  auto context = std::make_unique<grpc::ClientContext>();
  common::add_bearer_token(context.get(), token_);
  return context;
}

std::unique_ptr<grpc::ClientContext> ServiceConnection::unary_context() const {
  auto context = stream_context();
  context->set_deadline(std::chrono::system_clock::now() + kUnaryCallTimeout);
  return context;
}

void throw_rpc_error(const grpc::Status& status, const std::string& what) {
  const std::string reason = what + ": " + status.error_message();
  switch (status.error_code()) {
    case grpc::StatusCode::INVALID_ARGUMENT:
      throw CommandError(kExitUsage, reason);
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      throw CommandError(kExitUnavailable,
                         what + ": server unreachable: " +
                             (call_origin ? unreachable_hint(status, *call_origin) +
                                                " (gRPC: " + status.error_message() + ")"
                                          : status.error_message()));
    case grpc::StatusCode::UNAUTHENTICATED:
    case grpc::StatusCode::PERMISSION_DENIED:
      throw CommandError(kExitServer,
                         call_origin ? what + ": " + token_hint(status, *call_origin) : reason);
    default:
      throw CommandError(kExitServer, reason);
  }
}

void check_rpc(const grpc::Status& status, const std::string& what) {
  if (!status.ok()) throw_rpc_error(status, what);
}

}  // namespace granrheo::client
