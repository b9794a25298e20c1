// granrheo-worker as a library: leases jobs from a server, runs the engine, streams every
// finished cycle, checkpoints, and hands leases back when stopped. main.cc parses flags and
// runs one Worker; the embedded one-machine mode (client/embedded.cc) runs one in-process.
#pragma once

#include <memory>
#include <string>

namespace granrheo::worker {

struct WorkerOptions {
  std::string server_address = "127.0.0.1:50051";
  std::string token;        // worker-role bearer token
  std::string tls_ca_file;  // PEM; empty means plaintext (loopback servers)
  int jobs = 0;             // concurrent jobs; 0 means the number of cores / threads
  int threads = 1;        // threads per job (Simulation::set_threads), in [1, limits::kMaxThreads]
  std::string worker_id;  // empty: hostname-pid
  int checkpoint_every_cycles = 1;         // upload a checkpoint after this many cycles
  double checkpoint_every_seconds = 60.0;  // ... or after this much wall time mid-cycle
  bool exit_when_idle = false;             // return from run() once the queue is empty
};

class Worker {
 public:
  explicit Worker(WorkerOptions options);
  ~Worker();
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;

  // Runs the lease loop until stop() (or, with exit_when_idle, until no job is left).
  // Reconnects with backoff while the server is away.
  void run();
  // Thread-safe and async-signal-friendly to call from a signal-watching thread: running jobs
  // checkpoint, hand their leases back, and run() returns.
  void stop();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace granrheo::worker
