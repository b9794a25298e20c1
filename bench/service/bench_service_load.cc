// bench_service_load: one in-process granrheo-server on loopback, dozens of simulated workers
// (threads, each with its own channel) streaming cycle reports for hundreds of jobs at once,
// and clients calling Submit and GetSweep meanwhile. Prints throughput and p50/p99 latency
// of submit, status, lease and report calls, then counts the rows in the SQLite file to check
// that no acknowledged row was lost. Bounded in jobs and in time.
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <thread>
#include <vector>

#include "bench/service/service_bench.h"
#include "granrheo.grpc.pb.h"
#include "granrheo/contract/job_params.h"
#include "server/server.h"

namespace {

using granrheo::bench::Clock;
using granrheo::bench::context_with;
using granrheo::bench::count_rows;
using granrheo::bench::Latencies;
using granrheo::bench::own_channel;
using granrheo::bench::sweep_spec;
constexpr const char* kClientToken = "bench-client-token";
constexpr const char* kWorkerToken = "bench-worker-token";

struct Settings {
  int workers = 48;
  int mu_values = 12;
  int gamma0_values = 4;
  int samples = 10;
  int cycles = 20;
  int checkpoint_every = 5;
  int checkpoint_bytes = 4096;
  int clients = 4;
  int submits_per_client = 25;
  double max_seconds = 300;
  std::string db_path;
};

struct Totals {
  std::atomic<int64_t> cycles_acked{0};
  std::atomic<int64_t> jobs_done{0};
  std::atomic<int64_t> jobs_submitted{0};
  std::atomic<int64_t> refused{0};
  std::atomic<bool> clients_done{false};
  std::atomic<bool> give_up{false};
};

bool all_done(const Totals& totals) {
  return totals.clients_done && totals.jobs_done >= totals.jobs_submitted;
}

void run_worker(int port, int index, const Settings& settings, Totals& totals,
                Latencies& lease_latency, Latencies& report_latency) {
  auto stub = granrheo::v1::WorkerService::NewStub(own_channel(port, index));
  const std::string checkpoint_state(static_cast<size_t>(settings.checkpoint_bytes), 'c');
  const std::string worker_id = "bench-worker-" + std::to_string(index);
  while (!totals.give_up && !all_done(totals)) {
    granrheo::v1::LeaseRequest request;
    request.set_worker_id(worker_id);
    request.set_slots(1);
    request.set_job_params_revision(granrheo::contract::kJobParamsRevision);
    granrheo::v1::LeaseResponse lease;
    const auto begun = Clock::now();
    const grpc::Status leased = stub->Lease(context_with(kWorkerToken).get(), request, &lease);
    lease_latency.add(Clock::now() - begun);
    if (!leased.ok()) {
      ++totals.refused;
      continue;
    }
    if (!lease.has_job()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      continue;
    }
    auto context = context_with(kWorkerToken);
    auto stream = stub->Report(context.get());
    uint64_t sequence = 0;
    auto send = [&](granrheo::v1::JobReport& report) {
      report.set_job_id(lease.job_id());
      report.set_lease_id(lease.lease_id());
      report.set_sequence(++sequence);
      granrheo::v1::ReportAck ack;
      const auto sent = Clock::now();
      const bool ok = stream->Write(report) && stream->Read(&ack);
      report_latency.add(Clock::now() - sent);
      return ok && ack.sequence() == sequence;
    };
    bool open = true;
    for (int cycle = 1; open && cycle <= settings.cycles; ++cycle) {
      granrheo::v1::JobReport report;
      auto* row = report.mutable_cycle();
      row->set_cycle(cycle);
      row->set_storage_modulus(0.1 * cycle);
      row->set_loss_modulus(0.01 * cycle);
      row->set_steps(125'664);
      open = send(report);
      if (open) ++totals.cycles_acked;
      if (open && cycle % settings.checkpoint_every == 0) {
        granrheo::v1::CheckpointState state;
        state.set_params_hash(lease.params_hash());
        state.set_cycles_done(cycle);
        state.set_engine_state(checkpoint_state);
        granrheo::v1::JobReport checkpoint;
        checkpoint.mutable_checkpoint()->set_cycles_done(cycle);
        checkpoint.mutable_checkpoint()->set_state(state.SerializeAsString());
        open = send(checkpoint);
      }
    }
    if (open) {
      // The summary the rows give (the server checks it): the last row's values, their steps.
      granrheo::v1::JobReport finished;
      finished.mutable_finished()->set_storage_modulus(0.1 * settings.cycles);
      finished.mutable_finished()->set_loss_modulus(0.01 * settings.cycles);
      finished.mutable_finished()->set_steps(int64_t{125'664} * settings.cycles);
      open = send(finished);
    }
    stream->WritesDone();
    if (open && stream->Finish().ok()) {
      ++totals.jobs_done;
    } else {
      ++totals.refused;
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  Settings settings;
  CLI::App app{"bench_service_load: simulated workers and clients against one server"};
  app.add_option("--workers", settings.workers, "simulated worker threads")->capture_default_str();
  app.add_option("--mu", settings.mu_values, "mu values of the main sweep")->capture_default_str();
  app.add_option("--gamma0", settings.gamma0_values, "gamma0 values of the main sweep")
      ->capture_default_str();
  app.add_option("--samples", settings.samples, "samples of the main sweep")->capture_default_str();
  app.add_option("--cycles", settings.cycles, "cycles reported per job")->capture_default_str();
  app.add_option("--clients", settings.clients, "client threads (Submit + GetSweep)")
      ->capture_default_str();
  app.add_option("--submits", settings.submits_per_client, "2-job sweeps each client submits")
      ->capture_default_str();
  app.add_option("--max-seconds", settings.max_seconds, "give up after this long")
      ->capture_default_str();
  app.add_option("--db", settings.db_path, "SQLite file (default: a fresh one under /tmp)");
  CLI11_PARSE(app, argc, argv);
  if (settings.db_path.empty()) {
    settings.db_path = (std::filesystem::temp_directory_path() /
                        ("granrheo-bench-" + std::to_string(getpid()) + ".db"))
                           .string();
  }
  std::filesystem::remove(settings.db_path);

  granrheo::server::ServerOptions options;
  options.db_path = settings.db_path;
  options.client_token = kClientToken;
  options.worker_token = kWorkerToken;
  options.lease_seconds = 120;
  granrheo::server::Server server(options);
  server.start();
  const int port = server.port();

  Totals totals;
  Latencies submit_latency, status_latency, lease_latency, report_latency;
  auto clients_stub = granrheo::v1::SweepService::NewStub(own_channel(port, -1));
  granrheo::v1::SubmitRequest main_request;
  *main_request.mutable_spec() = sweep_spec("load", settings.mu_values, settings.gamma0_values,
                                            settings.samples, settings.cycles, 1);
  granrheo::v1::SubmitResponse main_sweep;
  const auto started = Clock::now();
  if (!clients_stub->Submit(context_with(kClientToken).get(), main_request, &main_sweep).ok()) {
    std::fprintf(stderr, "the main sweep was refused\n");
    return 1;
  }
  submit_latency.add(Clock::now() - started);
  totals.jobs_submitted = main_sweep.jobs();

  std::vector<std::thread> threads;
  for (int i = 0; i < settings.workers; ++i) {
    threads.emplace_back(run_worker, port, i, std::cref(settings), std::ref(totals),
                         std::ref(lease_latency), std::ref(report_latency));
  }
  std::atomic<int> clients_running{settings.clients};
  for (int c = 0; c < settings.clients; ++c) {
    threads.emplace_back([&, c] {
      auto stub = granrheo::v1::SweepService::NewStub(own_channel(port, 100'000 + c));
      int submitted = 0;
      while (!totals.give_up && !(all_done(totals))) {
        if (submitted < settings.submits_per_client) {
          granrheo::v1::SubmitRequest request;
          // Seeds of their own, so these are new jobs, not shared ones.
          *request.mutable_spec() =
              sweep_spec("load", 1, 2, 1, settings.cycles, 1'000'000 + 1000 * c + submitted);
          granrheo::v1::SubmitResponse response;
          const auto begun = Clock::now();
          // Counted before the call returns, so workers never see "all done" too early.
          totals.jobs_submitted += 2;
          if (stub->Submit(context_with(kClientToken).get(), request, &response).ok()) {
            submit_latency.add(Clock::now() - begun);
          } else {
            totals.jobs_submitted -= 2;
            ++totals.refused;
          }
          if (++submitted == settings.submits_per_client && --clients_running == 0) {
            totals.clients_done = true;
          }
        }
        granrheo::v1::GetSweepRequest request;
        request.set_sweep_id(main_sweep.sweep_id());
        granrheo::v1::SweepStatus status;
        const auto begun = Clock::now();
        if (stub->GetSweep(context_with(kClientToken).get(), request, &status).ok()) {
          status_latency.add(Clock::now() - begun);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    });
  }
  if (settings.clients == 0) totals.clients_done = true;
  while (!all_done(totals)) {
    if (Clock::now() - started > std::chrono::duration<double>(settings.max_seconds)) {
      totals.give_up = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  for (auto& thread : threads) thread.join();
  const double wall = std::chrono::duration<double>(Clock::now() - started).count();
  server.shutdown();

  const int64_t cycle_rows = count_rows(settings.db_path, "cycles");
  const int64_t result_rows = count_rows(settings.db_path, "results");
  std::printf(
      "bench_service_load: %d workers, %d clients, %lld jobs x %d cycles, %.2f s on %u cores\n",
      settings.workers, settings.clients, static_cast<long long>(totals.jobs_submitted.load()),
      settings.cycles, wall, std::thread::hardware_concurrency());
  submit_latency.print("submit", wall);
  status_latency.print("status", wall);
  lease_latency.print("lease", wall);
  report_latency.print("report", wall);
  std::printf(
      "cycle rows acknowledged %lld, in SQLite %lld; jobs done %lld, result rows %lld; "
      "refused calls %lld\n",
      static_cast<long long>(totals.cycles_acked.load()), static_cast<long long>(cycle_rows),
      static_cast<long long>(totals.jobs_done.load()), static_cast<long long>(result_rows),
      static_cast<long long>(totals.refused.load()));
  const bool lossless = !totals.give_up && cycle_rows == totals.cycles_acked &&
                        result_rows == totals.jobs_done && totals.refused == 0;
  std::printf("%s\n", lossless ? "no row lost" : "FAILED: rows lost, calls refused or time out");
  std::filesystem::remove(settings.db_path);
  std::filesystem::remove(settings.db_path + "-wal");
  std::filesystem::remove(settings.db_path + "-shm");
  return lossless ? 0 : 1;
}
