#include "client/service_client.h"

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "client/commands.h"
#include "proto/message_limits.h"

namespace granrheo::client {
namespace {

constexpr auto kUnaryCallTimeout = std::chrono::seconds(30);
constexpr const char* kDefaultServer = "127.0.0.1:50051";
// Results of a big sweep and per-cycle series are larger than gRPC's 4 MiB default.

std::string trim(const std::string& text) {
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return {};
  const auto last = text.find_last_not_of(" \t\r\n");
  return text.substr(first, last - first + 1);
}

std::string read_whole_file(const std::string& path, const std::string& flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw CommandError(kExitUsage, flag + ": cannot read " + path);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace

std::string read_token_file(const std::string& path, const std::string& flag) {
  const std::string token = trim(read_whole_file(path, flag));
  if (token.empty()) throw CommandError(kExitUsage, flag + ": " + path + " is empty");
  return token;
}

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
  if (!flags.token_file.empty()) {
    token_ = read_token_file(flags.token_file, "--token-file");
  } else if (const char* from_environment = std::getenv("GRANRHEO_TOKEN")) {
    token_ = trim(from_environment);
  }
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
