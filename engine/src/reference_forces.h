// A small, readable O(N^2) force computation that follows SPEC.md literally (lab coordinates,
// SPEC.md's minimum image: y to the nearest image, x shifted by k gamma L, then x to the
// nearest image; histories in a map keyed by particle ids; both contact laws transcribed on
// their own, not through contact_law.h). It is the source of truth the fast Verlet-list path
// (neighbour_list.cc, force_loop_scalar.cc, force_loop_avx2.cc) is tested against, field by
// field (the OpenMM pattern).
#pragma once

#include <map>
#include <utility>
#include <vector>

#include "contact_law.h"

namespace granrheo::engine::detail {

struct ReferenceSystem {
  double box_length = 0.0;
  double gamma = 0.0;  // Lees–Edwards offset gamma L
  double gdot = 0.0;   // shear rate (affine relative velocity gdot y_ij along x)
  double dt = 0.0;     // advances u_t
  // Lab positions (any image), peculiar velocities, spins, diameters; index = particle id.
  std::vector<double> x, y, vx, vy, spin, diameter;
  // u_t of pairs (i, j), i < j; updated by compute_reference_forces.
  std::map<std::pair<int, int>, double> tangential_displacement;
};

struct ReferenceForces {
  std::vector<double> fx, fy, torque;  // index = particle id
  double virial_xy = 0.0;
  double virial_trace = 0.0;
  double frozen_loss = 0.0;
  double spring_energy = 0.0;
  long long contacts = 0;
  long long sliding_contacts = 0;
};

ReferenceForces compute_reference_forces(const ContactCoefficients& coefficients,
                                         ReferenceSystem& system);

}  // namespace granrheo::engine::detail
