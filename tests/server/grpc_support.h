// Helpers of the server tests that talk gRPC over loopback: an in-process server on an
// ephemeral port, stubs, and contexts carrying a bearer token.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <memory>
#include <string>

#include "granrheo.grpc.pb.h"
#include "granrheo/contract/job_params.h"
#include "server/server.h"
#include "tests/server/test_support.h"

namespace granrheo::server::testing {

inline constexpr const char* kClientToken = "client-secret-token-0123456789";
inline constexpr const char* kWorkerToken = "worker-secret-token-9876543210";

inline ServerOptions loopback_options(const ScratchDir& dir) {
  ServerOptions options;
  options.db_path = dir.file("granrheo.db");
  options.listen_address = "127.0.0.1:0";
  options.client_token = kClientToken;
  options.worker_token = kWorkerToken;
  return options;
}

inline std::shared_ptr<grpc::Channel> loopback_channel(int port) {
  return grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                             grpc::InsecureChannelCredentials());
}

// A context with `authorization: Bearer <token>` (none when token is empty) and a deadline.
inline std::unique_ptr<grpc::ClientContext> context_with(const std::string& token) {
  auto context = std::make_unique<grpc::ClientContext>();
  if (!token.empty()) context->AddMetadata("authorization", "Bearer " + token);
  context->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  return context;
}

// Both roles' stubs on one channel, with the calls the tests repeat.
class TestClient {
 public:
  explicit TestClient(std::shared_ptr<grpc::Channel> channel)
      : sweeps(v1::SweepService::NewStub(channel)), workers(v1::WorkerService::NewStub(channel)) {}
  explicit TestClient(int port) : TestClient(loopback_channel(port)) {}

  // The new sweep's id ("" and a test failure when refused).
  std::string submit(const v1::SweepSpec& spec) {
    v1::SubmitRequest request;
    *request.mutable_spec() = spec;
    v1::SubmitResponse response;
    const auto status = sweeps->Submit(context_with(kClientToken).get(), request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return response.sweep_id();
  }

  v1::LeaseResponse lease(const std::string& worker) {
    v1::LeaseRequest request;
    request.set_worker_id(worker);
    request.set_job_params_revision(contract::kJobParamsRevision);
    v1::LeaseResponse response;
    const auto status = workers->Lease(context_with(kWorkerToken).get(), request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return response;
  }

  v1::SweepStatus status(const std::string& sweep_id) {
    v1::GetSweepRequest request;
    request.set_sweep_id(sweep_id);
    v1::SweepStatus response;
    const auto status = sweeps->GetSweep(context_with(kClientToken).get(), request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return response;
  }

  v1::ResultsResponse results(const std::string& sweep_id) {
    v1::ResultsRequest request;
    request.set_sweep_id(sweep_id);
    v1::ResultsResponse response;
    const auto status = sweeps->Results(context_with(kClientToken).get(), request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return response;
  }

  v1::CyclesResponse cycles(const std::string& sweep_id, double mu, double gamma0, int sample) {
    v1::CyclesRequest request;
    request.set_sweep_id(sweep_id);
    request.set_mu(mu);
    request.set_gamma0(gamma0);
    request.set_sample(sample);
    v1::CyclesResponse response;
    const auto status = sweeps->Cycles(context_with(kClientToken).get(), request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return response;
  }

  // Streams cycles first..last and then (when `finish`) the summary of a job that ends after
  // `last` (early, when the job has more cycles), each report waiting for its ack; `acked`
  // (if given) counts the cycles acknowledged. Returns the stream's status.
  grpc::Status report_cycles(const v1::LeaseResponse& job, int first, int last,
                             double storage_modulus, bool finish,
                             std::atomic<int>* acked = nullptr) {
    auto context = context_with(kWorkerToken);
    auto stream = workers->Report(context.get());
    uint64_t sequence = 0;
    auto send = [&](v1::JobReport report) {
      report.set_sequence(++sequence);
      v1::ReportAck ack;
      if (!stream->Write(report) || !stream->Read(&ack)) return false;
      EXPECT_EQ(ack.sequence(), sequence);
      return true;
    };
    bool open = true;
    for (int cycle = first; open && cycle <= last; ++cycle) {
      open = send(cycle_report(job, cycle, storage_modulus));
      if (open && acked) *acked = cycle;
    }
    if (open && finish) send(finished_report(job, storage_modulus, last));
    stream->WritesDone();
    return stream->Finish();
  }

  std::unique_ptr<v1::SweepService::Stub> sweeps;
  std::unique_ptr<v1::WorkerService::Stub> workers;
};

}  // namespace granrheo::server::testing
