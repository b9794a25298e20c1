// The integrator on its own: without damping and friction the total energy is conserved with a
// bounded drift that is second order in dt; Newton's and SLLOD's shear terms on free disks,
// through the Lees–Edwards boundary.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "engine/src/dynamics.h"
#include "engine/src/random.h"
#include "granrheo/engine/packing.h"

namespace granrheo::engine::detail {
namespace {

// Largest |E(t) - E(0)| / E(0) over t in [0, 40] for a prepared 64-disk packing given random
// velocities, with eta_n = eta_t = 0, mu = 0 and no shear.
double energy_error(const Packing& packing, double dt) {
  ContactCoefficients coefficients;
  coefficients.mu = 0.0;
  coefficients.eta_n = 0.0;
  coefficients.eta_t = 0.0;
  Dynamics dynamics(packing, coefficients, kNeighbourSkin);
  dynamics.initialize(0.0, 0.0, dt);
  const double initial = dynamics.kinetic_energy() + dynamics.totals().spring_energy;
  double worst = 0.0;
  const int steps = static_cast<int>(std::lround(40.0 / dt));
  for (int k = 0; k < steps; ++k) {
    dynamics.step(dt, 0.0, 0.0, 0.0);
    const double energy = dynamics.kinetic_energy() + dynamics.totals().spring_energy;
    worst = std::max(worst, std::fabs(energy - initial) / initial);
  }
  return worst;
}

TEST(EnergyConservation, SecondOrderInDtWithoutDampingOrFriction) {
  // A dense random packing at phi 0.85 (overlaps up to the full diameter) with velocities of
  // 0.05 d0/t0: many contacts open and close during the run.
  std::mt19937_64 generator(5);
  Packing packing;
  const int n = 64;
  packing.box_length = 7.0;
  for (int i = 0; i < n; ++i) {
    packing.x.push_back(uniform_unit(generator) * packing.box_length);
    packing.y.push_back(uniform_unit(generator) * packing.box_length);
    packing.vx.push_back(0.1 * (uniform_unit(generator) - 0.5));
    packing.vy.push_back(0.1 * (uniform_unit(generator) - 0.5));
    packing.spin.push_back(0.0);
    packing.diameter.push_back(i % 2 == 0 ? 1.0 : 1.0 / 1.4);
  }
  const double coarse = energy_error(packing, 0.04);
  const double medium = energy_error(packing, 0.02);
  const double fine = energy_error(packing, 0.01);
  std::printf("measured energy drift: dt 0.04 %.3g, dt 0.02 %.3g, dt 0.01 %.3g\n", coarse, medium,
              fine);
  // Measured ratios ~4 per halving (docs/engine.md); 3 leaves room for the kinks of the
  // force at contact onset.
  EXPECT_GT(coarse / medium, 3.0);
  EXPECT_GT(medium / fine, 3.0);
  EXPECT_LT(coarse, 1e-2);
}

// Newton's equations (Equations::kNewton) against SLLOD on free disks (no contacts, v_y = 0):
// Newton keeps the lab velocity u_x = v_x + gdot(t) y_w constant, y_w the height wrapped into
// [0, L) (the box's streaming frame), so the peculiar v_x = (gdot(0) - gdot(t)) y_w; SLLOD
// keeps v_x = 0. The trapezoid sum of gddot that velocity Verlet integrates is exact to
// (omega dt)^2 / 12 ~ 2e-6 relative here. Disks outside [0, L) check the wrap.
TEST(NewtonsEquations, KeepTheLabVelocityOfFreeDisks) {
  constexpr double kGamma0 = 0.1, kOmega = 0.1, kDt = 0.05;
  Packing packing;
  packing.box_length = 20.0;
  const double heights[] = {2.5, 7.5, 12.5, 17.5, 23.0, -4.0};
  for (int i = 0; i < 6; ++i) {
    packing.x.push_back(3.0 * i);
    packing.y.push_back(heights[i]);
    packing.vx.push_back(0.0);
    packing.vy.push_back(0.0);
    packing.spin.push_back(0.0);
    packing.diameter.push_back(1.0);
  }
  auto gamma_at = [](double t) { return kGamma0 * std::sin(kOmega * t); };
  auto gdot_at = [](double t) { return kGamma0 * kOmega * std::cos(kOmega * t); };
  auto gddot_at = [](double t) { return -kGamma0 * kOmega * kOmega * std::sin(kOmega * t); };
  const int steps = static_cast<int>(std::lround(0.5 * std::acos(-1.0) / kOmega / kDt));
  for (bool newton : {false, true}) {
    SCOPED_TRACE(newton ? "newton" : "sllod");
    Dynamics dynamics(packing, ContactCoefficients{}, kNeighbourSkin);
    dynamics.initialize(0.0, gdot_at(0.0), kDt, newton ? gddot_at(0.0) : 0.0);
    for (int k = 1; k <= steps; ++k) {
      const double t = k * kDt;
      const ForceTotals& totals = dynamics.step(kDt, gamma_at(t - 0.5 * kDt), gamma_at(t),
                                                gdot_at(t), true, newton ? gddot_at(t) : 0.0);
      ASSERT_EQ(totals.contacts, 0);
    }
    const double t = steps * kDt;
    for (int id = 0; id < 6; ++id) {
      const int slot = dynamics.slot(id);
      const double wrapped =
          heights[id] - packing.box_length * std::floor(heights[id] / packing.box_length);
      const double expected = newton ? (gdot_at(0.0) - gdot_at(t)) * wrapped : 0.0;
      EXPECT_NEAR(dynamics.velocity_x(slot), expected, 1e-5 * std::fabs(expected) + 1e-15) << id;
      EXPECT_EQ(dynamics.velocity_y(slot), 0.0);
    }
  }
}

// SLLOD on free disks moving across the box: with no forces v_y is constant and
// dv_x/dt = -gdot v_y, so v_x(t) = v_x0 - v_y (gamma(t) - gamma(0)); the sheared coordinate
// s = x - gamma y obeys ds/dt = v_x - gamma v_y, so with gamma(0) = 0
//   s(t) = s0 + v_x0 t - 2 v_y gamma0 (1 - cos omega t) / omega,  y(t) = y0 + v_y t.
// The disks cross the y boundary (several times, up and down, at gamma != 0) and one crosses
// the x boundary: the peculiar velocity is kept through a crossing, and the lab position the
// state reports (packing()) is the Lees–Edwards image, x shifted by -k gamma L when y is
// wrapped by -k L. Velocity Verlet's trapezoid sum of gdot is exact to (omega dt)^2 / 12.
TEST(SllodTerm, FreeDisksCrossingTheShearedBoundaryFollowTheAnalyticPath) {
  constexpr double kGamma0 = 0.1, kOmega = 0.1, kDt = 0.05, kLength = 20.0;
  struct Disk {
    double x, y, vx, vy;
  };
  const Disk disks[] = {{6.0, 17.0, 0.01, 0.5}, {11.0, 3.0, -0.02, -0.4}, {16.0, 10.0, 0.08, 0.1}};
  Packing packing;
  packing.box_length = kLength;
  for (const Disk& disk : disks) {
    packing.x.push_back(disk.x);
    packing.y.push_back(disk.y);
    packing.vx.push_back(disk.vx);
    packing.vy.push_back(disk.vy);
    packing.spin.push_back(0.0);
    packing.diameter.push_back(1.0);
  }
  auto gamma_at = [](double t) { return kGamma0 * std::sin(kOmega * t); };
  auto gdot_at = [](double t) { return kGamma0 * kOmega * std::cos(kOmega * t); };
  Dynamics dynamics(packing, ContactCoefficients{}, kNeighbourSkin);
  dynamics.initialize(0.0, gdot_at(0.0), kDt);
  const int steps = static_cast<int>(std::lround(2.0 * std::acos(-1.0) / kOmega / kDt));
  double worst_v = 0.0, worst_s = 0.0, worst_lab = 0.0;
  int crossings = 0;
  std::vector<double> previous_y(packing.y);
  for (int k = 1; k <= steps; ++k) {
    const double t = k * kDt;
    const double gamma = gamma_at(t);
    ASSERT_EQ(dynamics.step(kDt, gamma_at(t - 0.5 * kDt), gamma, gdot_at(t)).contacts, 0);
    const Packing lab = dynamics.packing(gamma);
    for (int id = 0; id < 3; ++id) {
      const Disk& d = disks[id];
      const int slot = dynamics.slot(id);
      const double vx = d.vx - d.vy * gamma;
      const double s =
          d.x + d.vx * t - 2.0 * d.vy * kGamma0 * (1.0 - std::cos(kOmega * t)) / kOmega;
      const double y = d.y + d.vy * t;
      EXPECT_EQ(dynamics.velocity_y(slot), d.vy);
      worst_v = std::max(worst_v, std::fabs(dynamics.velocity_x(slot) - vx));
      worst_s = std::max(worst_s, std::max(std::fabs(dynamics.position_s(slot) - s),
                                           std::fabs(dynamics.position_y(slot) - y)));
      // The image in the box: y wrapped by -k L, lab x = s + gamma y shifted by -k gamma L.
      const double wraps = std::floor(y / kLength);
      double x_image = s + gamma * y - wraps * gamma * kLength;
      x_image -= kLength * std::floor(x_image / kLength);
      // At a crossing the state may sit on the other side of the boundary by round-off: then
      // it is the neighbouring image, y by -/+ L and x by -/+ gamma L.
      const double y_image = y - wraps * kLength;
      const double other = std::round((lab.y[id] - y_image) / kLength);
      const double dy = lab.y[id] - y_image - other * kLength;
      const double dx = std::remainder(lab.x[id] - x_image - other * gamma * kLength, kLength);
      worst_lab = std::max(worst_lab, std::max(std::fabs(dx), std::fabs(dy)));
      EXPECT_EQ(lab.vx[id], dynamics.velocity_x(slot));  // peculiar, unchanged by the crossing
      if (std::floor(previous_y[id] / kLength) != wraps) ++crossings;
      previous_y[id] = y;
    }
  }
  std::printf(
      "measured SLLOD free-disk errors over a cycle: v_x %.3g, s and y %.3g, lab image %.3g; %d "
      "boundary crossings\n",
      worst_v, worst_s, worst_lab, crossings);
  EXPECT_GE(crossings, 4);
  // Measured: v_x 1.04e-7 (= v_y gamma0 (omega dt)^2 / 12 for the fastest disk), s and y
  // 3.1e-6, the lab image the same.
  EXPECT_LT(worst_v, 3e-7);
  EXPECT_LT(worst_s, 1e-5);
  EXPECT_LT(worst_lab, 1e-5);
}

}  // namespace
}  // namespace granrheo::engine::detail
