// granrheo-server: flags, tokens from files, then one Server until SIGTERM or SIGINT.
// Exit codes: 0 after a signal, 1 when it cannot serve (database, address, certificates), 2
// for bad usage (a bad flag, an unusable token file).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "common/stop_signals.h"
#include "common/token_file.h"
#include "common/version.h"
#include "server/log.h"
#include "server/server.h"

int main(int argc, char** argv) {
  granrheo::server::ServerOptions options;
  options.listen_address = "127.0.0.1:50051";
  std::string client_token_file, worker_token_file;

  CLI::App app{"granrheo-server: the sweep service's gRPC API, job queue and SQLite store"};
  app.set_version_flag("--version", std::string("granrheo-server ") + granrheo::common::version());
  app.add_option("--db", options.db_path, "SQLite file (created and migrated if needed)")
      ->capture_default_str();
  app.add_option("--listen", options.listen_address,
                 "host:port to listen on; a non-loopback host needs --tls-cert/--tls-key")
      ->capture_default_str();
  app.add_option("--client-token-file", client_token_file,
                 "file holding the client role's bearer token")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--worker-token-file", worker_token_file,
                 "file holding the worker role's bearer token")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--tls-cert", options.tls_cert_file, "PEM certificate chain (enables TLS)")
      ->check(CLI::ExistingFile);
  app.add_option("--tls-key", options.tls_key_file, "PEM private key of --tls-cert")
      ->check(CLI::ExistingFile);
  app.add_option("--lease-seconds", options.lease_seconds,
                 "a lease not renewed by a report within this expires")
      ->capture_default_str()
      ->check(CLI::Range(1, 86400));
  app.add_option("--max-attempts", options.max_attempts,
                 "leases of a job before an expiring one fails for good")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  app.add_option("--max-threads", options.max_threads,
                 "threads serving calls at most (each open stream holds one)")
      ->capture_default_str()
      ->check(CLI::Range(16, 100000));
  app.add_option("--max-watch-streams", options.max_watch_streams,
                 "Watch streams open at once at most (at most --max-threads / 2)")
      ->capture_default_str()
      ->check(CLI::Range(1, 50000));
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    return app.exit(error) == 0 ? 0 : 2;
  }
  try {
    for (auto [path, token] : {std::pair{&client_token_file, &options.client_token},
                               std::pair{&worker_token_file, &options.worker_token}}) {
      granrheo::common::LoadedToken loaded = granrheo::common::load_token_file(*path);
      for (const std::string& warning : loaded.warnings) {
        granrheo::server::server_log().warn("{}", warning);
      }
      *token = std::move(loaded.token);
    }
  } catch (const granrheo::common::TokenError& error) {
    granrheo::server::server_log().error("{}", error.what());
    return 2;
  }

  // Before the server starts its threads, which inherit the mask: the signals are taken
  // below, and shutdown runs on this thread.
  const sigset_t signals = granrheo::common::block_stop_signals();

  try {
    granrheo::server::Server server(options);
    server.start();
    // Scripts and tests read the bound port (useful with --listen 127.0.0.1:0) from here.
    std::printf("listening on port %d\n", server.port());
    std::fflush(stdout);
    const int signal_number = granrheo::common::wait_for_stop_signal(signals);
    granrheo::server::server_log().info("received signal {}", signal_number);
    server.shutdown();
  } catch (const std::exception& error) {
    granrheo::server::server_log().error("{}", error.what());
    return 1;
  }
  return 0;
}
