// granrheo-worker: leases jobs from a granrheo-server and runs them (SERVICE.md "Job life").
// SIGTERM or SIGINT: running jobs checkpoint, hand their leases back, and the worker exits 0.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "common/stop_signals.h"
#include "common/text.h"
#include "common/token_file.h"
#include "common/version.h"
#include "granrheo/contract/limits.h"
#include "worker/worker.h"

int main(int argc, char** argv) {
  CLI::App app{
      "granrheo-worker: leases granrheo jobs from a server, runs them and streams every "
      "finished cycle back"};
  app.set_version_flag("--version", std::string("granrheo-worker ") + granrheo::common::version());
  granrheo::worker::WorkerOptions options;
  if (const char* server = std::getenv("GRANRHEO_SERVER")) options.server_address = server;
  std::string token_file;
  std::string log_level = "info";
  app.add_option("--server", options.server_address,
                 "server address host:port (or GRANRHEO_SERVER)")
      ->capture_default_str();
  app.add_option("--token-file", token_file,
                 "path of a file holding the worker token (default: the token itself from "
                 "the environment variable GRANRHEO_WORKER_TOKEN, else GRANRHEO_TOKEN; "
                 "neither holds a path)");
  app.add_option("--jobs", options.jobs, "jobs run at once (0: the number of cores / --threads)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--threads", options.threads,
                 "threads per job (its results are the same bits for every count); the worker "
                 "uses --jobs times this many cores")
      ->check(CLI::Range(1, granrheo::contract::limits::kMaxThreads))
      ->capture_default_str();
  app.add_option("--tls-ca", options.tls_ca_file, "PEM file of the CA that signed the server");
  app.add_option("--checkpoint-every", options.checkpoint_every_cycles,
                 "upload a checkpoint every this many cycles")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--checkpoint-every-seconds", options.checkpoint_every_seconds,
                 "... and mid-cycle after this much wall time")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--worker-id", options.worker_id, "name in the server's logs (default host-pid)");
  app.add_flag("--exit-when-idle", options.exit_when_idle, "exit once the queue is empty");
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error"}))
      ->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    return app.exit(error) == 0 ? 0 : 2;
  }
  // Logs go to stderr, as the server's do; spdlog's default logger would write to stdout.
  spdlog::set_default_logger(spdlog::stderr_color_mt("granrheo-worker"));
  spdlog::set_level(spdlog::level::from_str(log_level));
  // The id reaches the server's log and its clients' errors: the server takes only safe ids.
  if (const std::string problem = granrheo::common::id_problem(options.worker_id);
      !options.worker_id.empty() && !problem.empty()) {
    std::fprintf(stderr, "granrheo-worker: --worker-id: %s\n", problem.c_str());
    return 2;
  }

  // A missing, unreadable or malformed token is bad usage (exit 2), like a bad flag.
  try {
    granrheo::common::LoadedToken loaded =
        granrheo::common::load_token(token_file, {"GRANRHEO_WORKER_TOKEN", "GRANRHEO_TOKEN"});
    for (const std::string& warning : loaded.warnings) spdlog::warn("{}", warning);
    options.token = std::move(loaded.token);
  } catch (const granrheo::common::TokenError& error) {
    std::fprintf(stderr, "granrheo-worker: %s\n", error.what());
    return 2;
  }
  if (options.token.empty()) {
    std::fprintf(stderr,
                 "granrheo-worker: no worker token: give --token-file or set "
                 "GRANRHEO_WORKER_TOKEN / GRANRHEO_TOKEN\n");
    return 2;
  }
  try {
    // Signals go to one thread that turns them into stop(): the jobs' threads never see them.
    const sigset_t stop_signals = granrheo::common::block_stop_signals();
    granrheo::worker::Worker worker(options);
    granrheo::common::StopWatcher watcher(stop_signals, [&worker](int signal_number) {
      spdlog::info("signal {}: checkpointing running jobs and handing them back", signal_number);
      worker.stop();
    });
    spdlog::info("granrheo-worker {} leasing from {}", granrheo::common::version(),
                 options.server_address);
    worker.run();
  } catch (const std::exception& error) {
    std::fprintf(stderr, "granrheo-worker: %s\n", error.what());
    return 1;
  }
  return 0;
}
