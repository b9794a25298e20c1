// The worker's lease loop against a scripted in-process WorkerService: what it streams, how it
// reacts to a lost lease, a cancel, a broken stream, a stop, a bad job and an absent server.
// The real server and real processes are exercised by tests/e2e.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>

#include "granrheo.grpc.pb.h"
#include "granrheo/contract/job_params.h"
#include "granrheo/engine/simulation.h"
#include "worker/job_report.h"
#include "worker/worker.h"

namespace granrheo::worker {
namespace {

constexpr const char* kWorkerToken = "worker-token-for-tests";

// A small job that runs in well under a second: 64 disks, 1257 steps per cycle.
v1::JobParams small_job(int cycles, uint64_t seed = 1) {
  v1::JobParams job;
  v1::Protocol& protocol = *job.mutable_protocol();
  protocol.set_n_particles(64);
  protocol.set_phi(0.87);
  protocol.set_omega(0.1);
  protocol.set_dt(0.05);
  protocol.set_cycles(cycles);
  job.set_mu(0.5);
  job.set_gamma0(0.01);
  job.set_seed(seed);
  return job;
}

v1::LeaseResponse lease_of(const std::string& job_id, const v1::JobParams& params) {
  v1::LeaseResponse lease;
  lease.set_has_job(true);
  lease.set_job_id(job_id);
  lease.set_lease_id("lease-" + job_id);
  *lease.mutable_params() = params;
  lease.set_params_hash("hash-of-" + job_id);
  lease.set_attempt(1);
  return lease;
}

// The engine state inside a checkpoint the worker sent, after checking that it is bound to
// the lease's job.
std::string engine_state_in(const v1::Checkpoint& checkpoint, const std::string& job_id) {
  v1::CheckpointState state;
  EXPECT_TRUE(state.ParseFromString(checkpoint.state()));
  EXPECT_EQ(state.params_hash(), "hash-of-" + job_id);
  EXPECT_EQ(state.cycles_done(), checkpoint.cycles_done());
  return state.engine_state();
}

struct StoredReport {
  v1::JobReport report;
  int stream = 0;  // which Report stream (1-based) carried it
};

// Decides what the fake server does with one report: OK stores and acks it; any other status
// ends the stream with that status without storing it.
using ReportPolicy = std::function<grpc::Status(const v1::JobReport&)>;

class FakeWorkerService final : public v1::WorkerService::Service {
 public:
  void enqueue(v1::LeaseResponse lease) {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(lease));
  }
  void set_policy(ReportPolicy policy) {
    std::lock_guard<std::mutex> lock(mutex_);
    policy_ = std::move(policy);
  }
  void cancel_job(const std::string& job_id) {
    std::lock_guard<std::mutex> lock(mutex_);
    cancelled_job_ = job_id;
  }
  std::vector<StoredReport> reports() {
    std::lock_guard<std::mutex> lock(mutex_);
    return stored_;
  }
  int slots_asked() {
    std::lock_guard<std::mutex> lock(mutex_);
    return slots_asked_;
  }
  std::vector<v1::JobReport> reports_of(const std::string& job_id) {
    std::vector<v1::JobReport> of_job;
    for (const StoredReport& stored : reports()) {
      if (stored.report.job_id() == job_id) of_job.push_back(stored.report);
    }
    return of_job;
  }
  // Waits until `done` holds for the stored reports, or the timeout passes.
  bool wait_for(const std::function<bool(const std::vector<StoredReport>&)>& done,
                std::chrono::seconds timeout = std::chrono::seconds(60)) {
    std::unique_lock<std::mutex> lock(mutex_);
    return changed_.wait_for(lock, timeout, [&] { return done(stored_); });
  }

  grpc::Status Lease(grpc::ServerContext* context, const v1::LeaseRequest* request,
                     v1::LeaseResponse* response) override {
    if (!authorized(*context)) return {grpc::StatusCode::UNAUTHENTICATED, "bad token"};
    EXPECT_FALSE(request->worker_id().empty());
    std::lock_guard<std::mutex> lock(mutex_);
    slots_asked_ = request->slots();
    if (queue_.empty()) {
      response->set_has_job(false);
      return grpc::Status::OK;
    }
    *response = queue_.front();
    queue_.pop_front();
    response->set_lease_expiry_unix_ms(now_unix_ms() + 60000);
    return grpc::Status::OK;
  }

  grpc::Status Report(grpc::ServerContext* context,
                      grpc::ServerReaderWriter<v1::ReportAck, v1::JobReport>* stream) override {
    if (!authorized(*context)) return {grpc::StatusCode::UNAUTHENTICATED, "bad token"};
    int stream_number;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stream_number = ++streams_;
    }
    v1::JobReport report;
    while (stream->Read(&report)) {
      v1::ReportAck ack;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        const grpc::Status verdict = policy_ ? policy_(report) : grpc::Status::OK;
        if (!verdict.ok()) return verdict;
        stored_.push_back({report, stream_number});
        ack.set_cancelled(report.job_id() == cancelled_job_);
        changed_.notify_all();
      }
      ack.set_sequence(report.sequence());
      ack.set_lease_expiry_unix_ms(now_unix_ms() + 60000);
      if (!stream->Write(ack)) break;
    }
    return grpc::Status::OK;
  }

 private:
  static int64_t now_unix_ms() {
    return std::chrono::duration_cast<std::chrono::milliseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
  }
  static bool authorized(const grpc::ServerContext& context) {
    const auto header = context.client_metadata().find("authorization");
    return header != context.client_metadata().end() &&
           std::string(header->second.data(), header->second.size()) ==
               std::string("Bearer ") + kWorkerToken;
  }

  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<v1::LeaseResponse> queue_;
  ReportPolicy policy_;
  std::string cancelled_job_;
  std::vector<StoredReport> stored_;
  int streams_ = 0;
  int slots_asked_ = -1;
};

class FakeServer {
 public:
  explicit FakeServer(FakeWorkerService* service, int port = 0) {
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:" + std::to_string(port), grpc::InsecureServerCredentials(),
                             &port_);
    builder.RegisterService(service);
    server_ = builder.BuildAndStart();
  }
  ~FakeServer() { server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2)); }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  int port() const { return port_; }

 private:
  int port_ = 0;
  std::unique_ptr<grpc::Server> server_;
};

WorkerOptions options_for(const std::string& address) {
  WorkerOptions options;
  options.server_address = address;
  options.token = kWorkerToken;
  options.jobs = 1;
  options.exit_when_idle = true;
  return options;
}

bool is_cycle(const v1::JobReport& report) { return report.has_cycle(); }

// The observables of a cycle row but its wall time, which no two runs share.
void expect_same_cycle(const v1::CycleRow& actual, const v1::CycleRow& expected) {
  v1::CycleRow a = actual, e = expected;
  a.clear_wall_seconds();
  e.clear_wall_seconds();
  EXPECT_EQ(a.SerializeAsString(), e.SerializeAsString()) << "cycle " << actual.cycle() << ":\n"
                                                          << a.DebugString() << "expected\n"
                                                          << e.DebugString();
}

TEST(WorkerLoop, StreamsEveryCycleThenTheSummaryBitForBitAsTheEngine) {
  FakeWorkerService service;
  FakeServer server(&service);
  const v1::JobParams job = small_job(3);
  service.enqueue(lease_of("job-1", job));
  Worker worker(options_for(server.address()));
  worker.run();

  const std::vector<v1::JobReport> reports = service.reports_of("job-1");
  const engine::JobResult expected = engine::run_job(contract::to_params(job));
  std::vector<v1::JobReport> cycles;
  std::vector<v1::JobReport> checkpoints;
  for (const v1::JobReport& report : reports) {
    EXPECT_EQ(report.lease_id(), "lease-job-1");
    if (report.has_cycle()) cycles.push_back(report);
    if (report.has_checkpoint()) checkpoints.push_back(report);
  }
  ASSERT_EQ(cycles.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    expect_same_cycle(cycles[i].cycle(), to_cycle_row(expected.cycles[i]));
  }
  // A checkpoint right after every cycle but the last (--checkpoint-every 1).
  ASSERT_EQ(checkpoints.size(), 2u);
  EXPECT_EQ(checkpoints[0].checkpoint().cycles_done(), 1);
  EXPECT_EQ(checkpoints[1].checkpoint().cycles_done(), 2);
  EXPECT_TRUE(reports[1].has_checkpoint()) << "the checkpoint follows its cycle row at once";
  ASSERT_TRUE(reports.back().has_finished());
  EXPECT_EQ(reports.back().finished().storage_modulus(), expected.storage_modulus);
  EXPECT_EQ(reports.back().finished().loss_modulus(), expected.loss_modulus);
  EXPECT_EQ(reports.back().finished().loop_area(), expected.loop_area);
  // One stream carried it all, numbered 1, 2, 3, ...
  uint64_t sequence = 0;
  for (const StoredReport& stored : service.reports()) {
    EXPECT_EQ(stored.stream, 1);
    EXPECT_EQ(stored.report.sequence(), ++sequence);
  }

  // Every checkpoint resumes to the same bits (what a requeued job relies on).
  for (const v1::JobReport& checkpoint : checkpoints) {
    auto resumed = engine::Simulation::restore(engine_state_in(checkpoint.checkpoint(), "job-1"));
    ASSERT_EQ(resumed->run(), engine::RunStatus::kFinished);
    EXPECT_EQ(resumed->result().storage_modulus, expected.storage_modulus);
    EXPECT_EQ(resumed->result().loss_modulus, expected.loss_modulus);
    EXPECT_EQ(resumed->result().loop_area, expected.loop_area);
  }
}

// A worker running its jobs on two threads each (--threads 2) streams the single-threaded
// engine's bits; a thread count outside [1, 256] is refused when the worker is made.
TEST(WorkerLoop, JobsOnTwoThreadsStreamTheEnginesBits) {
  FakeWorkerService service;
  FakeServer server(&service);
  const v1::JobParams job = small_job(2);
  service.enqueue(lease_of("job-1", job));
  WorkerOptions options = options_for(server.address());
  options.threads = 2;
  Worker worker(options);
  worker.run();
  const engine::JobResult expected = engine::run_job(contract::to_params(job));
  std::vector<v1::JobReport> cycles;
  for (const v1::JobReport& report : service.reports_of("job-1")) {
    if (report.has_cycle()) cycles.push_back(report);
  }
  ASSERT_EQ(cycles.size(), 2u);
  for (int i = 0; i < 2; ++i) {
    expect_same_cycle(cycles[i].cycle(), to_cycle_row(expected.cycles[i]));
  }
  for (int threads : {0, 257}) {
    options.threads = threads;
    EXPECT_THROW(Worker{options}, std::invalid_argument) << threads;
  }
}

TEST(WorkerLoop, ALostLeaseAbandonsTheJobAndTheWorkerMovesOn) {
  FakeWorkerService service;
  FakeServer server(&service);
  service.enqueue(lease_of("lost", small_job(3)));
  service.enqueue(lease_of("next", small_job(2, 2)));
  service.set_policy([](const v1::JobReport& report) {
    if (report.job_id() == "lost" && report.has_cycle()) {
      return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "lease expired");
    }
    return grpc::Status::OK;
  });
  Worker worker(options_for(server.address()));
  worker.run();
  EXPECT_TRUE(service.reports_of("lost").empty());
  const std::vector<v1::JobReport> next = service.reports_of("next");
  ASSERT_FALSE(next.empty());
  EXPECT_TRUE(next.back().has_finished());
}

TEST(WorkerLoop, ACancelledAckStopsTheJob) {
  FakeWorkerService service;
  FakeServer server(&service);
  service.enqueue(lease_of("cancelled", small_job(4)));
  service.cancel_job("cancelled");
  Worker worker(options_for(server.address()));
  worker.run();
  const std::vector<v1::JobReport> reports = service.reports_of("cancelled");
  ASSERT_EQ(reports.size(), 1u) << "nothing may follow the report whose ack said cancelled";
  EXPECT_TRUE(reports[0].has_cycle());
}

TEST(WorkerLoop, AReportOnABrokenStreamIsResentOnANewOne) {
  FakeWorkerService service;
  FakeServer server(&service);
  const v1::JobParams job = small_job(3);
  service.enqueue(lease_of("job", job));
  bool broke = false;
  service.set_policy([&broke](const v1::JobReport& report) {
    if (report.has_cycle() && report.cycle().cycle() == 2 && !broke) {
      broke = true;
      return grpc::Status(grpc::StatusCode::UNAVAILABLE, "server going away");
    }
    return grpc::Status::OK;
  });
  Worker worker(options_for(server.address()));
  worker.run();
  const engine::JobResult expected = engine::run_job(contract::to_params(job));
  std::vector<StoredReport> cycles;
  for (const StoredReport& stored : service.reports()) {
    if (is_cycle(stored.report)) cycles.push_back(stored);
  }
  ASSERT_EQ(cycles.size(), 3u) << "each cycle stored exactly once";
  for (int i = 0; i < 3; ++i) {
    expect_same_cycle(cycles[i].report.cycle(), to_cycle_row(expected.cycles[i]));
  }
  EXPECT_EQ(cycles[0].stream, 1);
  EXPECT_EQ(cycles[1].stream, 2);
  EXPECT_EQ(cycles[1].report.sequence(), 1u) << "a new stream counts from 1";
  EXPECT_TRUE(service.reports().back().report.has_finished());
}

TEST(WorkerLoop, StopHandsTheJobBackWithACheckpointThatResumesToTheSameBits) {
  FakeWorkerService service;
  FakeServer server(&service);
  const v1::JobParams job = small_job(6);
  service.enqueue(lease_of("job", job));
  WorkerOptions options = options_for(server.address());
  options.exit_when_idle = false;
  options.checkpoint_every_cycles = 100;  // only the stop's checkpoint
  Worker worker(options);
  std::thread running([&worker] { worker.run(); });
  ASSERT_TRUE(service.wait_for([](const std::vector<StoredReport>& stored) {
    return !stored.empty() && stored.back().report.has_cycle();
  }));
  worker.stop();
  running.join();

  const std::vector<v1::JobReport> reports = service.reports_of("job");
  ASSERT_GE(reports.size(), 3u);
  ASSERT_TRUE(reports[reports.size() - 2].has_checkpoint());
  ASSERT_TRUE(reports.back().has_release());
  const v1::Checkpoint& checkpoint = reports[reports.size() - 2].checkpoint();
  EXPECT_GE(checkpoint.cycles_done(), 1);
  EXPECT_LT(checkpoint.cycles_done(), 6);

  const engine::JobResult expected = engine::run_job(contract::to_params(job));
  auto resumed = engine::Simulation::restore(engine_state_in(checkpoint, "job"));
  ASSERT_EQ(resumed->run(), engine::RunStatus::kFinished);
  EXPECT_EQ(resumed->result().storage_modulus, expected.storage_modulus);
  EXPECT_EQ(resumed->result().loss_modulus, expected.loss_modulus);
  EXPECT_EQ(resumed->result().loop_area, expected.loop_area);
}

TEST(WorkerLoop, ABadJobFailsWithTheEnginesNamedReason) {
  FakeWorkerService service;
  FakeServer server(&service);
  v1::JobParams job = small_job(2);
  job.mutable_protocol()->set_dt(1.0);
  service.enqueue(lease_of("bad", job));
  Worker worker(options_for(server.address()));
  worker.run();
  const std::vector<v1::JobReport> reports = service.reports_of("bad");
  ASSERT_EQ(reports.size(), 1u);
  ASSERT_TRUE(reports[0].has_failed());
  EXPECT_EQ(reports[0].failed().reason(), "invalid_params");
  EXPECT_NE(reports[0].failed().message().find("dt"), std::string::npos)
      << reports[0].failed().message();
}

TEST(WorkerLoop, WaitsForAServerThatIsNotUpYet) {
  // A port that was free a moment ago: where a server will appear.
  FakeWorkerService service;
  const int port = std::make_unique<FakeServer>(&service)->port();
  service.enqueue(lease_of("job", small_job(1)));
  Worker worker(options_for("127.0.0.1:" + std::to_string(port)));
  std::thread running([&worker] { worker.run(); });
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  FakeServer server(&service, port);
  running.join();
  const std::vector<v1::JobReport> reports = service.reports_of("job");
  ASSERT_FALSE(reports.empty());
  EXPECT_TRUE(reports.back().has_finished());
}

TEST(WorkerLoop, ARefusedTokenEndsRunWithAReason) {
  FakeWorkerService service;
  FakeServer server(&service);
  WorkerOptions options = options_for(server.address());
  options.token = "not-the-worker-token";
  Worker worker(options);
  try {
    worker.run();
    FAIL() << "run() returned although every lease was refused";
  } catch (const std::runtime_error& error) {
    EXPECT_NE(std::string(error.what()).find("token"), std::string::npos) << error.what();
    EXPECT_EQ(std::string(error.what()).find("not-the-worker-token"), std::string::npos)
        << "the token itself must never be printed";
  }
}

// Runs `lease` on a fresh worker and returns the cycle rows it reported.
std::vector<v1::CycleRow> cycles_reported(const v1::LeaseResponse& lease) {
  FakeWorkerService service;
  FakeServer server(&service);
  service.enqueue(lease);
  Worker worker(options_for(server.address()));
  worker.run();
  std::vector<v1::CycleRow> cycles;
  for (const v1::JobReport& report : service.reports_of(lease.job_id())) {
    if (report.has_cycle()) cycles.push_back(report.cycle());
  }
  return cycles;
}

TEST(WorkerLoop, ACheckpointOfAnotherJobIsNeverResumed) {
  // Job A's checkpoint after its first cycle, as the worker uploads it.
  FakeWorkerService service;
  FakeServer server(&service);
  service.enqueue(lease_of("a", small_job(3)));
  Worker(options_for(server.address())).run();
  v1::Checkpoint checkpoint_of_a;
  for (const v1::JobReport& report : service.reports_of("a")) {
    if (report.has_checkpoint() && report.checkpoint().cycles_done() == 1) {
      checkpoint_of_a = report.checkpoint();
    }
  }
  ASSERT_FALSE(checkpoint_of_a.state().empty());

  // Job B (another mu) leased with it: as stored (bound to A), and forged (A's engine state
  // under B's hash). Either way B runs from its own start and reports B's own numbers.
  v1::JobParams job_b = small_job(3);
  job_b.set_mu(0.7);
  const engine::JobResult expected = engine::run_job(contract::to_params(job_b));
  v1::CheckpointState forged;
  ASSERT_TRUE(forged.ParseFromString(checkpoint_of_a.state()));
  forged.set_params_hash("hash-of-b");
  for (const std::string& state : {checkpoint_of_a.state(), forged.SerializeAsString()}) {
    v1::LeaseResponse lease = lease_of("b", job_b);
    lease.set_checkpoint(state);
    lease.set_checkpoint_cycle(1);
    const std::vector<v1::CycleRow> cycles = cycles_reported(lease);
    ASSERT_EQ(cycles.size(), 3u) << "B restarted from cycle 1";
    for (int i = 0; i < 3; ++i) expect_same_cycle(cycles[i], to_cycle_row(expected.cycles[i]));
  }
}

TEST(WorkerLoop, AReportTheServerRefusesFailsTheJobWithTheServersReason) {
  FakeWorkerService service;
  FakeServer server(&service);
  service.enqueue(lease_of("job", small_job(3)));
  service.set_policy([](const v1::JobReport& report) {
    if (report.has_cycle() && report.cycle().cycle() == 2) {
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          "report.cycle: cycle 2 is already stored with other values");
    }
    return grpc::Status::OK;
  });
  Worker(options_for(server.address())).run();
  const std::vector<v1::JobReport> reports = service.reports_of("job");
  ASSERT_FALSE(reports.empty());
  const v1::JobReport& last = reports.back();
  ASSERT_TRUE(last.has_failed()) << last.DebugString();
  EXPECT_EQ(last.failed().reason(), "report_refused");
  EXPECT_EQ(last.failed().message(), "report.cycle: cycle 2 is already stored with other values");
  for (const v1::JobReport& report : reports) {
    EXPECT_FALSE(report.has_cycle() && report.cycle().cycle() > 2) << "the job did not go on";
  }
}

TEST(WorkerLoop, AsksForAsManyLeasesAsItRunsJobs) {
  FakeWorkerService service;
  FakeServer server(&service);
  WorkerOptions options = options_for(server.address());
  options.jobs = 2;
  Worker(options).run();
  EXPECT_EQ(service.slots_asked(), 2);
}

}  // namespace
}  // namespace granrheo::worker
