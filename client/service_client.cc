#include "client/service_client.h"

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "client/commands.h"
#include "common/token_file.h"
#include "proto/message_limits.h"

namespace granrheo::client {
namespace {

constexpr auto kUnaryCallTimeout = std::chrono::seconds(30);
constexpr const char* kDefaultServer = "127.0.0.1:50051";
// Results of a big sweep and per-cycle series are larger than gRPC's 4 MiB default.

std::string read_whole_file(const std::string& path, const std::string& flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw CommandError(kExitUsage, flag + ": cannot read " + path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// The client token from `token_file` or, when that is empty, GRANRHEO_TOKEN, printing its
// warnings on stderr; empty when neither gives one. Throws CommandError(kExitUsage) naming
// the file or variable when the token is unusable.
std::string load_client_token(const std::string& token_file) {
  common::LoadedToken loaded;
  try {
    if (!token_file.empty()) {
      loaded = common::load_token_file(token_file);
    } else if (const char* from_environment = std::getenv("GRANRHEO_TOKEN")) {
      loaded = common::token_from_environment("GRANRHEO_TOKEN", from_environment);
    }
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

void ConnectionFlags::add_to(CLI::App* command) {
  command->add_option(
      "--server", server,
      std::string("server host:port (default: GRANRHEO_SERVER, else ") + kDefaultServer + ")");
  command->add_option("--token-file", token_file,
                      "file holding the client token (default: GRANRHEO_TOKEN)");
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
  }
  token_ = load_client_token(flags.token_file);
  if (token_.empty()) {
    throw CommandError(kExitUsage, "no client token: give --token-file or set GRANRHEO_TOKEN");
  }
  connect(address, flags.tls_ca);
}

ServiceConnection::ServiceConnection(const std::string& address, const std::string& client_token)
    : token_(client_token) {
  connect(address, "");
}

ServiceConnection::~ServiceConnection() = default;

void ServiceConnection::connect(const std::string& address, const std::string& tls_ca) {
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (tls_ca.empty()) {
    credentials = grpc::InsecureChannelCredentials();
  } else {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = read_whole_file(tls_ca, "--tls-ca");
    credentials = grpc::SslCredentials(ssl);
  }
  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(kMaxMessageBytes);
  // A watch over a link that goes dead ends with UNAVAILABLE within ~15 s instead of waiting
  // for ever (the server allows these pings, server.cc).
  arguments.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 10000);
  arguments.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 5000);
  stub_ = v1::SweepService::NewStub(grpc::CreateCustomChannel(address, credentials, arguments));
}

std::unique_ptr<grpc::ClientContext> ServiceConnection::stream_context() const {
  auto context = std::make_unique<grpc::ClientContext>();
  context->AddMetadata("authorization", "Bearer " + token_);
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
                         what + ": server unreachable (" + status.error_message() + ")");
    default:
      throw CommandError(kExitServer, reason);
  }
}

void check_rpc(const grpc::Status& status, const std::string& what) {
  if (!status.ok()) throw_rpc_error(status, what);
}

}  // namespace granrheo::client
