// The flags that describe a sweep (`granrheo submit` and `granrheo local` take the same ones)
// and their translation into the API's SweepSpec, range-checked here so that bad input is
// refused before any server is asked.
#pragma once

#include <string>
#include <vector>

#include "granrheo.pb.h"

namespace CLI {
class App;
class Option;
}  // namespace CLI

namespace granrheo::client {

// Parses a grid of values for `field`: a comma-separated list whose items are numbers or
// `start:stop:count` log-spaced ranges (count >= 2 values from start to stop, both > 0, each
// rounded to 12 significant digits so that 1e-4:1e-1:4 gives 0.001, not 0.0010000000000000002).
// Throws CommandError(kExitUsage) naming the field on anything else (empty items, text, NaN,
// a log range through 0).
std::vector<double> parse_grid(const std::string& field, const std::string& text);

class SweepFlags {
 public:
  // Registers the grid, protocol, preparation and bookkeeping flags on `command`.
  void add_to(CLI::App* command);
  // The sweep the flags describe: only the protocol fields given on the command line are set,
  // so that the server fills in its defaults. Throws CommandError(kExitUsage) naming the field
  // when a grid does not parse or a job of the grid is outside the engine's ranges.
  v1::SweepSpec to_spec() const;

 private:
  std::string mu_, gamma0_;
  int samples_ = 1;
  uint64_t seed_ = 1;
  std::string name_;
  int priority_ = 0;
  int n_particles_ = 0, cycles_ = 0, steps_per_compression_ = 0, msd_reference_cycle_ = 0;
  int trajectory_samples_ = 0, early_stop_cycles_ = 0;
  int64_t relax_max_steps_ = 0;
  double phi_ = 0, omega_ = 0, dt_ = 0, kn_ = 0, kt_ = 0, eta_n_ = 0, eta_t_ = 0;
  double phi_initial_ = 0, phi_step_ = 0, relax_temperature_ = 0;
  double early_stop_dr_ = 0, early_stop_modulus_ = 0;
  std::string contact_;
  std::vector<int> trajectory_particles_;
  bool early_stop_ = false;
  // Options whose presence decides whether a protocol field is sent.
  CLI::Option *n_particles_option_ = nullptr, *phi_option_ = nullptr, *omega_option_ = nullptr,
              *dt_option_ = nullptr, *cycles_option_ = nullptr, *kn_option_ = nullptr,
              *kt_option_ = nullptr, *eta_n_option_ = nullptr, *eta_t_option_ = nullptr,
              *contact_option_ = nullptr, *phi_initial_option_ = nullptr,
              *phi_step_option_ = nullptr, *steps_per_compression_option_ = nullptr,
              *relax_max_steps_option_ = nullptr, *relax_temperature_option_ = nullptr,
              *msd_reference_cycle_option_ = nullptr, *trajectory_samples_option_ = nullptr,
              *early_stop_dr_option_ = nullptr, *early_stop_modulus_option_ = nullptr,
              *early_stop_cycles_option_ = nullptr;
};

}  // namespace granrheo::client
