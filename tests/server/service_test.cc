// The services over real loopback gRPC: a sweep from submit to results, refusals with the
// right codes (bad input, late reports), Watch, and TLS.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <thread>

#include "tests/server/grpc_support.h"
#include "tests/server/malformed_sweeps.h"

namespace granrheo::server {
namespace {

using testing::context_with;
using testing::kClientToken;
using testing::kWorkerToken;

class ServiceOverLoopback : public ::testing::Test {
 protected:
  void SetUp() override { start(testing::loopback_options(dir_)); }

  void start(ServerOptions options) {
    server_ = std::make_unique<Server>(std::move(options));
    server_->start();
    client_ = std::make_unique<testing::TestClient>(server_->port());
    sweeps_ = client_->sweeps.get();
    workers_ = client_->workers.get();
  }

  std::string submit(const v1::SweepSpec& spec) { return client_->submit(spec); }
  v1::LeaseResponse lease(const std::string& worker) { return client_->lease(worker); }
  v1::SweepStatus status(const std::string& sweep_id) { return client_->status(sweep_id); }
  grpc::Status run_job(const v1::LeaseResponse& job, int cycles, double storage_modulus) {
    return client_->report_cycles(job, 1, cycles, storage_modulus, true);
  }

  testing::ScratchDir dir_;
  std::unique_ptr<Server> server_;
  std::unique_ptr<testing::TestClient> client_;
  v1::SweepService::Stub* sweeps_ = nullptr;
  v1::WorkerService::Stub* workers_ = nullptr;
};

TEST_F(ServiceOverLoopback, ASweepFromSubmitToResults) {
  const std::string sweep = submit(testing::small_sweep({0.1, 1.0}, {1e-4, 1e-2}, 2, 2));
  int jobs = 0;
  for (auto job = lease("w1"); job.has_job(); job = lease("w1"), ++jobs) {
    // G' = 10 mu at the linear amplitude and 5 mu above it, so G'/G'_0 = 0.5.
    const double g = job.params().gamma0() == 1e-4 ? 10 : 5;
    ASSERT_TRUE(run_job(job, 2, g * job.params().mu()).ok());
  }
  EXPECT_EQ(jobs, 8);
  EXPECT_TRUE(status(sweep).finished());
  const auto results = client_->results(sweep);
  EXPECT_TRUE(results.complete());
  ASSERT_EQ(results.rows_size(), 4);
  EXPECT_DOUBLE_EQ(results.rows(3).storage_modulus().mean(), 5.0);
  EXPECT_DOUBLE_EQ(results.rows(3).storage_ratio().mean(), 0.5);
  const auto cycles = client_->cycles(sweep, 1.0, 1e-2, 1);
  EXPECT_EQ(cycles.cycles_size(), 2);
  EXPECT_EQ(cycles.state(), v1::DONE);
}

TEST_F(ServiceOverLoopback, MalformedSweepIsInvalidArgumentAndTheServerKeepsServing) {
  v1::SubmitRequest request;
  *request.mutable_spec() = testing::small_sweep({0.1}, {0.0}, 1);
  v1::SubmitResponse response;
  const auto status = sweeps_->Submit(context_with(kClientToken).get(), request, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(status.error_message(), "spec.gamma0[0]: must be in [1e-08, 1], got 0");
  EXPECT_FALSE(submit(testing::small_sweep({0.1}, {0.01}, 1)).empty());
}

TEST_F(ServiceOverLoopback, EveryMalformedSweepOfTheTableIsRefusedOverTheWire) {
  for (const testing::MalformedCase& malformed : testing::kMalformed) {
    v1::SubmitRequest request = testing::valid_request();
    malformed.spoil(*request.mutable_spec());
    v1::SubmitResponse response;
    const auto status = sweeps_->Submit(context_with(kClientToken).get(), request, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << malformed.what;
    EXPECT_NE(status.error_message().find(malformed.message), std::string::npos)
        << malformed.what << ": got \"" << status.error_message() << "\"";
  }
  EXPECT_FALSE(submit(testing::valid_request().spec()).empty()) << "the server still serves";
  v1::ListSweepsResponse sweeps;
  ASSERT_TRUE(sweeps_->ListSweeps(context_with(kClientToken).get(), {}, &sweeps).ok());
  EXPECT_EQ(sweeps.sweeps_size(), 1) << "no refused sweep was stored";
}

TEST_F(ServiceOverLoopback, UnknownSweepIsNotFound) {
  v1::GetSweepRequest request;
  request.set_sweep_id("0123456789abcdef");
  v1::SweepStatus response;
  EXPECT_EQ(sweeps_->GetSweep(context_with(kClientToken).get(), request, &response).error_code(),
            grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServiceOverLoopback, LateReportEndsTheStreamWithFailedPrecondition) {
  testing::ScratchDir dir;
  ServerOptions options = testing::loopback_options(dir);
  options.lease_seconds = 1;
  start(options);
  const std::string sweep = submit(testing::small_sweep({0.1}, {0.01}, 1, 2));
  const auto stale = lease("slow-worker");
  // The 1 s lease expires and the sweeper requeues the job: poll for it (not a fixed sleep,
  // which a loaded machine can outlast).
  v1::LeaseResponse fresh;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(15);
  while (!(fresh = lease("fast-worker")).has_job() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_TRUE(fresh.has_job());
  EXPECT_EQ(fresh.attempt(), 1) << "a lease that expired before any report is no attempt";
  const auto late = run_job(stale, 2, 99.0);
  EXPECT_EQ(late.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << late.error_message();
  ASSERT_TRUE(run_job(fresh, 2, 1.0).ok());
  const auto results = client_->results(sweep);
  EXPECT_EQ(results.rows(0).storage_modulus().mean(), 1.0) << "the late 99 was not stored";
}

TEST_F(ServiceOverLoopback, NonFiniteReportIsInvalidArgument) {
  submit(testing::small_sweep({0.1}, {0.01}, 1, 2));
  const auto job = lease("w");
  auto context = context_with(kWorkerToken);
  auto stream = workers_->Report(context.get());
  auto report = testing::cycle_report(job, 1, std::nan(""));
  stream->Write(report);
  stream->WritesDone();
  v1::ReportAck ack;
  EXPECT_FALSE(stream->Read(&ack));
  const auto status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(status.error_message().find("report.cycle.storage_modulus"), std::string::npos);
}

TEST_F(ServiceOverLoopback, WatchStreamsUntilTheSweepIsFinished) {
  const std::string sweep = submit(testing::small_sweep({0.1}, {0.01}, 1, 3));
  std::vector<v1::SweepStatus> seen;  // read by this thread only after the join
  std::atomic<int> updates{0};
  std::thread watcher([&] {
    auto context = context_with(kClientToken);
    v1::WatchRequest request;
    request.set_sweep_id(sweep);
    auto reader = sweeps_->Watch(context.get(), request);
    v1::SweepStatus update;
    while (reader->Read(&update)) {
      seen.push_back(update);
      ++updates;
    }
    EXPECT_TRUE(reader->Finish().ok());
  });
  // The job runs only once the watch has its first (unfinished) status.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(15);
  while (updates == 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(run_job(lease("w"), 3, 1.0).ok());
  watcher.join();
  ASSERT_GE(seen.size(), 2u);
  EXPECT_FALSE(seen.front().finished());
  EXPECT_TRUE(seen.back().finished());
  EXPECT_EQ(seen.back().jobs_done(), 1);
  EXPECT_EQ(seen.back().cycles_done(), 3);
}

TEST_F(ServiceOverLoopback, ShutdownEndsAWatchThatWouldNeverFinish) {
  const std::string sweep = submit(testing::small_sweep({0.1}, {0.01}, 1));
  grpc::Status watch_status;
  std::atomic<int> updates{0};
  std::thread watcher([&] {
    auto context = context_with(kClientToken);
    v1::WatchRequest request;
    request.set_sweep_id(sweep);
    auto reader = sweeps_->Watch(context.get(), request);
    v1::SweepStatus update;
    while (reader->Read(&update)) ++updates;
    watch_status = reader->Finish();
  });
  // Shut down only once the watch is being served (its first status arrived).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(15);
  while (updates == 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_GT(updates, 0) << "the watch never started";
  const auto begun = std::chrono::steady_clock::now();
  server_->shutdown();
  watcher.join();
  EXPECT_LT(std::chrono::steady_clock::now() - begun, std::chrono::seconds(5));
  EXPECT_EQ(watch_status.error_code(), grpc::StatusCode::UNAVAILABLE);
}

// A self-signed certificate for "localhost", made with the openssl command line.
bool make_certificate(const testing::ScratchDir& dir) {
  const std::string command =
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost "
      "-addext subjectAltName=DNS:localhost -keyout " +
      dir.file("key.pem") + " -out " + dir.file("cert.pem") + " >/dev/null 2>&1";
  return std::system(command.c_str()) == 0;
}

std::string read_all(const std::string& path) {
  std::ifstream file(path);
  return std::string(std::istreambuf_iterator<char>(file), {});
}

TEST(TlsServer, ServesANonLoopbackAddressOverTlsOnly) {
  testing::ScratchDir dir;
  if (!make_certificate(dir)) GTEST_SKIP() << "no openssl command to make a certificate";
  ServerOptions options = testing::loopback_options(dir);
  options.listen_address = "0.0.0.0:0";
  options.tls_cert_file = dir.file("cert.pem");
  options.tls_key_file = dir.file("key.pem");
  Server server(options);
  server.start();
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = read_all(dir.file("cert.pem"));
  grpc::ChannelArguments arguments;
  arguments.SetSslTargetNameOverride("localhost");
  auto channel = grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(server.port()),
                                           grpc::SslCredentials(ssl), arguments);
  auto stub = v1::SweepService::NewStub(channel);
  v1::ListSweepsResponse response;
  const auto status = stub->ListSweeps(context_with(kClientToken).get(), {}, &response);
  EXPECT_TRUE(status.ok()) << status.error_message();
  // A plaintext client cannot talk to it.
  auto plain = v1::SweepService::NewStub(testing::loopback_channel(server.port()));
  auto context = context_with(kClientToken);
  context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
  EXPECT_FALSE(plain->ListSweeps(context.get(), {}, &response).ok());
}

}  // namespace
}  // namespace granrheo::server
