// The embedded one-machine mode (SERVICE.md "Running it"): a server, workers for the local cores
// and a SQLite file in the working folder, all in this process. `granrheo local` wires them
// together; --db on the other subcommands reuses the in-process server alone. The only place
// where the CLI, the server and the worker meet (STYLE.md).
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <memory>
#include <thread>

#include "client/commands.h"
#include "client/service_client.h"
#include "client/service_commands.h"
#include "client/service_sweep.h"
#include "common/random_id.h"
#include "common/stop_signals.h"
#include "granrheo/contract/limits.h"
#include "server/server.h"
#include "worker/worker.h"

namespace granrheo::client {

EmbeddedServer::EmbeddedServer(const std::string& db_path)
    // 256 random bits each: the in-process server's tokens live only as long as this process.
    : client_token_(common::random_hex(32)), worker_token_(common::random_hex(32)) {
  // The in-process server's (and workers') routine logs would tear the progress bar and the
  // table apart; warnings and errors still show, on stderr (spdlog's default logger, which the
  // workers use, would write them into the table on stdout).
  if (!spdlog::get("granrheo")) spdlog::set_default_logger(spdlog::stderr_color_mt("granrheo"));
  spdlog::set_level(spdlog::level::warn);
  server::ServerOptions options;
  options.db_path = db_path;
  options.listen_address = "127.0.0.1:0";
  options.client_token = client_token_;
  options.worker_token = worker_token_;
  server_ = std::make_unique<server::Server>(options);
  try {
    server_->start();
  } catch (const std::exception& error) {
    throw CommandError(kExitServer, std::string("cannot serve ") + db_path + ": " + error.what());
  }
}

EmbeddedServer::~EmbeddedServer() {
  server_->shutdown();
  server_->wait();
}

std::string EmbeddedServer::address() const {
  return "127.0.0.1:" + std::to_string(server_->port());
}

void add_local_command(CLI::App& app) {
  auto sweep = std::make_shared<SweepFlags>();
  auto db_path = std::make_shared<std::string>("granrheo.db");
  auto workers = std::make_shared<int>(0);
  auto threads = std::make_shared<int>(1);
  auto format = std::make_shared<OutputFormat>(OutputFormat::kTable);
  CLI::App* command = app.add_subcommand(
      "local",
      "run a sweep on this machine alone: an in-process server on a SQLite file, workers for "
      "the local cores, a progress bar, then the G', G'', A table");
  sweep->add_to(command);
  command->add_option("--db", *db_path, "SQLite file (kept for status / results --db)")
      ->capture_default_str();
  command
      ->add_option("--workers", *workers, "jobs run at once (0: the number of cores / --threads)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  command
      ->add_option("--threads", *threads,
                   "threads per job (the results are the same bits for every count)")
      ->check(CLI::Range(1, contract::limits::kMaxThreads))
      ->capture_default_str();
  add_format_option(command, format.get());
  command->callback([=] {
    const v1::SweepSpec spec = sweep->to_spec();
    const sigset_t interrupt_signals = common::block_stop_signals();
    EmbeddedServer server(*db_path);
    worker::WorkerOptions worker_options;
    worker_options.server_address = server.address();
    worker_options.token = server.worker_token();
    worker_options.jobs = *workers;
    worker_options.threads = *threads;
    worker::Worker worker_pool(worker_options);
    ServiceConnection connection(server.address(), server.client_token());
    const auto watch_context = connection.stream_context();
    int exit_code = kExitOk;
    std::string sweep_id;
    {
      // Ctrl-C: the workers checkpoint and hand their jobs back to the queue in the file, so
      // a later run resumes them.
      common::StopWatcher interrupts(interrupt_signals, [&worker_pool, &watch_context](int) {
        std::fprintf(stderr, "\ninterrupted: checkpointing running jobs into the database\n");
        worker_pool.stop();
        watch_context->TryCancel();
      });
      // A worker that cannot go on (its token refused) ends the watch rather than the process.
      std::string worker_error;
      std::thread workers_thread([&] {
        try {
          worker_pool.run();
        } catch (const std::exception& error) {
          worker_error = error.what();
          watch_context->TryCancel();
        }
      });
      try {
        v1::SubmitRequest request;
        *request.mutable_spec() = spec;
        v1::SubmitResponse response;
        check_rpc(connection.stub().Submit(connection.unary_context().get(), request, &response),
                  "submit");
        sweep_id = response.sweep_id();
        std::fprintf(stderr, "sweep %s: %d jobs on %s\n", sweep_id.c_str(), response.jobs(),
                     db_path->c_str());
        exit_code = watch_sweep(connection, watch_context.get(), sweep_id);
      } catch (const CommandError&) {
        worker_pool.stop();
        workers_thread.join();
        if (!worker_error.empty()) throw CommandError(kExitFailed, "workers: " + worker_error);
        if (!interrupts.stopped()) throw;
        throw CommandError(kExitFailed, "interrupted; sweep " + sweep_id + " stays in " + *db_path +
                                            " and resumes when run again");
      }
      worker_pool.stop();
      workers_thread.join();
    }
    v1::ResultsRequest request;
    request.set_sweep_id(sweep_id);
    v1::ResultsResponse results;
    check_rpc(connection.stub().Results(connection.unary_context().get(), request, &results),
              "results " + sweep_id);
    write_table(results_table(results, *format == OutputFormat::kTable), *format);
    if (exit_code != kExitOk) {
      throw CommandError(exit_code, "sweep " + sweep_id + " ended with failed or cancelled jobs");
    }
  });
}

}  // namespace granrheo::client
