// A packing: the disks' state at the start of shear (after preparation, or read from a file).
// Positions are in the square box [0, L) x [0, L) with zero tilt; velocities are peculiar.
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <vector>

#include "granrheo/contract/params.h"

namespace granrheo::engine {

struct Packing {
  double box_length = 0.0;  // L, in d0
  std::vector<double> x, y;
  std::vector<double> vx, vy;    // peculiar velocities
  std::vector<double> spin;      // angular velocity w_i
  std::vector<double> diameter;  // d_i
  int size() const { return static_cast<int>(x.size()); }
};

struct PreparationProgress {
  double phi = 0.0;  // current packing fraction
  double kinetic_temperature = 0.0;
  int64_t steps = 0;
  bool relaxing = false;  // false while compressing
};

// SPEC.md "Preparation", with the job's mu (friction on). Deterministic in params.seed.
// Throws EngineError(kPreparationFailed) when T_K < relax_temperature is not reached within
// relax_max_steps, and EngineError(kDiverged) on NaN / blow-up.
Packing prepare_packing(const contract::Params& params,
                        const std::function<void(const PreparationProgress&)>& progress = {});

// LAMMPS data files (`write_data`, atom_style sphere, 2D): box bounds with or without the
// "xy xz yz" tilt line, an Atoms section "id type diameter density x y z [ix iy iz]", and an
// optional Velocities section "id vx vy vz wx wy wz". Masses and inertia follow SPEC.md from
// the diameters; density is ignored. Throws EngineError(kBadPacking) naming the line on
// malformed input. Atoms are ordered by id.
Packing read_lammps_data(std::istream& in);
void write_lammps_data(std::ostream& out, const Packing& packing);

}  // namespace granrheo::engine
