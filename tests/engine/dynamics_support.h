// What the engine's Dynamics tests share: a random overlapping system with contact histories,
// and the comparison of two systems' states bit for bit.
#pragma once

#include <gtest/gtest.h>

#include <random>

#include "engine/src/dynamics.h"
#include "engine/src/preparation.h"
#include "engine/src/random.h"
#include "granrheo/engine/packing.h"

namespace granrheo::engine::detail {

// N disks at random (deep overlaps included) with random velocities, spins and, for the
// pairs on the list, random u_t that make some contacts stick, some slide, and some listed
// but open pairs carry a history that must be forgotten.
inline Dynamics random_system(int n, double mu, contract::ContactLaw law, double gamma,
                              uint64_t seed) {
  std::mt19937_64 generator(seed);
  auto uniform = [&] { return uniform_unit(generator); };
  Packing packing;
  packing.diameter = bidisperse_diameters(n);
  packing.box_length = box_length_for(packing.diameter, 0.85);
  for (int i = 0; i < n; ++i) {
    packing.x.push_back(uniform() * packing.box_length);
    packing.y.push_back(uniform() * packing.box_length);
    packing.vx.push_back(0.1 * (uniform() - 0.5));
    packing.vy.push_back(0.1 * (uniform() - 0.5));
    packing.spin.push_back(0.1 * (uniform() - 0.5));
  }
  ContactCoefficients coefficients;
  coefficients.mu = mu;
  coefficients.law = law;
  Dynamics dynamics(packing, coefficients, kNeighbourSkin);
  // Lab positions -> sheared coordinates at this offset.
  for (int k = 0; k < n; ++k) {
    dynamics.set_position(k, dynamics.position_s(k) - gamma * dynamics.position_y(k),
                          dynamics.position_y(k));
  }
  dynamics.compute_forces(gamma, 0.0, 0.0);  // builds the list
  if (mu > 0.0) {
    for (int a = 0; a < n; ++a) {
      for (int b = a + 1; b < n; ++b) {
        dynamics.set_tangential_displacement(a, b, 0.5 * (uniform() - 0.5));
      }
    }
  }
  return dynamics;
}

// Every particle's id, position, velocity, spin, force and torque, and every pair's u_t, the
// same bits in both systems.
inline void expect_same_state(const Dynamics& a, const Dynamics& b) {
  ASSERT_EQ(a.size(), b.size());
  for (int k = 0; k < a.size(); ++k) {
    ASSERT_EQ(a.particle_id(k), b.particle_id(k)) << k;
    ASSERT_EQ(a.position_s(k), b.position_s(k)) << k;
    ASSERT_EQ(a.position_y(k), b.position_y(k)) << k;
    ASSERT_EQ(a.velocity_x(k), b.velocity_x(k)) << k;
    ASSERT_EQ(a.velocity_y(k), b.velocity_y(k)) << k;
    ASSERT_EQ(a.spin_of(k), b.spin_of(k)) << k;
    ASSERT_EQ(a.force_x(k), b.force_x(k)) << k;
    ASSERT_EQ(a.force_y(k), b.force_y(k)) << k;
    ASSERT_EQ(a.torque_on(k), b.torque_on(k)) << k;
  }
  for (int i = 0; i < a.size(); ++i) {
    for (int j = i + 1; j < a.size(); ++j) {
      ASSERT_EQ(a.tangential_displacement(i, j), b.tangential_displacement(i, j));
    }
  }
}

}  // namespace granrheo::engine::detail
