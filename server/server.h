// granrheo-server as a library: the gRPC API (SweepService, WorkerService, health,
// reflection) over one SQLite file. main.cc parses flags and runs one Server; the embedded
// one-machine mode (client/embedded.cc) runs one in-process.
#pragma once

#include <memory>
#include <string>

namespace granrheo::server {

struct ServerOptions {
  std::string db_path = "granrheo.db";
  // host:port; port 0 picks a free one (see Server::port()). A non-loopback host is refused
  // unless TLS is configured.
  std::string listen_address = "127.0.0.1:0";
  // Bearer tokens of the two roles; both required (auth is always on).
  std::string client_token;
  std::string worker_token;
  // PEM files; both empty means plaintext (loopback only).
  std::string tls_cert_file;
  std::string tls_key_file;
  int lease_seconds = 60;  // a lease not renewed by a report within this expires
  // Leases of a job (the first and its retries) before one that expires fails it for good;
  // a worker's JobFailure fails it at once (the engine is deterministic). A Release does
  // not count.
  int max_attempts = 3;
  // The sync server runs each call on a thread of its own, and a Watch or Report stream
  // keeps its thread while open: at most max_threads threads in all (a call beyond them is
  // refused with RESOURCE_EXHAUSTED by gRPC), of which Watch streams may hold at most
  // max_watch_streams, so watchers can never starve workers and unary calls.
  int max_threads = 1024;
  int max_watch_streams = 256;
};

// True for addresses only this machine can reach: 127.x.y.z, ::1, localhost, unix: sockets.
bool is_loopback_address(const std::string& address);

class Server {
 public:
  explicit Server(ServerOptions options);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Opens (and migrates) the database and starts serving. Throws std::runtime_error with a
  // one-line reason (bad address, non-loopback without TLS, unreadable certificates, ...).
  void start();
  int port() const;  // the bound port, valid after start()
  void shutdown();   // graceful: ends streams, waits for in-flight calls
  void wait();       // blocks until shutdown() completes

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace granrheo::server
