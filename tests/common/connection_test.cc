// common/grpc/connection.h against a server in this process: the message cap both ways (above
// gRPC's 4 MiB default, at the server's 16 MiB), the bearer token's metadata, and a TLS CA file
// that cannot be read.
#include "common/grpc/connection.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <string>

#include "common/message_limits.h"
#include "granrheo.grpc.pb.h"

namespace granrheo::common {
namespace {

// Answers a Lease with a checkpoint of as many bytes as the worker id asks for, and notes the
// authorization metadata it saw.
class EchoService final : public v1::WorkerService::Service {
 public:
  grpc::Status Lease(grpc::ServerContext* context, const v1::LeaseRequest* request,
                     v1::LeaseResponse* response) override {
    ++calls;
    const auto header = context->client_metadata().find("authorization");
    if (header != context->client_metadata().end()) {
      std::lock_guard lock(mutex_);
      authorization_ = std::string(header->second.data(), header->second.size());
    }
    response->set_checkpoint(std::string(std::stoul(request->worker_id()), 'c'));
    return grpc::Status::OK;
  }
  // The last call's metadata. Calls run on gRPC's threads and the test reads this on its own,
  // ordered only by the call's round trip through the socket, which ThreadSanitizer cannot see.
  std::string authorization() {
    std::lock_guard lock(mutex_);
    return authorization_;
  }
  std::atomic<int> calls{0};

 private:
  std::mutex mutex_;
  std::string authorization_;
};

class Connection : public ::testing::Test {
 protected:
  void SetUp() override {
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    // Larger than the client's cap, so that what is refused is refused by the client.
    builder.SetMaxReceiveMessageSize(4 * kMaxMessageBytes);
    builder.SetMaxSendMessageSize(4 * kMaxMessageBytes);
    builder.RegisterService(&service_);
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    stub_ = v1::WorkerService::NewStub(make_channel("127.0.0.1:" + std::to_string(port_), ""));
  }
  void TearDown() override { server_->Shutdown(); }

  // A Lease whose answer carries `response_bytes` and whose request `request_padding` more.
  grpc::Status lease(size_t response_bytes, size_t request_padding = 0) {
    grpc::ClientContext context;
    add_bearer_token(&context, "t0ken");
    v1::LeaseRequest request;
    request.set_worker_id(std::to_string(response_bytes) + std::string(request_padding, ' '));
    v1::LeaseResponse response;
    return stub_->Lease(&context, request, &response);
  }

  EchoService service_;
  int port_ = 0;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::WorkerService::Stub> stub_;
};

TEST_F(Connection, CarriesTheTokenAsBearerMetadata) {
  ASSERT_TRUE(lease(1).ok());
  EXPECT_EQ(service_.authorization(), "Bearer t0ken");
}

TEST_F(Connection, ReceivesUpToTheMessageCapAndNoMore) {
  EXPECT_TRUE(lease(8 * 1024 * 1024).ok()) << "gRPC's 4 MiB default is still in force";
  EXPECT_TRUE(lease(kMaxMessageBytes - kMessageOverheadBytes).ok());
  EXPECT_EQ(lease(kMaxMessageBytes + 1).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST_F(Connection, SendsNothingOverTheMessageCap) {
  const int before = service_.calls;
  EXPECT_EQ(lease(1, kMaxMessageBytes).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(service_.calls, before) << "the server received a message over the cap";
}

TEST(ConnectionTls, AnUnreadableCaFileIsNamed) {
  try {
    make_channel("127.0.0.1:1", "/nonexistent/ca.pem");
    ADD_FAILURE() << "no error for a missing CA file";
  } catch (const ChannelError& error) {
    EXPECT_STREQ(error.what(), "cannot read TLS CA file /nonexistent/ca.pem");
  }
}

}  // namespace
}  // namespace granrheo::common
