// Shared helpers of the server tests: a scratch folder, small valid sweeps and reports.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "granrheo.pb.h"
#include "server/job_queue.h"

namespace granrheo::server::testing {

// A fresh folder under the system's temp dir, removed with its content at scope exit.
class ScratchDir {
 public:
  ScratchDir() {
    std::string pattern = (std::filesystem::temp_directory_path() / "granrheo-test-XXXXXX");
    if (!mkdtemp(pattern.data())) std::abort();
    path_ = pattern;
  }
  ~ScratchDir() { std::filesystem::remove_all(path_); }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

// A small valid sweep: mu x gamma0 x samples jobs of `cycles` cycles.
inline v1::SweepSpec small_sweep(std::initializer_list<double> mu,
                                 std::initializer_list<double> gamma0, int samples,
                                 int cycles = 3) {
  v1::SweepSpec spec;
  spec.set_name("test");
  for (double value : mu) spec.add_mu(value);
  for (double value : gamma0) spec.add_gamma0(value);
  spec.set_samples(samples);
  spec.mutable_protocol()->set_n_particles(16);
  spec.mutable_protocol()->set_cycles(cycles);
  return spec;
}

inline v1::CycleRow cycle_row(int cycle, double storage_modulus = 1.0) {
  v1::CycleRow row;
  row.set_cycle(cycle);
  row.set_storage_modulus(storage_modulus);
  row.set_loss_modulus(0.1 * storage_modulus);
  row.set_loop_area(0.01);
  row.set_dr(1e-5);
  row.set_steps(1000);
  row.set_wall_seconds(0.5);
  return row;
}

inline v1::JobReport cycle_report(const v1::LeaseResponse& lease, int cycle,
                                  double storage_modulus = 1.0) {
  v1::JobReport report;
  report.set_job_id(lease.job_id());
  report.set_lease_id(lease.lease_id());
  *report.mutable_cycle() = cycle_row(cycle, storage_modulus);
  return report;
}

inline v1::JobReport heartbeat_report(const v1::LeaseResponse& lease) {
  v1::JobReport report;
  report.set_job_id(lease.job_id());
  report.set_lease_id(lease.lease_id());
  report.mutable_heartbeat()->set_cycles_done(0);
  return report;
}

// A checkpoint after `cycles_done` cycles, bound to the lease's job as a worker binds it.
inline v1::JobReport checkpoint_report(const v1::LeaseResponse& lease, int cycles_done,
                                       const std::string& engine_state) {
  v1::CheckpointState state;
  state.set_params_hash(lease.params_hash());
  state.set_cycles_done(cycles_done);
  state.set_engine_state(engine_state);
  v1::JobReport report;
  report.set_job_id(lease.job_id());
  report.set_lease_id(lease.lease_id());
  report.mutable_checkpoint()->set_cycles_done(cycles_done);
  report.mutable_checkpoint()->set_state(state.SerializeAsString());
  return report;
}

// The engine state inside a lease's checkpoint ("" when the lease carries none).
inline std::string engine_state_of(const v1::LeaseResponse& lease) {
  v1::CheckpointState state;
  if (!state.ParseFromString(lease.checkpoint())) return "(not a CheckpointState)";
  return state.engine_state();
}

// The summary a worker sends after cycle_report()s of cycles 1..`cycles` (the job's full count
// by default) whose last one had this storage modulus: the values of that last row and the
// cycles' step count, as the server checks.
inline v1::JobReport finished_report(const v1::LeaseResponse& lease, double storage_modulus,
                                     int cycles = 0) {
  if (cycles == 0) cycles = lease.params().protocol().cycles();
  const v1::CycleRow last = cycle_row(cycles, storage_modulus);
  v1::JobReport report;
  report.set_job_id(lease.job_id());
  report.set_lease_id(lease.lease_id());
  v1::JobSummary* summary = report.mutable_finished();
  summary->set_storage_modulus(last.storage_modulus());
  summary->set_loss_modulus(last.loss_modulus());
  summary->set_loop_area(last.loop_area());
  summary->set_dr_over_gamma0(last.dr() / lease.params().gamma0());
  summary->set_reversible(true);
  summary->set_steps(last.steps() * cycles);
  const int saved = lease.params().protocol().cycles() - cycles;
  summary->set_early_stopped(saved > 0);
  summary->set_cycles_saved(saved);
  return report;
}

// Every cycle row of a job whose cycles all had this storage modulus, then its summary.
template <typename Queue>
void report_all_cycles_and_finish(Queue& queue, const v1::LeaseResponse& lease,
                                  double storage_modulus) {
  const int cycles = lease.params().protocol().cycles();
  for (int cycle = 1; cycle <= cycles; ++cycle) {
    queue.report(cycle_report(lease, cycle, storage_modulus));
  }
  queue.report(finished_report(lease, storage_modulus));
}

// Runs a report that `queue` must refuse with `code`; returns the refusal's message.
inline std::string refusal(JobQueue& queue, const v1::JobReport& report, QueueError::Code code) {
  try {
    queue.report(report);
  } catch (const QueueError& error) {
    EXPECT_EQ(error.code(), code) << error.what();
    return error.what();
  }
  ADD_FAILURE() << "report was accepted: " << report.DebugString();
  return {};
}

}  // namespace granrheo::server::testing
