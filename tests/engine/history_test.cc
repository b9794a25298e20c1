// Contact histories (u_t) are keyed by particle ids and carried across Verlet-list rebuilds,
// memory re-sorts and Lees–Edwards boundary crossings (dynamics.h). If they are, the same run
// with the list rebuilt before every step, with the default list, and with a skin so large
// that it is built once, differ only by the summation order: round-off. A history lost,
// zeroed or given to the wrong pair at one rebuild changes the stress by orders of magnitude
// more, which the last run (one history zeroed on purpose) shows the comparison detects.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "engine/src/dynamics.h"
#include "engine/src/random.h"
#include "granrheo/engine/packing.h"

namespace granrheo::engine::detail {
namespace {

constexpr double kGamma0 = 0.3;
constexpr double kOmega = 0.1;
constexpr double kDt = 0.05;
// Short enough that round-off, which a sheared frictional packing amplifies by ~10 every
// 200 steps here, stays far below the tolerance (measured: 2e-11 at the end).
constexpr int kSteps = 1200;

// 128 disks placed at random at phi ~ 0.76 (overlapping, so they push apart and collide),
// with random velocities and spins: contacts form, slide, stick and open throughout the run.
Packing agitated_packing() {
  std::mt19937_64 generator(11);
  Packing packing;
  packing.box_length = 10.0;
  for (int i = 0; i < 128; ++i) {
    packing.x.push_back(uniform_unit(generator) * packing.box_length);
    packing.y.push_back(uniform_unit(generator) * packing.box_length);
    packing.vx.push_back(0.5 * (uniform_unit(generator) - 0.5));
    packing.vy.push_back(0.5 * (uniform_unit(generator) - 0.5));
    packing.spin.push_back(0.5 * (uniform_unit(generator) - 0.5));
    packing.diameter.push_back(i % 2 == 0 ? 1.0 : 1.0 / 1.4);
  }
  return packing;
}

double gamma_at(double k) { return kGamma0 * std::sin(kOmega * kDt * k); }
double gdot_at(double k) { return kGamma0 * kOmega * std::cos(kOmega * kDt * k); }

struct Trace {
  std::vector<double> virial;  // virial_xy per step
  int64_t builds = 0;
  int64_t boundary_crossings = 0;  // changes of a particle's y image
  int64_t sliding_evaluations = 0;
};

// The shear run; `rebuild_every_step` forces a rebuild (and re-sort) before each step;
// `zeroed_step` > 0 zeroes the largest history once, at that step, to show a lost history is
// seen.
Trace run(contract::ContactLaw law, double skin, bool rebuild_every_step, int zeroed_step = 0) {
  const Packing packing = agitated_packing();
  ContactCoefficients coefficients;
  coefficients.mu = 0.5;
  coefficients.law = law;
  Dynamics dynamics(packing, coefficients, skin);
  dynamics.initialize(0.0, gdot_at(0.0), kDt);
  Trace trace;
  std::vector<double> image(dynamics.size());
  for (int k = 0; k < dynamics.size(); ++k) {
    image[dynamics.particle_id(k)] = std::floor(dynamics.position_y(k) / dynamics.box_length());
  }
  for (int step = 1; step <= kSteps; ++step) {
    // rescale(1.0) changes no position (x * 1.0 is exact) but forces the next rebuild.
    if (rebuild_every_step) dynamics.rescale(1.0);
    if (step == zeroed_step) {
      int best_a = -1, best_b = -1;
      double largest = 0.0;
      for (int a = 0; a < dynamics.size(); ++a) {
        for (int b = a + 1; b < dynamics.size(); ++b) {
          const double ut = std::fabs(dynamics.tangential_displacement(a, b));
          if (ut > largest) largest = ut, best_a = a, best_b = b;
        }
      }
      EXPECT_TRUE(dynamics.set_tangential_displacement(best_a, best_b, 0.0));
    }
    const ForceTotals& totals =
        dynamics.step(kDt, gamma_at(step - 0.5), gamma_at(step), gdot_at(step));
    trace.virial.push_back(totals.virial_xy);
    trace.sliding_evaluations += totals.sliding_contacts;
    for (int k = 0; k < dynamics.size(); ++k) {
      const double now = std::floor(dynamics.position_y(k) / dynamics.box_length());
      if (now != image[dynamics.particle_id(k)]) trace.boundary_crossings += 1;
      image[dynamics.particle_id(k)] = now;
    }
  }
  trace.builds = dynamics.neighbour_builds();
  return trace;
}

// Largest |a - b| over the run, relative to the largest |virial| of `a`.
double largest_difference(const Trace& a, const Trace& b) {
  double scale = 0.0, worst = 0.0;
  for (size_t k = 0; k < a.virial.size(); ++k) {
    scale = std::max(scale, std::fabs(a.virial[k]));
    worst = std::max(worst, std::fabs(a.virial[k] - b.virial[k]));
  }
  return worst / scale;
}

class HistoryCarry : public testing::TestWithParam<contract::ContactLaw> {};

TEST_P(HistoryCarry, SurvivesRebuildsResortsAndBoundaryCrossings) {
  const contract::ContactLaw law = GetParam();
  const Trace listed = run(law, kNeighbourSkin, false);
  const Trace every_step = run(law, kNeighbourSkin, true);
  const Trace built_once = run(law, 3.0, false);
  // The run exercises what it claims to: frequent rebuilds, boundary crossings, sliding.
  EXPECT_GT(listed.builds, 30);
  EXPECT_EQ(every_step.builds, kSteps + 1);
  EXPECT_LT(built_once.builds, listed.builds / 5);
  EXPECT_GT(listed.boundary_crossings, 10);
  EXPECT_GT(listed.sliding_evaluations, 1000);
  // Round-off only (summation order): measured 2e-13 (LAMMPS law) and 2e-11 (paper law, whose
  // stick/slide switch is discontinuous) relative to the largest |virial|.
  EXPECT_LT(largest_difference(listed, every_step), 1e-9);
  EXPECT_LT(largest_difference(listed, built_once), 1e-9);
  // One history lost once, early on, is far above that tolerance.
  const Trace lost = run(law, kNeighbourSkin, false, 200);
  EXPECT_GT(largest_difference(listed, lost), 1e-6);
}

INSTANTIATE_TEST_SUITE_P(Laws, HistoryCarry,
                         testing::Values(contract::ContactLaw::kPaper,
                                         contract::ContactLaw::kLammps),
                         [](const auto& info) {
                           return info.param == contract::ContactLaw::kPaper ? "Paper" : "Lammps";
                         });

// LAMMPS's `tangential linear_history` (pair_granular.cpp, 29 Sep 2021) caps a sliding
// contact when its history AFTER this step's update is non-zero, so a contact that slides on
// the very step it forms gets the cap mu |F_n| (a fresh history has just become v_t dt). The
// reference is Debian's LAMMPS on two d0 disks, the second hitting the first obliquely:
//   read_data (box 20 x 20; disk 1 at (5, 5) at rest, disk 2 at (6.01, 5) with v = (-0.5, 1))
//   set type * density/disc 1.2732395447351628
//   pair_style granular
//   pair_coeff * * hooke 1.0 1.0 tangential linear_history 0.2 1.0 0.5 damping velocity
//   fix 1 all nve/sphere disc ; fix 2 all enforce2d ; timestep 0.05
//   dump d all custom 1 two.dump id fx fy tqz omegaz  (format %.12g) ; run 3
// Disk 1's force, torque and spin after steps 1-3; the pair touches from step 1 on.
TEST(LammpsFreshContact, SlidingOnItsFirstStepGetsTheCapAsInLammps) {
  struct Reference {
    double fx, fy, torque, spin;
  };
  const Reference lammps[3] = {
      {-0.473518878704, 0.207457528541, 0.114010804774, 0.0228021609548},
      {-0.400224607707, 0.151182924735, 0.0925504301607, 0.0641144079418},
      {-0.325578868155, 0.103799125389, 0.0728333440183, 0.0971911627776},
  };
  Packing packing;
  packing.box_length = 20.0;
  packing.x = {5.0, 6.01};
  packing.y = {5.0, 5.0};
  packing.vx = {0.0, -0.5};
  packing.vy = {0.0, 1.0};
  packing.spin = {0.0, 0.0};
  packing.diameter = {1.0, 1.0};
  ContactCoefficients coefficients;
  coefficients.mu = 0.5;
  coefficients.law = contract::ContactLaw::kLammps;
  Dynamics dynamics(packing, coefficients, kNeighbourSkin);
  dynamics.initialize(0.0, 0.0, kDt);
  for (const Reference& expected : lammps) {
    dynamics.step(kDt, 0.0, 0.0, 0.0);
    const int first = dynamics.slot(0);
    // 12 significant digits in the dump.
    EXPECT_NEAR(dynamics.force_x(first), expected.fx, 1e-11);
    EXPECT_NEAR(dynamics.force_y(first), expected.fy, 1e-11);
    EXPECT_NEAR(dynamics.torque_on(first), expected.torque, 1e-11);
    EXPECT_NEAR(dynamics.spin_of(first), expected.spin, 1e-11);
  }
}

}  // namespace
}  // namespace granrheo::engine::detail
