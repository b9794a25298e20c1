// The observables closest to the paper's figures, on paths whose answers are known: loop areas
// (an ellipse gives pi a b; the closing segment; independence of the origin), dr through the
// periodic and the Lees–Edwards wrap, D from a scripted MSD series and the 1e-5 threshold, and
// the phase verdict with its "unknown" case when the run is too short for D.
#include "engine/src/observables.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <vector>

#include "engine/src/dynamics.h"
#include "granrheo/engine/simulation.h"

namespace granrheo::engine {
namespace {

constexpr double kPi = std::numbers::pi;

// Free disks of diameter 1 in a 20 x 20 box, far apart, at the given positions and velocities.
Packing free_disks(const std::vector<std::array<double, 4>>& disks) {
  Packing packing;
  packing.box_length = 20.0;
  for (const auto& [x, y, vx, vy] : disks) {
    packing.x.push_back(x);
    packing.y.push_back(y);
    packing.vx.push_back(vx);
    packing.vy.push_back(vy);
    packing.spin.push_back(0.0);
    packing.diameter.push_back(1.0);
  }
  return packing;
}

// Moves free disk `id` along the scripted points (no forces, no shear: the drift is exactly
// dt times the velocity set before each step), with the loop-area trapezoid sums running.
void follow(detail::Dynamics& dynamics,
            const std::vector<std::vector<std::array<double, 2>>>& paths, double dt) {
  dynamics.set_loop_area_tracking(true);
  dynamics.initialize(0.0, 0.0, dt);
  for (size_t k = 0; k + 1 < paths[0].size(); ++k) {
    for (size_t id = 0; id < paths.size(); ++id) {
      const int slot = dynamics.slot(static_cast<int>(id));
      dynamics.set_velocity(slot, (paths[id][k + 1][0] - paths[id][k][0]) / dt,
                            (paths[id][k + 1][1] - paths[id][k][1]) / dt, dynamics.spin_of(slot));
    }
    ASSERT_EQ(dynamics.step(dt, 0.0, 0.0, 0.0).contacts, 0);
  }
}

// M + 1 points on the ellipse (X + a cos t, Y + b sin t), t from t0 over `sweep` (sweep < 0:
// clockwise).
std::vector<std::array<double, 2>> ellipse(double x, double y, double a, double b, double t0,
                                           double sweep, int m) {
  std::vector<std::array<double, 2>> points;
  for (int k = 0; k <= m; ++k) {
    const double t = t0 + sweep * k / m;
    points.push_back({x + a * std::cos(t), y + b * std::sin(t)});
  }
  return points;
}

TEST(LoopArea, EllipsesGivePiABWhereverTheyStart) {
  // A closed polygon of M vertices on an ellipse encloses (M/2) a b sin(2 pi / M), which is
  // pi a b to (2 pi / M)^2 / 6. One disk goes round anticlockwise, one clockwise (|A_i| is
  // summed), from different start phases and centres (the start point is each loop's origin).
  constexpr int kM = 4000;
  const double a1 = 2.0, b1 = 0.5, a2 = 0.3, b2 = 1.1;
  const std::vector<std::vector<std::array<double, 2>>> paths = {
      ellipse(5.0, 5.0, a1, b1, 0.3, 2.0 * kPi, kM),
      ellipse(14.0, 13.0, a2, b2, 2.0, -2.0 * kPi, kM)};
  detail::Dynamics dynamics(free_disks({{paths[0][0][0], paths[0][0][1], 0.0, 0.0},
                                        {paths[1][0][0], paths[1][0][1], 0.0, 0.0}}),
                            detail::ContactCoefficients{}, detail::kNeighbourSkin);
  follow(dynamics, paths, 0.05);
  const detail::CycleDisplacements result = detail::cycle_displacements(dynamics);
  const double polygon = 0.5 * kM * std::sin(2.0 * kPi / kM) * (a1 * b1 + a2 * b2) / 2.0;
  const double exact = kPi * (a1 * b1 + a2 * b2) / 2.0;
  std::printf("measured ellipse loop area %.15g, polygon %.15g, pi a b %.15g\n", result.loop_area,
              polygon, exact);
  EXPECT_NEAR(result.loop_area, polygon, 1e-12 * polygon);
  EXPECT_NEAR(result.loop_area, exact, 1e-6 * exact);
  EXPECT_LT(result.dr, 1e-12);  // back at the start
}

TEST(LoopArea, OpenLoopsAreClosedByTheStraightSegmentWhateverTheOrigin) {
  // Three quarters of an ellipse, from angle t0: with the chord back to the start it encloses
  // (a b / 2)(M sin(sweep / M) - sin(sweep)) (the affine image of a circular segment's
  // polygon). The same arc placed elsewhere in the box (and across its x and y boundaries)
  // gives the same area: the sums run relative to the cycle's start and the closing segment
  // makes the result independent of the origin even though the loop does not close.
  constexpr int kM = 3000;
  const double a = 1.5, b = 0.8, sweep = 1.5 * kPi;
  const double expected = 0.5 * a * b * (kM * std::sin(sweep / kM) - std::sin(sweep));
  for (auto [x, y] : {std::pair{6.0, 6.0}, std::pair{19.5, 19.7}, std::pair{-37.0, 52.0}}) {
    SCOPED_TRACE(testing::Message() << "centre " << x << " " << y);
    const std::vector<std::vector<std::array<double, 2>>> paths = {
        ellipse(x, y, a, b, 0.7, sweep, kM)};
    detail::Dynamics dynamics(
        free_disks({{paths[0][0][0], paths[0][0][1], 0.0, 0.0}, {x + 10.0, y + 10.0, 0.0, 0.0}}),
        detail::ContactCoefficients{}, detail::kNeighbourSkin);
    follow(dynamics, {paths[0], std::vector<std::array<double, 2>>(kM + 1, {x + 10.0, y + 10.0})},
           0.05);
    const detail::CycleDisplacements result = detail::cycle_displacements(dynamics);
    // Disk 1 stands still: A_1 = 0, dr_1 = 0, so the means are half of disk 0's.
    EXPECT_NEAR(2.0 * result.loop_area, expected, 1e-10 * expected);
    const double chord =
        std::hypot(paths[0][kM][0] - paths[0][0][0], paths[0][kM][1] - paths[0][0][1]);
    EXPECT_NEAR(2.0 * result.dr, chord, 1e-10);
  }
}

TEST(Displacements, RobustDrRemovesTheTranslationAndIgnoresAFewOutliers) {
  // Disks on straight paths with given displacements over the cycle. dr_robust is the median of
  // |d_i - m|, m the componentwise median of the d_i.
  constexpr int kM = 200;
  auto straight = [](double x, double y, double dx, double dy) {
    std::vector<std::array<double, 2>> path;
    for (int k = 0; k <= kM; ++k) path.push_back({x + dx * k / kM, y + dy * k / kM});
    return path;
  };
  // Odd count: four disks translate together by (0.3, -0.2), one (a rattler) flies by (2, 1).
  // m = (0.3, -0.2), so |d_i - m| is 0 for four of five: dr_robust = 0, while the mean dr is
  // the rattler's share plus the translation.
  {
    std::vector<std::vector<std::array<double, 2>>> paths;
    std::vector<std::array<double, 4>> disks;
    for (int i = 0; i < 5; ++i) {
      const double dx = i == 4 ? 2.0 : 0.3, dy = i == 4 ? 1.0 : -0.2;
      paths.push_back(straight(2.0 + 3.5 * i, 3.0 + 3.0 * i, dx, dy));
      disks.push_back({paths.back()[0][0], paths.back()[0][1], 0.0, 0.0});
    }
    detail::Dynamics dynamics(free_disks(disks), detail::ContactCoefficients{},
                              detail::kNeighbourSkin);
    follow(dynamics, paths, 0.05);
    const detail::CycleDisplacements result = detail::cycle_displacements(dynamics);
    EXPECT_NEAR(result.dr, (4.0 * std::hypot(0.3, 0.2) + std::hypot(2.0, 1.0)) / 5.0, 1e-12);
    EXPECT_NEAR(result.dr_robust, 0.0, 1e-12);
  }
  // Even count: displacements (0, 0), (0, 0), (1, 0), (3, 0): m = (0.5, 0), |d_i - m| = 0.5,
  // 0.5, 0.5, 2.5, whose median is 0.5 (the mean of the two middle values).
  {
    std::vector<std::vector<std::array<double, 2>>> paths;
    std::vector<std::array<double, 4>> disks;
    const double shifts[] = {0.0, 0.0, 1.0, 3.0};
    for (int i = 0; i < 4; ++i) {
      paths.push_back(straight(3.0 + 4.0 * i, 5.0 + 3.0 * i, shifts[i], 0.0));
      disks.push_back({paths.back()[0][0], paths.back()[0][1], 0.0, 0.0});
    }
    detail::Dynamics dynamics(free_disks(disks), detail::ContactCoefficients{},
                              detail::kNeighbourSkin);
    follow(dynamics, paths, 0.05);
    const detail::CycleDisplacements result = detail::cycle_displacements(dynamics);
    EXPECT_NEAR(result.dr, 1.0, 1e-12);
    EXPECT_NEAR(result.dr_robust, 0.5, 1e-12);
  }
  EXPECT_EQ(detail::median({5.0}), 5.0);
  EXPECT_EQ(detail::median({4.0, 1.0, 3.0, 2.0}), 2.5);
  EXPECT_EQ(detail::median({4.0, 1.0, 3.0}), 3.0);
}

// Free disks under SLLOD over whole cycles (integrator_test checks their path step by step):
// per cycle each moves by (v_x0 T, v_y T), and its loop (x~ = s against y) encloses
// A_i = -2 v_y^2 gamma0 T / omega once closed (without the closing segment it would be off by
// v_x0 v_y T^2 / 2).
contract::Params free_job(int cycles, int msd_reference_cycle) {
  contract::Params params;
  params.n_particles = 2;
  params.gamma0 = 0.1;
  params.omega = 1.0;
  params.cycles = cycles;
  params.msd_reference_cycle = msd_reference_cycle;
  return params;
}

TEST(Displacements, FreeDisksThroughBothWrapsGiveTheAnalyticDrAndLoopArea) {
  const double vx = 0.3, vy = 0.45;
  const contract::Params params = free_job(4, 0);
  const double period = 2.0 * kPi / params.omega;
  const double step = std::hypot(vx, vy) * period;  // 3.4 per cycle: both wraps in 4 cycles
  const double area = 2.0 * vy * vy * params.gamma0 * period / params.omega;
  std::vector<double> unshifted;  // loop areas of the first run
  for (double shift : {0.0, 7.3}) {
    SCOPED_TRACE(testing::Message() << "origin shifted by " << shift);
    // Same velocities: the disks keep their sheared separation and never meet.
    Simulation simulation(params, free_disks({{17.0 + shift, 18.0 - shift, vx, vy},
                                              {7.0 + shift, 8.0 - shift, vx, vy}}));
    ASSERT_EQ(simulation.run(), RunStatus::kFinished);
    const JobResult& result = simulation.result();
    for (const CycleObservables& c : result.cycles) {
      EXPECT_NEAR(c.dr, step, 1e-9 * step) << c.cycle;
      // The discrete path's trapezoid sum is exact to O((omega dt)^2): measured 1.55e-4.
      EXPECT_NEAR(c.loop_area_raw, area, 5e-4 * area) << c.cycle;
      EXPECT_DOUBLE_EQ(c.loop_area, c.loop_area_raw / (params.gamma0 * params.gamma0));
      if (shift == 0.0) {
        unshifted.push_back(c.loop_area_raw);
      } else {  // the same loops elsewhere: round-off only
        EXPECT_NEAR(c.loop_area_raw, unshifted[c.cycle - 1], 1e-12) << c.cycle;
      }
      EXPECT_NEAR(*c.msd, std::pow(c.cycle * step, 2), 1e-8 * std::pow(c.cycle * step, 2));
    }
    std::printf("measured free-disk dr %.12g (exact %.12g), loop area %.12g (exact %.12g)\n",
                result.cycles.back().dr, step, result.cycles.back().loop_area_raw, area);
    // Four cycles give no D: however large dr is, the phase is unknown, not irreversible.
    EXPECT_EQ(phase_verdict(result), contract::Verdict::kUnknown);
    EXPECT_FALSE(result.reversible);
  }
}

TEST(Diffusion, ScriptedMsdSeriesGivesSpecFormula) {
  // MSD(n) = n^2 + 3 n after the reference cycle n0 = 5: D = (MSD(100) - MSD(10)) / 360 read
  // from cycles n0 + 10 and n0 + 100 (one cycle off either way gives another number).
  const int n0 = 5;
  std::vector<CycleObservables> cycles;
  for (int c = 1; c <= n0 + 99; ++c) {
    CycleObservables observables;
    observables.cycle = c;
    if (c >= n0) observables.msd = std::pow(c - n0, 2) + 3.0 * (c - n0);
    cycles.push_back(observables);
  }
  EXPECT_FALSE(detail::diffusion_coefficient(cycles, n0).has_value());  // one cycle short
  cycles.push_back(cycles.back());
  cycles.back().cycle = n0 + 100;
  cycles.back().msd = 100.0 * 100.0 + 300.0;
  const std::optional<double> d = detail::diffusion_coefficient(cycles, n0);
  ASSERT_TRUE(d.has_value());
  EXPECT_DOUBLE_EQ(*d, (10300.0 - 130.0) / 360.0);
  // Longer runs read the same two cycles.
  cycles.push_back(cycles.back());
  cycles.back().msd = 1e9;
  EXPECT_DOUBLE_EQ(*detail::diffusion_coefficient(cycles, n0), (10300.0 - 130.0) / 360.0);
}

TEST(Verdict, ThresholdsAndTheUnknownCase) {
  JobResult result;
  result.dr_over_gamma0 = 0.0099;
  EXPECT_EQ(phase_verdict(result), contract::Verdict::kUnknown);  // no D: dr alone cannot settle it
  result.diffusion = 0.99e-5;
  EXPECT_EQ(phase_verdict(result), contract::Verdict::kReversible);
  result.diffusion = 1.0e-5;
  EXPECT_EQ(phase_verdict(result), contract::Verdict::kIrreversible);
  result.dr_over_gamma0 = 0.01;
  result.diffusion = 0.0;
  EXPECT_EQ(phase_verdict(result), contract::Verdict::kIrreversible);
  result.dr_over_gamma0 = 0.5;  // a start-up transient's dr, without D
  result.diffusion.reset();
  EXPECT_EQ(phase_verdict(result),
            contract::Verdict::kUnknown);  // a large dr alone settles nothing
  EXPECT_STREQ(to_string(contract::Verdict::kUnknown), "unknown");
  EXPECT_STREQ(to_string(contract::Verdict::kReversible), "reversible");
  EXPECT_STREQ(to_string(contract::Verdict::kIrreversible), "irreversible");
}

TEST(Verdict, SlowFreeDisksAroundTheDiffusionThreshold) {
  // Free disks drifting by delta per cycle: dr / gamma0 = delta / 0.1 < 0.01, and over
  // n0 + 100 cycles MSD(n) = (n delta)^2 gives D = 27.5 delta^2. Around D = 1e-5 the run decides
  // by D; one cycle short of n0 + 100 it has no D and the verdict is unknown.
  const int n0 = 1;
  const double period = 2.0 * kPi;
  for (double d : {0.5e-5, 2e-5}) {
    const double delta = std::sqrt(d / 27.5);
    const double v = delta / period;
    for (int cycles : {n0 + 99, n0 + 100}) {
      SCOPED_TRACE(testing::Message() << "D " << d << ", cycles " << cycles);
      Simulation simulation(free_job(cycles, n0),
                            free_disks({{3.0, 4.0, v, 0.0}, {13.0, 14.0, v, 0.0}}));
      ASSERT_EQ(simulation.run(), RunStatus::kFinished);
      const JobResult& result = simulation.result();
      EXPECT_NEAR(result.dr_over_gamma0, delta / 0.1, 1e-9);
      if (cycles == n0 + 99) {
        EXPECT_FALSE(result.diffusion.has_value());
        EXPECT_EQ(phase_verdict(result), contract::Verdict::kUnknown);
        EXPECT_FALSE(result.reversible);  // reversible only when the verdict is
      } else {
        ASSERT_TRUE(result.diffusion.has_value());
        EXPECT_NEAR(*result.diffusion, d, 1e-6 * d);
        EXPECT_EQ(phase_verdict(result),
                  d < 1e-5 ? contract::Verdict::kReversible : contract::Verdict::kIrreversible);
        EXPECT_EQ(result.reversible, d < 1e-5);
      }
    }
  }
}

}  // namespace
}  // namespace granrheo::engine
