// Every deterministic number of one fixed small job (preparation included) as hex words, so
// that runs in different processes and builds can be compared bit for bit.
#pragma once

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "granrheo/engine/simulation.h"

namespace granrheo::engine::testing_support {

// 64 disks, mu 0.5, gamma0 0.02, two cycles at omega 0.1, a trajectory and an MSD, with the
// dissipation channels booked.
inline contract::Params bits_job() {
  contract::Params params;
  params.n_particles = 64;
  params.mu = 0.5;
  params.gamma0 = 0.02;
  params.omega = 0.1;
  params.cycles = 2;
  params.msd_reference_cycle = 1;
  params.trajectory_particles = {3};
  params.trajectory_samples_per_cycle = 20;
  params.dissipation_channels = true;
  return params;
}

// Hex of one job's cycle observables (wall times excluded, an absent value as -1), verdict
// fields, trajectories and final state, one line per group.
inline std::string job_bits_of(const contract::Params& params) {
  Simulation simulation(params, prepare_packing(params));
  simulation.run();
  const JobResult& result = simulation.result();
  std::string out;
  auto word = [&](double value) {
    uint64_t bits = 0;
    std::memcpy(&bits, &value, sizeof bits);
    char buffer[20];
    std::snprintf(buffer, sizeof buffer, "%016llx ", static_cast<unsigned long long>(bits));
    out += buffer;
  };
  for (const CycleObservables& c : result.cycles) {
    for (double value :
         {c.storage_modulus, c.loss_modulus, c.loop_area, c.loop_area_raw, c.dr,
          c.msd.value_or(-1.0), c.work, c.dissipation_normal.value_or(-1.0),
          c.dissipation_tangential.value_or(-1.0), c.dissipation_sliding.value_or(-1.0),
          c.dissipation_frozen.value_or(-1.0), c.stored_energy_change, c.contacts,
          c.sliding_fraction, c.pressure, c.kinetic_temperature, static_cast<double>(c.steps)}) {
      word(value);
    }
    out += "\n";
  }
  word(result.dr_over_gamma0);
  word(result.reversible ? 1.0 : 0.0);
  out += "\n";
  for (const Trajectory& trajectory : result.trajectories) {
    for (const TrajectorySample& sample : trajectory.samples) {
      word(sample.t);
      word(sample.x);
      word(sample.y);
    }
    out += "\n";
  }
  const Packing packing = simulation.packing();
  for (const std::vector<double>* field :
       {&packing.x, &packing.y, &packing.vx, &packing.vy, &packing.spin}) {
    for (double value : *field) word(value);
    out += "\n";
  }
  return out;
}

// bits_job() with and without the dissipation channels: the force loops' two forms.
inline std::string job_bits() {
  contract::Params without_channels = bits_job();
  without_channels.dissipation_channels = false;
  return job_bits_of(bits_job()) + "without channels\n" + job_bits_of(without_channels);
}

}  // namespace granrheo::engine::testing_support
