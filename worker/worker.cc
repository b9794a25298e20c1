#include "worker/worker.h"

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <limits>
#include <list>
#include <map>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <stdexcept>
#include <thread>
#include <utility>
#include <vector>

#include "common/grpc/connection.h"
#include "common/message_limits.h"
#include "granrheo.grpc.pb.h"
#include "granrheo/contract/job_params.h"
#include "granrheo/contract/limits.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"
#include "granrheo/engine/simulation.h"
#include "worker/job_report.h"
#include "worker/packing_cache.h"

namespace granrheo::worker {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

constexpr auto kLeaseCallTimeout = std::chrono::seconds(20);
// While stopping, a job gives its final checkpoint and release this long to get through.
constexpr auto kStopGrace = std::chrono::seconds(20);

int64_t now_unix_ms() {
  return std::chrono::duration_cast<milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Raised from the preparation's progress callback to abandon a preparation whose lease is gone
// or whose worker is stopping (there is no engine state to checkpoint yet).
struct PreparationAbandoned {};

// A stop flag that sleeps can wait on, so that stop() ends every backoff at once.
class StopSignal {
 public:
  void set() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!stopped_) stopped_at_ = Clock::now();
    stopped_ = true;
    changed_.notify_all();
  }
  bool stopped() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stopped_;
  }
  // True when the stop came more than `grace` ago.
  bool stopped_longer_than(Clock::duration grace) const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stopped_ && Clock::now() - stopped_at_ > grace;
  }
  // Sleeps for `duration` or until set(); returns stopped().
  bool wait_for(Clock::duration duration) {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait_for(lock, duration, [this] { return stopped_; });
    return stopped_;
  }

 private:
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  bool stopped_ = false;
  Clock::time_point stopped_at_;
};

// Waits up to `wait` for the channel to (re)connect, returning early once it has (the channel
// is asked to connect now rather than at the end of its own reconnect backoff) or, when
// `stop` is given, once the worker is told to stop.
void wait_for_server(grpc::Channel* channel, milliseconds wait, const StopSignal* stop) {
  const auto deadline = std::chrono::system_clock::now() + wait;
  while (std::chrono::system_clock::now() < deadline) {
    if (stop && stop->stopped()) return;
    const auto slice = std::min(deadline, std::chrono::system_clock::now() + milliseconds(250));
    if (channel->WaitForConnected(slice)) return;
  }
}

// Exponential backoff for reconnects: doubles from `initial` up to `cap`, each wait jittered by
// +-25% so that many workers do not hammer a restarting server in step. The jitter comes from
// std::random_device: it affects only timing, never results.
class Backoff {
 public:
  Backoff(milliseconds initial, milliseconds cap) : initial_(initial), cap_(cap), next_(initial) {}
  milliseconds next() {
    std::uniform_real_distribution<double> jitter(0.75, 1.25);
    const milliseconds wait(static_cast<int64_t>(next_.count() * jitter(random_)));
    next_ = std::min(cap_, next_ * 2);
    return wait;
  }
  void reset() { next_ = initial_; }

 private:
  milliseconds initial_, cap_, next_;
  std::mt19937 random_{std::random_device{}()};
};

// One job's Report stream. Every report is written, then its ack awaited, so at most one report
// is unacknowledged at a time; when the stream breaks for any reason but a lost lease the
// reporter reconnects with backoff and resends it (cycle rows and checkpoints are idempotent
// on the server). Sequence numbers count from 1 on each new stream.
class JobReporter {
 public:
  enum class Outcome {
    kAcked,      // stored and committed by the server
    kCancelled,  // stored, and the job was cancelled: stop working on it
    kLeaseLost,  // the server refused it: this worker no longer holds the lease
    kRefused,    // the server refused its content (refusal() says why): the job cannot go on
    kGaveUp,     // could not get it through (stopping, or refused for good)
  };

  JobReporter(grpc::Channel* channel, v1::WorkerService::Stub* stub, const std::string* token,
              StopSignal* stop, const v1::LeaseResponse& lease)
      : channel_(channel),
        stub_(stub),
        token_(token),
        stop_(stop),
        job_id_(lease.job_id()),
        lease_id_(lease.lease_id()),
        lease_expiry_unix_ms_(lease.lease_expiry_unix_ms()),
        last_sent_(Clock::now()) {}
  ~JobReporter() { close(); }
  JobReporter(const JobReporter&) = delete;
  JobReporter& operator=(const JobReporter&) = delete;

  Outcome send(v1::JobReport report) {
    report.set_job_id(job_id_);
    report.set_lease_id(lease_id_);
    std::optional<Backoff> backoff;  // made on the first failure: most reports get through
    while (true) {
      if (!stream_) open();
      report.set_sequence(++sequence_);
      v1::ReportAck ack;
      if (stream_->Write(report) && stream_->Read(&ack)) {
        last_sent_ = Clock::now();
        if (ack.sequence() != report.sequence()) {
          spdlog::warn("job {}: ack for report {} while waiting for {}", job_id_, ack.sequence(),
                       report.sequence());
        }
        lease_expiry_unix_ms_ = ack.lease_expiry_unix_ms();
        return ack.cancelled() ? Outcome::kCancelled : Outcome::kAcked;
      }
      const grpc::Status status = finish();
      switch (status.error_code()) {
        case grpc::StatusCode::FAILED_PRECONDITION:
        case grpc::StatusCode::NOT_FOUND:
          spdlog::warn("job {}: lease lost ({}); abandoning it", job_id_, status.error_message());
          return Outcome::kLeaseLost;
        case grpc::StatusCode::INVALID_ARGUMENT:
          spdlog::error("job {}: report refused: {}", job_id_, status.error_message());
          refusal_ = status.error_message();
          return Outcome::kRefused;
        case grpc::StatusCode::UNAUTHENTICATED:
        case grpc::StatusCode::PERMISSION_DENIED:
        case grpc::StatusCode::RESOURCE_EXHAUSTED:
          spdlog::error("job {}: report refused ({}: {}); abandoning it", job_id_,
                        static_cast<int>(status.error_code()), status.error_message());
          return Outcome::kGaveUp;
        default:
          break;
      }
      if (stop_->stopped_longer_than(kStopGrace)) {
        spdlog::warn("job {}: server unreachable while stopping; leaving the lease to expire",
                     job_id_);
        return Outcome::kGaveUp;
      }
      if (!backoff) backoff.emplace(milliseconds(100), milliseconds(5000));
      const milliseconds wait = backoff->next();
      spdlog::warn("job {}: report stream broken ({}); retrying in {} ms", job_id_,
                   status.error_message(), wait.count());
      // Waiting on the channel rather than sleeping resends as soon as the server is back. A
      // stop does not cut this wait short: the final checkpoint still has to get through.
      wait_for_server(channel_, wait, nullptr);
    }
  }

  // The server's reason for the last kRefused.
  const std::string& refusal() const { return refusal_; }

  // Whether a heartbeat is due: a third of the time left on the lease has passed since the
  // last report, so that two heartbeats can be lost before the lease expires.
  bool heartbeat_due() const {
    const int64_t left_ms = lease_expiry_unix_ms_ - now_unix_ms();
    const auto interval =
        std::clamp(milliseconds(left_ms / 3), milliseconds(200), milliseconds(20000));
    return Clock::now() - last_sent_ >= interval;
  }

  void close() {
    if (!stream_) return;
    stream_->WritesDone();
    const grpc::Status status = stream_->Finish();
    if (!status.ok() && status.error_code() != grpc::StatusCode::CANCELLED) {
      spdlog::debug("job {}: stream closed with {}", job_id_, status.error_message());
    }
    stream_.reset();
    context_.reset();
  }

 private:
  void open() {
    context_ = std::make_unique<grpc::ClientContext>();
    common::add_bearer_token(context_.get(), *token_);
    stream_ = stub_->Report(context_.get());
    sequence_ = 0;
  }
  grpc::Status finish() {
    const grpc::Status status = stream_->Finish();
    stream_.reset();
    context_.reset();
    return status;
  }

  grpc::Channel* channel_;
  v1::WorkerService::Stub* stub_;
  const std::string* token_;
  StopSignal* stop_;
  std::string job_id_, lease_id_;
  int64_t lease_expiry_unix_ms_;
  Clock::time_point last_sent_;
  std::unique_ptr<grpc::ClientContext> context_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::JobReport, v1::ReportAck>> stream_;
  uint64_t sequence_ = 0;
  std::string refusal_;
};

v1::JobReport heartbeat_report(int cycles_done, double fraction_done) {
  v1::JobReport report;
  report.mutable_heartbeat()->set_cycles_done(cycles_done);
  report.mutable_heartbeat()->set_fraction_done(fraction_done);
  return report;
}

// The engine's state bound to its job (proto CheckpointState), as a Checkpoint's bytes.
std::string checkpoint_bytes(const v1::LeaseResponse& lease, int cycles_done,
                             std::string engine_state) {
  v1::CheckpointState state;
  state.set_params_hash(lease.params_hash());
  state.set_cycles_done(cycles_done);
  state.set_engine_state(std::move(engine_state));
  return state.SerializeAsString();
}

v1::JobReport checkpoint_report(int cycles_done, std::string state) {
  v1::JobReport report;
  report.mutable_checkpoint()->set_cycles_done(cycles_done);
  report.mutable_checkpoint()->set_state(std::move(state));
  return report;
}

// The engine state of the lease's checkpoint, or why it is not this job's.
std::string engine_state_of(const v1::LeaseResponse& lease, std::string* problem) {
  v1::CheckpointState state;
  if (!state.ParseFromString(lease.checkpoint())) {
    *problem = "not a CheckpointState";
  } else if (state.params_hash() != lease.params_hash() || lease.params_hash().empty()) {
    *problem = "taken from another job";
  } else if (state.cycles_done() != lease.checkpoint_cycle()) {
    *problem = "it holds cycle " + std::to_string(state.cycles_done()) + ", not the lease's " +
               std::to_string(lease.checkpoint_cycle());
  } else {
    return std::move(*state.mutable_engine_state());
  }
  return std::string();
}

v1::JobReport failure_report(const std::string& reason, const std::string& message) {
  v1::JobReport report;
  report.mutable_failed()->set_reason(reason);
  report.mutable_failed()->set_message(message);
  return report;
}

v1::JobReport release_report(const std::string& reason) {
  v1::JobReport report;
  report.mutable_release()->set_reason(reason);
  return report;
}

}  // namespace

struct Worker::Impl {
  explicit Impl(WorkerOptions worker_options) : options(std::move(worker_options)) {
    if (const std::string problem = contract::limits::threads_problem(options.threads);
        !problem.empty()) {
      throw std::invalid_argument("threads: " + problem);
    }
    if (options.jobs <= 0) {
      // Every core busy: as many jobs as the cores hold at `threads` each.
      options.jobs =
          std::max(1, static_cast<int>(std::thread::hardware_concurrency()) / options.threads);
    }
    if (options.checkpoint_every_cycles < 1) {
      throw std::invalid_argument("checkpoint_every_cycles: must be >= 1, got " +
                                  std::to_string(options.checkpoint_every_cycles));
    }
    if (!(options.checkpoint_every_seconds > 0)) {
      throw std::invalid_argument("checkpoint_every_seconds: must be > 0");
    }
    if (options.worker_id.empty()) {
      char host[256] = {};
      gethostname(host, sizeof(host) - 1);
      options.worker_id = std::string(host) + "-" + std::to_string(getpid());
    }
    grpc::ChannelArguments arguments;
    // Notice a dead server (or a dead network) within seconds even between calls, and
    // reconnect soon after it is back.
    arguments.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
    arguments.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
    arguments.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 2000);
    channel = common::make_channel(options.server_address, options.tls_ca_file, arguments);
    stub = v1::WorkerService::NewStub(channel);
  }

  void run() {
    std::vector<std::thread> slots;
    for (int slot = 0; slot < options.jobs; ++slot) slots.emplace_back([this] { lease_loop(); });
    for (std::thread& slot : slots) slot.join();
    std::lock_guard<std::mutex> lock(mutex);
    if (!fatal_error.empty()) throw std::runtime_error(fatal_error);
  }

  void stop() {
    stop_signal.set();
    std::lock_guard<std::mutex> lock(mutex);
    for (engine::Simulation* simulation : running) simulation->request_stop();
  }

  void lease_loop() {
    Backoff unavailable(milliseconds(200), milliseconds(10000));
    Backoff idle(milliseconds(200), milliseconds(2000));
    while (!stop_signal.stopped()) {
      v1::LeaseRequest request;
      request.set_worker_id(options.worker_id);
      request.set_slots(options.jobs);
      request.set_job_params_revision(contract::kJobParamsRevision);
      v1::LeaseResponse lease;
      grpc::ClientContext context;
      common::add_bearer_token(&context, options.token);
      context.set_deadline(std::chrono::system_clock::now() + kLeaseCallTimeout);
      const grpc::Status status = stub->Lease(&context, request, &lease);
      if (!status.ok()) {
        if (status.error_code() == grpc::StatusCode::UNAUTHENTICATED ||
            status.error_code() == grpc::StatusCode::PERMISSION_DENIED) {
          fail_worker("the server refused the worker token: " + status.error_message());
          return;
        }
        // A server of another build: waiting would not help.
        if (status.error_code() == grpc::StatusCode::FAILED_PRECONDITION) {
          fail_worker("the server refused the worker: " + status.error_message());
          return;
        }
        const milliseconds wait = unavailable.next();
        spdlog::warn("lease failed ({}); retrying in {} ms", status.error_message(), wait.count());
        wait_for_server(channel.get(), wait, &stop_signal);
        continue;
      }
      unavailable.reset();
      if (!lease.has_job()) {
        if (options.exit_when_idle) return;
        stop_signal.wait_for(idle.next());
        continue;
      }
      idle.reset();
      spdlog::info("job {}: leased (attempt {}{})", lease.job_id(), lease.attempt(),
                   lease.checkpoint().empty()
                       ? std::string()
                       : ", resuming after cycle " + std::to_string(lease.checkpoint_cycle()));
      run_leased_job(lease);
    }
  }

  void fail_worker(const std::string& reason) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (fatal_error.empty()) fatal_error = reason;
    }
    stop();
  }

  // Restores the lease's checkpoint, or prepares (or reuses) the packing and starts afresh.
  std::unique_ptr<engine::Simulation> start_simulation(const v1::LeaseResponse& lease,
                                                       const contract::Params& params,
                                                       JobReporter& reporter,
                                                       std::atomic<bool>& abandoned) {
    if (!lease.checkpoint().empty()) {
      // A fresh start gives the same bits (a job is determined by its parameters), only later.
      std::string problem;
      const std::string engine_state = engine_state_of(lease, &problem);
      if (problem.empty()) {
        try {
          auto restored = engine::Simulation::restore(engine_state);
          if (restored->params() == params) return restored;
          problem = "its parameters are not this job's";
        } catch (const engine::EngineError& error) {
          problem = error.what();
        }
      }
      spdlog::warn("job {}: checkpoint unusable ({}); starting from the beginning", lease.job_id(),
                   problem);
    }
    // While preparing, or waiting for another slot that prepares the same packing: stop
    // checks and heartbeats.
    auto keep_lease = [&] {
      if (stop_signal.stopped() || abandoned) throw PreparationAbandoned{};
      if (!reporter.heartbeat_due()) return;
      const JobReporter::Outcome outcome = reporter.send(heartbeat_report(0, 0.0));
      if (outcome != JobReporter::Outcome::kAcked) {
        abandoned = true;
        throw PreparationAbandoned{};
      }
    };
    const engine::Packing packing = packings.get(
        packing_key(params),
        [&] {
          return engine::prepare_packing(params,
                                         [&](const engine::PreparationProgress&) { keep_lease(); });
        },
        keep_lease);
    // keep_lease also through the linear response's relaxation, when the job asks for it.
    return std::make_unique<engine::Simulation>(params, packing, keep_lease);
  }

  void run_leased_job(const v1::LeaseResponse& lease) {
    JobReporter reporter(channel.get(), stub.get(), &options.token, &stop_signal, lease);
    std::atomic<bool> abandoned{false};
    const std::string& job_id = lease.job_id();
    auto fail = [&](const std::string& reason, const std::string& message) {
      spdlog::error("job {}: failed ({}): {}", job_id, reason, message);
      reporter.send(failure_report(reason, message));
    };
    // A report the server refused for its content: the job cannot go on, and fails with the
    // server's reason (not, much later, as an expired lease).
    auto fail_if_refused = [&](JobReporter::Outcome outcome) {
      if (outcome == JobReporter::Outcome::kRefused) fail("report_refused", reporter.refusal());
    };

    // The server judged the job with the same contract::validate_job() at submit, so this
    // refuses only what a server of another build let through.
    if (const std::vector<contract::FieldError> errors = contract::validate_job(lease.params());
        !errors.empty()) {
      std::string message;
      for (const contract::FieldError& error : errors) {
        message += (message.empty() ? "" : "; ") + error.to_string();
      }
      fail(engine::to_string(engine::ErrorCode::kInvalidParams), message);
      return;
    }
    const contract::Params params = contract::to_params(lease.params());
    std::unique_ptr<engine::Simulation> simulation;
    try {
      simulation = start_simulation(lease, params, reporter, abandoned);
    } catch (const engine::EngineError& error) {
      fail(engine::to_string(error.code()), error.what());
      return;
    } catch (const PreparationAbandoned&) {
      if (!abandoned) reporter.send(release_report("worker stopping during preparation"));
      return;
    }

    engine::Simulation* sim = simulation.get();
    sim->set_threads(options.threads);  // the same bits for every count
    {
      std::lock_guard<std::mutex> lock(mutex);
      running.insert(sim);
    }
    if (stop_signal.stopped()) sim->request_stop();
    auto abandon_unless_acked = [&](JobReporter::Outcome outcome) {
      if (outcome == JobReporter::Outcome::kAcked) return;
      if (outcome == JobReporter::Outcome::kCancelled) {
        spdlog::info("job {}: cancelled", job_id);
      }
      fail_if_refused(outcome);
      abandoned = true;
      sim->request_stop();
    };
    // A checkpoint goes out right after the cycle row that it follows (the engine has set up
    // the next cycle before on_cycle, so the state saved there resumes bit-identically), and
    // mid-cycle from on_progress once checkpoint_every_seconds have passed without one.
    Clock::time_point last_checkpoint = Clock::now();
    const int total_cycles = sim->params().cycles;
    bool checkpoint_too_large = false;
    auto send_checkpoint = [&] {
      last_checkpoint = Clock::now();
      if (checkpoint_too_large) return;
      std::string state = checkpoint_bytes(lease, sim->cycles_done(), sim->checkpoint());
      if (!common::fits_in_a_message(static_cast<double>(state.size()))) {
        // The server would refuse it (and the refusal would end the job): run on without.
        spdlog::warn(
            "job {}: checkpoint of {} bytes exceeds the {} byte message cap; the job "
            "runs on without checkpoints and restarts from scratch if interrupted",
            job_id, state.size(), common::kMaxMessageBytes);
        checkpoint_too_large = true;
        return;
      }
      abandon_unless_acked(reporter.send(checkpoint_report(sim->cycles_done(), std::move(state))));
    };
    const auto on_cycle = [&](const engine::CycleObservables& cycle) {
      if (abandoned) return;
      v1::JobReport report;
      *report.mutable_cycle() = to_cycle_row(cycle);
      abandon_unless_acked(reporter.send(std::move(report)));
      // No checkpoint after the last cycle, nor after the one that stops the job early: the
      // Finished report replaces it at once.
      if (!abandoned && cycle.cycle < total_cycles && !sim->result().early_stopped &&
          cycle.cycle % options.checkpoint_every_cycles == 0) {
        send_checkpoint();
      }
    };
    const auto checkpoint_interval =
        std::chrono::duration<double>(options.checkpoint_every_seconds);
    const auto on_progress = [&](double fraction) {
      if (abandoned) return;
      if (Clock::now() - last_checkpoint >= checkpoint_interval) {
        send_checkpoint();
      } else if (reporter.heartbeat_due()) {
        abandon_unless_acked(reporter.send(heartbeat_report(sim->cycles_done(), fraction)));
      }
    };

    std::optional<engine::RunStatus> run_status;
    try {
      run_status = sim->run(on_cycle, on_progress);
    } catch (const engine::EngineError& error) {
      if (!abandoned) fail(engine::to_string(error.code()), error.what());
    }
    {
      std::lock_guard<std::mutex> lock(mutex);
      running.erase(sim);
    }
    if (!run_status || abandoned) return;
    if (*run_status == engine::RunStatus::kFinished) {
      v1::JobReport report;
      *report.mutable_finished() = to_job_summary(sim->result());
      const size_t bytes = report.ByteSizeLong();
      if (!common::fits_in_a_message(static_cast<double>(bytes))) {
        fail("summary_too_large",
             "the summary is " + std::to_string(bytes) + " bytes, more than a message may carry (" +
                 std::to_string(common::kMaxMessageBytes - common::kMessageOverheadBytes) +
                 "): ask for fewer trajectory particles or samples");
        return;
      }
      const JobReporter::Outcome outcome = reporter.send(std::move(report));
      if (outcome == JobReporter::Outcome::kAcked) {
        spdlog::info("job {}: done ({} cycles, {:.1f} s)", job_id, sim->cycles_done(),
                     sim->result().wall_seconds);
      }
      fail_if_refused(outcome);
      return;
    }
    // Stopped by stop(): hand the job back with its state, so another worker resumes it.
    spdlog::info("job {}: stopping after {} cycles; uploading a checkpoint", job_id,
                 sim->cycles_done());
    std::string state = checkpoint_too_large
                            ? std::string()
                            : checkpoint_bytes(lease, sim->cycles_done(), sim->checkpoint());
    if (state.empty() || !common::fits_in_a_message(static_cast<double>(state.size()))) {
      // Too large to upload: hand the job back without it (it restarts from scratch).
      reporter.send(release_report("worker stopping"));
    } else {
      const JobReporter::Outcome outcome =
          reporter.send(checkpoint_report(sim->cycles_done(), std::move(state)));
      if (outcome == JobReporter::Outcome::kAcked) {
        reporter.send(release_report("worker stopping"));
      }
      fail_if_refused(outcome);
    }
  }

  WorkerOptions options;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::WorkerService::Stub> stub;
  StopSignal stop_signal;
  PackingCache packings;
  std::mutex mutex;  // guards running and fatal_error
  std::set<engine::Simulation*> running;
  std::string fatal_error;
};

Worker::Worker(WorkerOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {}
Worker::~Worker() = default;
void Worker::run() { impl_->run(); }
void Worker::stop() { impl_->stop(); }

}  // namespace granrheo::worker
