// What the service benchmarks share: latency quantiles, authenticated contexts, a channel per
// simulated worker, the sweeps they submit and row counts of the SQLite file.
#pragma once

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "granrheo.grpc.pb.h"
#include "server/sqlite.h"

namespace granrheo::bench {

using Clock = std::chrono::steady_clock;

// Latencies of one kind of call, in microseconds, merged from every thread.
class Latencies {
 public:
  void add(Clock::duration elapsed) {
    std::lock_guard lock(mutex_);
    micros_.push_back(std::chrono::duration<double, std::micro>(elapsed).count());
  }
  // One line: calls, rate over `wall_seconds`, p50, p99 and max.
  void print(const char* name, double wall_seconds) {
    std::lock_guard lock(mutex_);
    if (micros_.empty()) {
      std::printf("%-8s %8s\n", name, "none");
      return;
    }
    std::sort(micros_.begin(), micros_.end());
    auto at = [&](double q) { return micros_[static_cast<size_t>(q * (micros_.size() - 1))]; };
    std::printf("%-8s %8zu calls %9.0f /s   p50 %8.2f ms   p99 %8.2f ms   max %8.2f ms\n", name,
                micros_.size(), micros_.size() / wall_seconds, at(0.5) / 1e3, at(0.99) / 1e3,
                micros_.back() / 1e3);
  }

 private:
  std::mutex mutex_;
  std::vector<double> micros_;
};

// A context with `authorization: Bearer <token>` and a deadline.
inline std::unique_ptr<grpc::ClientContext> context_with(
    const char* token, std::chrono::seconds deadline = std::chrono::seconds(60)) {
  auto context = std::make_unique<grpc::ClientContext>();
  context->AddMetadata("authorization", std::string("Bearer ") + token);
  context->set_deadline(std::chrono::system_clock::now() + deadline);
  return context;
}

// A channel of its own (a distinct channel argument stops gRPC sharing one connection), as
// separate worker processes would have.
inline std::shared_ptr<grpc::Channel> own_channel(int port, int index,
                                                  grpc::ChannelArguments arguments = {}) {
  arguments.SetInt("granrheo.bench.channel", index);
  return grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(port),
                                   grpc::InsecureChannelCredentials(), arguments);
}

// mu_values x gamma0_values x samples jobs of `cycles` cycles, seeds from `base_seed`.
inline v1::SweepSpec sweep_spec(const char* name, int mu_values, int gamma0_values, int samples,
                                int cycles, uint64_t base_seed) {
  v1::SweepSpec spec;
  spec.set_name(name);
  for (int i = 0; i < mu_values; ++i) spec.add_mu(0.01 * (i + 1));
  for (int i = 0; i < gamma0_values; ++i) spec.add_gamma0(1e-4 * (i + 1));
  spec.set_samples(samples);
  spec.set_base_seed(base_seed);
  spec.mutable_protocol()->set_cycles(cycles);
  return spec;
}

// Rows in one table of the SQLite file.
inline int64_t count_rows(const std::string& db_path, const char* table) {
  server::sqlite::Database db(db_path);
  server::sqlite::Statement count(db, std::string("SELECT count(*) FROM ") + table);
  return count.step() ? count.column_int64(0) : -1;
}

}  // namespace granrheo::bench
