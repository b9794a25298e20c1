// Authentication over real loopback gRPC: every call with no token, a wrong token and the
// other role's token gets the right code; health stays open; address and TLS rules.
#include "server/auth.h"

#include <grpcpp/generic/generic_stub.h>
#include <gtest/gtest.h>

#include <functional>

#include "tests/server/grpc_support.h"

namespace granrheo::server {
namespace {

using testing::context_with;
using testing::kClientToken;
using testing::kWorkerToken;

// One RPC, made with the token given, returning its status.
struct Call {
  const char* name;
  Role role;
  std::function<grpc::Status(v1::SweepService::Stub&, v1::WorkerService::Stub&,
                             const std::string& token)>
      run;
};

template <typename Request, typename Response, typename Method>
auto unary(Method method) {
  return [method](auto& stub, const std::string& token) {
    auto context = context_with(token);
    Request request;
    Response response;
    return (stub.*method)(context.get(), request, &response);
  };
}

std::vector<Call> every_call() {
  using S = v1::SweepService::Stub;
  using W = v1::WorkerService::Stub;
  auto sweep = [](auto call) {
    return [call](S& s, W&, const std::string& token) { return call(s, token); };
  };
  auto worker = [](auto call) {
    return [call](S&, W& w, const std::string& token) { return call(w, token); };
  };
  return {
      {"Submit", Role::kClient, sweep(unary<v1::SubmitRequest, v1::SubmitResponse>(&S::Submit))},
      {"GetSweep", Role::kClient, sweep(unary<v1::GetSweepRequest, v1::SweepStatus>(&S::GetSweep))},
      {"ListSweeps", Role::kClient,
       sweep(unary<v1::ListSweepsRequest, v1::ListSweepsResponse>(&S::ListSweeps))},
      {"Watch", Role::kClient,
       [](S& s, W&, const std::string& token) {
         auto context = context_with(token);
         v1::WatchRequest request;
         auto reader = s.Watch(context.get(), request);
         v1::SweepStatus status;
         while (reader->Read(&status)) {
         }
         return reader->Finish();
       }},
      {"Cancel", Role::kClient, sweep(unary<v1::CancelRequest, v1::CancelResponse>(&S::Cancel))},
      {"Results", Role::kClient,
       sweep(unary<v1::ResultsRequest, v1::ResultsResponse>(&S::Results))},
      {"Cycles", Role::kClient, sweep(unary<v1::CyclesRequest, v1::CyclesResponse>(&S::Cycles))},
      {"Trajectories", Role::kClient,
       sweep(unary<v1::TrajectoriesRequest, v1::TrajectoriesResponse>(&S::Trajectories))},
      {"ListJobs", Role::kClient,
       sweep(unary<v1::ListJobsRequest, v1::ListJobsResponse>(&S::ListJobs))},
      {"Lease", Role::kWorker, worker(unary<v1::LeaseRequest, v1::LeaseResponse>(&W::Lease))},
      {"Report", Role::kWorker,
       [](S&, W& w, const std::string& token) {
         auto context = context_with(token);
         auto stream = w.Report(context.get());
         v1::JobReport report;
         report.set_job_id("1");
         report.set_lease_id("none");
         report.mutable_heartbeat();
         stream->Write(report);
         stream->WritesDone();
         v1::ReportAck ack;
         while (stream->Read(&ack)) {
         }
         return stream->Finish();
       }},
  };
}

class AuthOverLoopback : public ::testing::Test {
 protected:
  void SetUp() override {
    server_ = std::make_unique<Server>(testing::loopback_options(dir_));
    server_->start();
    channel_ = testing::loopback_channel(server_->port());
    sweeps_ = v1::SweepService::NewStub(channel_);
    workers_ = v1::WorkerService::NewStub(channel_);
  }

  testing::ScratchDir dir_;
  std::unique_ptr<Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::SweepService::Stub> sweeps_;
  std::unique_ptr<v1::WorkerService::Stub> workers_;
};

TEST_F(AuthOverLoopback, EveryCallRefusesMissingWrongAndOtherRoleTokens) {
  for (const Call& call : every_call()) {
    const std::string own = call.role == Role::kClient ? kClientToken : kWorkerToken;
    const std::string other = call.role == Role::kClient ? kWorkerToken : kClientToken;
    EXPECT_EQ(call.run(*sweeps_, *workers_, "").error_code(), grpc::StatusCode::UNAUTHENTICATED)
        << call.name << " with no token";
    EXPECT_EQ(call.run(*sweeps_, *workers_, "not-a-token").error_code(),
              grpc::StatusCode::UNAUTHENTICATED)
        << call.name << " with a wrong token";
    EXPECT_EQ(call.run(*sweeps_, *workers_, own + "x").error_code(),
              grpc::StatusCode::UNAUTHENTICATED)
        << call.name << " with a token that only starts right";
    const grpc::Status other_status = call.run(*sweeps_, *workers_, other);
    EXPECT_EQ(other_status.error_code(), grpc::StatusCode::PERMISSION_DENIED)
        << call.name << " with the other role's token";
    EXPECT_EQ(other_status.error_message().find(other), std::string::npos)
        << "a refusal never echoes a token";
    const auto own_code = call.run(*sweeps_, *workers_, own).error_code();
    EXPECT_NE(own_code, grpc::StatusCode::UNAUTHENTICATED) << call.name << " with its own token";
    EXPECT_NE(own_code, grpc::StatusCode::PERMISSION_DENIED) << call.name << " with its own token";
  }
}

TEST_F(AuthOverLoopback, MetadataWithoutTheBearerSchemeIsUnauthenticated) {
  grpc::ClientContext context;
  context.AddMetadata("authorization", kClientToken);
  v1::ListSweepsResponse response;
  EXPECT_EQ(sweeps_->ListSweeps(&context, {}, &response).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
}

TEST_F(AuthOverLoopback, HealthCheckNeedsNoToken) {
  grpc::GenericStub stub(channel_);
  grpc::CompletionQueue queue;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  // HealthCheckRequest{service: ""} is zero bytes on the wire (but must be a real buffer).
  grpc::Slice empty("");
  grpc::ByteBuffer request(&empty, 1), response;
  auto call = stub.PrepareUnaryCall(&context, "/grpc.health.v1.Health/Check", request, &queue);
  call->StartCall();
  grpc::Status status;
  call->Finish(&response, &status, reinterpret_cast<void*>(1));
  void* tag = nullptr;
  bool ok = false;
  ASSERT_TRUE(queue.Next(&tag, &ok));
  ASSERT_TRUE(status.ok()) << status.error_message();
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(response.Dump(&slices).ok());
  std::string bytes;
  for (const auto& slice : slices)
    bytes.append(reinterpret_cast<const char*>(slice.begin()), slice.size());
  EXPECT_EQ(bytes, std::string("\x08\x01", 2)) << "HealthCheckResponse{status: SERVING}";
}

// Drives one tagged operation of a completion-queue call to its end.
bool await(grpc::CompletionQueue& queue) {
  void* tag = nullptr;
  bool ok = false;
  return queue.Next(&tag, &ok) && ok;
}

TEST_F(AuthOverLoopback, ReflectionListsBothServicesWithoutAToken) {
  grpc::GenericStub stub(channel_);
  grpc::CompletionQueue queue;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  auto call = stub.PrepareCall(
      &context, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &queue);
  call->StartCall(nullptr);
  ASSERT_TRUE(await(queue));
  // ServerReflectionRequest{list_services: ""}: field 7, length 0.
  grpc::Slice list_services(std::string("\x3a\x00", 2));
  grpc::ByteBuffer request(&list_services, 1), response;
  call->Write(request, nullptr);
  ASSERT_TRUE(await(queue));
  call->Read(&response, nullptr);
  ASSERT_TRUE(await(queue));
  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(response.Dump(&slices).ok());
  std::string bytes;
  for (const auto& slice : slices) {
    bytes.append(reinterpret_cast<const char*>(slice.begin()), slice.size());
  }
  EXPECT_NE(bytes.find("granrheo.v1.SweepService"), std::string::npos);
  EXPECT_NE(bytes.find("granrheo.v1.WorkerService"), std::string::npos);
  EXPECT_NE(bytes.find("grpc.health.v1.Health"), std::string::npos);
  call->WritesDone(nullptr);
  ASSERT_TRUE(await(queue));
  grpc::Status status;
  call->Finish(&status, nullptr);
  await(queue);
  EXPECT_TRUE(status.ok()) << status.error_message();
}

TEST(ServerStart, RefusesNonLoopbackWithoutTls) {
  testing::ScratchDir dir;
  ServerOptions options = testing::loopback_options(dir);
  options.listen_address = "0.0.0.0:0";
  Server server(options);
  try {
    server.start();
    FAIL() << "served 0.0.0.0 in plaintext";
  } catch (const std::runtime_error& error) {
    EXPECT_NE(std::string(error.what()).find("without TLS"), std::string::npos) << error.what();
  }
}

TEST(ServerStart, RefusesEmptyOrSharedTokens) {
  testing::ScratchDir dir;
  ServerOptions options = testing::loopback_options(dir);
  options.worker_token = options.client_token;
  EXPECT_THROW(Server(options).start(), std::runtime_error);
  options.worker_token.clear();
  EXPECT_THROW(Server(options).start(), std::runtime_error);
}

TEST(ServerStart, RefusesASecondStart) {
  testing::ScratchDir dir;
  Server server(testing::loopback_options(dir));
  server.start();
  EXPECT_THROW(server.start(), std::runtime_error);
  EXPECT_GT(server.port(), 0) << "the first start still serves";
}

TEST(ServerStart, LoopbackAddresses) {
  EXPECT_TRUE(is_loopback_address("127.0.0.1:50051"));
  EXPECT_TRUE(is_loopback_address("127.1.2.3:1"));
  EXPECT_TRUE(is_loopback_address("localhost:50051"));
  EXPECT_TRUE(is_loopback_address("[::1]:50051"));
  EXPECT_FALSE(is_loopback_address("0.0.0.0:50051"));
  EXPECT_FALSE(is_loopback_address("[::]:50051"));
  EXPECT_FALSE(is_loopback_address("10.0.0.5:50051"));
  EXPECT_FALSE(is_loopback_address("127.example.com:50051"));
}

}  // namespace
}  // namespace granrheo::server
