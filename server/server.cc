#include "server/server.h"

#include <arpa/inet.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include <condition_variable>
#include <fstream>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "common/message_limits.h"
#include "server/auth.h"
#include "server/job_queue.h"
#include "server/log.h"
#include "server/request_errors.h"
#include "server/services.h"

namespace granrheo::server {

namespace {

// How long shutdown() lets in-flight calls finish before cancelling them (report streams
// that stay open, for instance).
constexpr auto kShutdownGrace = std::chrono::seconds(2);

std::string read_file(const std::string& path, const char* what) {
  std::ifstream file(path, std::ios::binary);
  if (!file) throw std::runtime_error(std::string("cannot read ") + what + " " + path);
  std::ostringstream content;
  content << file.rdbuf();
  return content.str();
}

}  // namespace

bool is_loopback_address(const std::string& address) {
  if (address.rfind("unix:", 0) == 0) return true;
  std::string host;
  if (!address.empty() && address.front() == '[') {
    const auto close = address.find(']');
    if (close == std::string::npos) return false;
    host = address.substr(1, close - 1);
  } else {
    const auto colon = address.rfind(':');
    host = colon == std::string::npos ? address : address.substr(0, colon);
  }
  if (host == "localhost") return true;
  in_addr ipv4;
  if (inet_pton(AF_INET, host.c_str(), &ipv4) == 1) return (ntohl(ipv4.s_addr) >> 24) == 127;
  in6_addr ipv6;
  return inet_pton(AF_INET6, host.c_str(), &ipv6) == 1 && IN6_IS_ADDR_LOOPBACK(&ipv6);
}

struct Server::Impl {
  explicit Impl(ServerOptions given) : options(std::move(given)) {}

  ServerOptions options;
  std::unique_ptr<Authenticator> auth;
  std::unique_ptr<JobQueue> queue;
  std::unique_ptr<SweepServiceImpl> sweep_service;
  std::unique_ptr<WorkerServiceImpl> worker_service;
  std::unique_ptr<grpc::Server> server;
  int port = 0;

  // The lease sweeper: requeues expired leases even when no worker asks for work, so that
  // status shows the truth.
  std::thread sweeper;
  std::mutex mutex;
  std::condition_variable stop_sweeper;
  bool stopping = false;
  bool stopped = false;
  std::condition_variable stopped_changed;

  void sweep_leases() {
    const auto interval =
        std::chrono::milliseconds(std::min(1000, options.lease_seconds * 1000 / 4 + 1));
    std::unique_lock lock(mutex);
    while (!stop_sweeper.wait_for(lock, interval, [&] { return stopping; })) {
      lock.unlock();
      try {
        if (const int expired = queue->expire_leases()) {
          server_log().warn("{} expired lease(s) requeued or failed", expired);
        }
      } catch (const std::exception& error) {
        server_log().error("lease sweeper: {}", error.what());
      }
      lock.lock();
    }
  }
};

Server::Server(ServerOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {}

Server::~Server() { shutdown(); }

void Server::start() {
  if (impl_->server) throw std::runtime_error("the server is already started");
  const ServerOptions& options = impl_->options;
  if (options.lease_seconds < 1 || options.lease_seconds > 86400) {
    throw std::runtime_error("lease seconds must be in [1, 86400], got " +
                             std::to_string(options.lease_seconds));
  }
  if (options.max_attempts < 1 || options.max_attempts > 100) {
    throw std::runtime_error("max attempts must be in [1, 100], got " +
                             std::to_string(options.max_attempts));
  }
  if (options.max_threads < 16 || options.max_threads > 100000) {
    throw std::runtime_error("max threads must be in [16, 100000], got " +
                             std::to_string(options.max_threads));
  }
  if (options.max_watch_streams < 1 || options.max_watch_streams > options.max_threads / 2) {
    throw std::runtime_error("max watch streams must be in [1, max threads / 2 = " +
                             std::to_string(options.max_threads / 2) + "], got " +
                             std::to_string(options.max_watch_streams));
  }
  const bool tls = !options.tls_cert_file.empty() || !options.tls_key_file.empty();
  if (tls && (options.tls_cert_file.empty() || options.tls_key_file.empty())) {
    throw std::runtime_error("TLS needs both a certificate and a key file");
  }
  if (!tls && !is_loopback_address(options.listen_address)) {
    throw std::runtime_error("refusing to listen on non-loopback address " +
                             options.listen_address +
                             " without TLS (give --tls-cert and --tls-key)");
  }
  try {
    impl_->auth = std::make_unique<Authenticator>(options.client_token, options.worker_token);
  } catch (const std::invalid_argument& error) {
    throw std::runtime_error(error.what());
  }
  std::shared_ptr<grpc::ServerCredentials> credentials;
  if (tls) {
    grpc::SslServerCredentialsOptions ssl;
    ssl.pem_key_cert_pairs.push_back({read_file(options.tls_key_file, "TLS key"),
                                      read_file(options.tls_cert_file, "TLS certificate")});
    credentials = grpc::SslServerCredentials(ssl);
  } else {
    credentials = grpc::InsecureServerCredentials();
  }
  impl_->queue = std::make_unique<JobQueue>(
      options.db_path, QueueOptions{options.lease_seconds, options.max_attempts});
  impl_->sweep_service =
      std::make_unique<SweepServiceImpl>(*impl_->queue, *impl_->auth, options.max_watch_streams);
  impl_->worker_service = std::make_unique<WorkerServiceImpl>(*impl_->queue, *impl_->auth);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.listen_address, credentials, &impl_->port);
  builder.SetMaxReceiveMessageSize(common::kMaxMessageBytes);
  builder.SetMaxSendMessageSize(common::kMaxMessageBytes);
  // Workers and clients ping every 10 s to notice a dead link (worker.cc, service_client.cc): allow
  // it, also on an idle connection, instead of answering with GOAWAY "too_many_pings".
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 5000);
  grpc::ResourceQuota quota("granrheo-server");
  quota.SetMaxThreads(options.max_threads);
  builder.SetResourceQuota(quota);
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(unparsed_request_interceptor_factory());
  builder.experimental().SetInterceptorCreators(std::move(interceptors));
  builder.RegisterService(impl_->sweep_service.get());
  builder.RegisterService(impl_->worker_service.get());
  impl_->server = builder.BuildAndStart();
  if (!impl_->server || impl_->port == 0) {
    impl_->server.reset();
    throw std::runtime_error("cannot listen on " + options.listen_address);
  }
  impl_->sweeper = std::thread([impl = impl_.get()] { impl->sweep_leases(); });
  server_log().info("granrheo-server listening on {} (port {}, {}), database {}",
                    options.listen_address, impl_->port, tls ? "TLS" : "plaintext loopback",
                    options.db_path);
}

int Server::port() const { return impl_->port; }

void Server::shutdown() {
  {
    std::lock_guard lock(impl_->mutex);
    if (impl_->stopping || !impl_->server) return;
    impl_->stopping = true;
  }
  server_log().info("granrheo-server shutting down");
  // Load balancers and probes see the server leave before its calls end.
  if (auto* health = impl_->server->GetHealthCheckService()) health->SetServingStatus(false);
  impl_->queue->close();
  impl_->stop_sweeper.notify_all();
  impl_->server->Shutdown(std::chrono::system_clock::now() + kShutdownGrace);
  impl_->server->Wait();
  impl_->sweeper.join();
  {
    std::lock_guard lock(impl_->mutex);
    impl_->stopped = true;
  }
  impl_->stopped_changed.notify_all();
}

void Server::wait() {
  std::unique_lock lock(impl_->mutex);
  impl_->stopped_changed.wait(lock, [&] { return impl_->stopped || !impl_->server; });
}

}  // namespace granrheo::server
