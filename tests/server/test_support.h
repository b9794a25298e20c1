// Shared helpers of the server tests: a scratch folder, small valid sweeps and reports.
#pragma once

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "granrheo.pb.h"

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

inline v1::JobReport finished_report(const v1::LeaseResponse& lease, double storage_modulus) {
  v1::JobReport report;
  report.set_job_id(lease.job_id());
  report.set_lease_id(lease.lease_id());
  v1::JobSummary* summary = report.mutable_finished();
  summary->set_storage_modulus(storage_modulus);
  summary->set_loss_modulus(0.1 * storage_modulus);
  summary->set_loop_area(0.01);
  summary->set_reversible(true);
  summary->set_steps(3000);
  return report;
}

}  // namespace granrheo::server::testing
