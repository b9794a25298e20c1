// The fast force path (Verlet list in sheared coordinates, neighbour_list.cc, and the force
// loops) against the O(N^2) reference that follows SPEC.md literally (reference_forces.cc),
// field by field; neighbour lists that stay valid under a changing Lees–Edwards offset; image
// independence; the affinely sheared crystal's analytic stress; Newton's third law.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "engine/src/dynamics.h"
#include "engine/src/dynamics_loops.h"
#include "engine/src/preparation.h"
#include "engine/src/random.h"
#include "engine/src/reference_forces.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"
#include "tests/engine/dynamics_support.h"

namespace granrheo::engine::detail {
namespace {

// Stated tolerance of fast vs reference: the reference transcribes the contact laws on its
// own, so they differ by the order of the operations within a contact and of the force sums
// and by the minimum-image arithmetic (unwrapped sheared coordinates vs wrapped lab ones):
// round-off on O(1) numbers.
constexpr double kTolerance = 1e-11;

// The Dynamics state as SPEC.md's lab-frame system, with every listed pair's u_t.
ReferenceSystem reference_of(const Dynamics& dynamics, double gamma, double gdot, double dt) {
  ReferenceSystem system;
  const int n = dynamics.size();
  system.box_length = dynamics.box_length();
  system.gamma = gamma;
  system.gdot = gdot;
  system.dt = dt;
  for (std::vector<double>* v :
       {&system.x, &system.y, &system.vx, &system.vy, &system.spin, &system.diameter}) {
    v->assign(n, 0.0);
  }
  for (int k = 0; k < n; ++k) {
    const int particle = dynamics.particle_id(k);
    system.x[particle] = dynamics.position_s(k) + gamma * dynamics.position_y(k);
    system.y[particle] = dynamics.position_y(k);
    system.vx[particle] = dynamics.velocity_x(k);
    system.vy[particle] = dynamics.velocity_y(k);
    system.spin[particle] = dynamics.spin_of(k);
    system.diameter[particle] = dynamics.diameter_of(k);
  }
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      const double ut = dynamics.tangential_displacement(a, b);
      if (ut != 0.0) system.tangential_displacement[{a, b}] = ut;
    }
  }
  return system;
}

// Compares one force evaluation of both paths; `dynamics` is evaluated in place.
void expect_same_forces(Dynamics& dynamics, double gamma, double gdot, double dt) {
  ReferenceSystem system = reference_of(dynamics, gamma, gdot, dt);
  const ReferenceForces reference = compute_reference_forces(dynamics.coefficients(), system);
  const ForceTotals totals = dynamics.compute_forces(gamma, gdot, dt);
  const int n = dynamics.size();
  for (int k = 0; k < n; ++k) {
    const int particle = dynamics.particle_id(k);
    EXPECT_NEAR(dynamics.force_x(k), reference.fx[particle], kTolerance) << "particle " << particle;
    EXPECT_NEAR(dynamics.force_y(k), reference.fy[particle], kTolerance) << "particle " << particle;
    if (dynamics.coefficients().frictional()) {
      EXPECT_NEAR(dynamics.torque_on(k), reference.torque[particle], kTolerance);
    }
  }
  EXPECT_EQ(totals.contacts, reference.contacts);
  EXPECT_EQ(totals.sliding_contacts, reference.sliding_contacts);
  EXPECT_NEAR(totals.virial_xy, reference.virial_xy, kTolerance * n);
  EXPECT_NEAR(totals.virial_trace, reference.virial_trace, kTolerance * n);
  EXPECT_NEAR(totals.spring_energy, reference.spring_energy, kTolerance * n);
  EXPECT_NEAR(totals.frozen_loss, reference.frozen_loss, kTolerance * n);
  // Histories after the evaluation, pair by pair (ids).
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      auto found = system.tangential_displacement.find({a, b});
      const double expected = found == system.tangential_displacement.end() ? 0.0 : found->second;
      EXPECT_NEAR(dynamics.tangential_displacement(a, b), expected, kTolerance)
          << "pair " << a << " " << b;
    }
  }
}

TEST(FastVsReference, RandomShearedSystemsFieldByField) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    for (contract::ContactLaw law : {contract::ContactLaw::kPaper, contract::ContactLaw::kLammps}) {
      for (double mu : {0.0, 0.3, 10.0}) {
        const double gamma = 0.37 * (static_cast<double>(seed) - 2.0);
        Dynamics dynamics = random_system(120, mu, law, gamma, seed);
        SCOPED_TRACE(testing::Message()
                     << "seed " << seed << " mu " << mu << " law " << static_cast<int>(law));
        expect_same_forces(dynamics, gamma, 0.03, 0.05);
      }
    }
  }
}

TEST(FastVsReference, ListStaysValidThroughAStrongShearCycle) {
  // gamma0 = 0.4: the offset sweeps 1.6 L per cycle and particles rearrange; every 97 steps
  // (so the checks fall at all phases) the fast path must still find every contact.
  contract::Params params;
  params.n_particles = 64;
  params.mu = 0.5;
  params.preparation.relax_max_steps = 200000;
  const Packing packing = prepare_packing(params);
  Dynamics dynamics(packing, ContactCoefficients::from(params), kNeighbourSkin);
  const double dt = 0.05, omega = 0.05, gamma0 = 0.4;
  auto gamma_at = [&](double t) { return gamma0 * std::sin(omega * t); };
  auto gdot_at = [&](double t) { return gamma0 * omega * std::cos(omega * t); };
  dynamics.initialize(0.0, gdot_at(0.0), dt);
  const int steps = static_cast<int>(2.0 * std::numbers::pi / omega / dt);
  const int64_t builds_before = dynamics.neighbour_builds();
  for (int k = 1; k <= steps; ++k) {
    const double t = k * dt;
    dynamics.step(dt, gamma_at(t - 0.5 * dt), gamma_at(t), gdot_at(t));
    if (k % 97 == 0) {
      SCOPED_TRACE(testing::Message() << "step " << k);
      expect_same_forces(dynamics, gamma_at(t), gdot_at(t), 0.0);
    }
  }
  EXPECT_GT(dynamics.neighbour_builds() - builds_before, 10);
}

TEST(FastVsReference, ShearAloneBringsPairsIntoContact) {
  // Two disks at rest, beyond the list's reach at gamma = 0 (|r| = 1.346 > d + skin), that the
  // affine deformation alone brings into contact (at gamma = -1, |r| = 0.90): no particle moves
  // in sheared coordinates, so only the offset term of the rebuild test can catch it; once in
  // contact, across the y boundary too.
  // j sits 0.5 above i: inside the box, then across the y boundary.
  for (double yi : {5.0, 9.8}) {
    Packing packing;
    packing.box_length = 10.0;
    packing.x = {2.0, 3.25};
    packing.y = {yi, std::fmod(yi + 0.5, 10.0)};
    packing.vx = {0.0, 0.0};
    packing.vy = {0.0, 0.0};
    packing.spin = {0.0, 0.0};
    packing.diameter = {1.0, 1.0};
    ContactCoefficients coefficients;
    coefficients.mu = 0.0;
    Dynamics dynamics(packing, coefficients, kNeighbourSkin);
    dynamics.initialize(0.0, 0.0, 0.05);
    int contacts_seen = 0;
    for (int k = 1; k <= 200; ++k) {
      const double gamma = -0.005 * k;
      dynamics.step(0.05, gamma + 0.0025, gamma, -0.1);
      ReferenceSystem system = reference_of(dynamics, gamma, -0.1, 0.05);
      const ReferenceForces reference = compute_reference_forces(coefficients, system);
      ASSERT_EQ(dynamics.totals().contacts, reference.contacts) << "gamma " << gamma;
      contacts_seen += static_cast<int>(reference.contacts);
    }
    EXPECT_GT(contacts_seen, 0);
  }
}

TEST(LeesEdwards, PairAcrossTheShearedBoundaryFeelsTheSameForce) {
  const double length = 10.0, gamma = 0.3, gdot = 0.02;
  const double rx = 0.55, ry = 0.62;  // r_ij = r_i - r_j, touching (|r| < 1)
  ContactCoefficients coefficients;
  coefficients.mu = 0.5;
  auto forces_for = [&](double xi, double yi) {
    // j sits at r_i - r_ij; put it into the box through the Lees–Edwards image rule.
    double xj = xi - rx;
    double yj = yi - ry;
    if (yj < 0.0) {
      yj += length;
      xj += gamma * length;
    }
    xj -= length * std::floor(xj / length);
    Packing packing;
    packing.box_length = length;
    packing.x = {xi, xj};
    packing.y = {yi, yj};
    packing.vx = {0.01, -0.02};
    packing.vy = {0.005, 0.01};
    packing.spin = {0.03, -0.01};
    packing.diameter = {1.0, 1.0};
    Dynamics dynamics(packing, coefficients, kNeighbourSkin);
    for (int k = 0; k < 2; ++k) {
      dynamics.set_position(k, dynamics.position_s(k) - gamma * dynamics.position_y(k),
                            dynamics.position_y(k));
    }
    dynamics.set_tangential_displacement(0, 1, 0.0);
    dynamics.compute_forces(gamma, gdot, 0.05);
    const int i = dynamics.slot(0);
    return std::vector<double>{dynamics.force_x(i), dynamics.force_y(i), dynamics.torque_on(i),
                               dynamics.tangential_displacement(0, 1)};
  };
  const std::vector<double> inside = forces_for(5.0, 5.0);
  const std::vector<double> across = forces_for(5.0, 0.2);
  ASSERT_NE(inside[0], 0.0);
  for (int k = 0; k < 4; ++k) EXPECT_NEAR(inside[k], across[k], 1e-14) << k;
}

TEST(LeesEdwards, ReferenceDoesNotDependOnTheImage) {
  Dynamics dynamics = random_system(60, 0.5, contract::ContactLaw::kPaper, 0.2, 7);
  ReferenceSystem base = reference_of(dynamics, 0.2, 0.01, 0.05);
  ReferenceSystem moved = base;
  // Move every other particle by (a + b gamma) L in x and b L in y.
  for (size_t i = 0; i < moved.x.size(); i += 2) {
    const double a = static_cast<double>(i % 3) - 1.0;
    const double b = static_cast<double>(i % 5) - 2.0;
    moved.x[i] += (a + b * moved.gamma) * moved.box_length;
    moved.y[i] += b * moved.box_length;
  }
  const ReferenceForces f1 = compute_reference_forces(dynamics.coefficients(), base);
  const ReferenceForces f2 = compute_reference_forces(dynamics.coefficients(), moved);
  ASSERT_GT(f1.contacts, 0);
  EXPECT_EQ(f1.contacts, f2.contacts);
  for (size_t i = 0; i < f1.fx.size(); ++i) {
    EXPECT_NEAR(f1.fx[i], f2.fx[i], 1e-12);
    EXPECT_NEAR(f1.fy[i], f2.fy[i], 1e-12);
    EXPECT_NEAR(f1.torque[i], f2.torque[i], 1e-12);
  }
}

TEST(Crystal, AffinelyShearedSquareLatticeGivesTheAnalyticStress) {
  // n x n disks of diameter 1 at spacing a < 1 (each touches its four neighbours), sheared
  // affinely by gamma through the Lees–Edwards boundary. Bonds along x keep length a; bonds
  // along y become (gamma a, a), length a sqrt(1 + gamma^2), force f = kn (1 - that).
  const int n = 8;
  const double a = 0.98;
  for (double gamma : {0.0, 0.02, -0.05}) {
    Packing packing;
    packing.box_length = n * a;
    for (int row = 0; row < n; ++row) {
      for (int col = 0; col < n; ++col) {
        packing.x.push_back((col + 0.5) * a);
        packing.y.push_back((row + 0.5) * a);
      }
    }
    const int count = n * n;
    packing.vx.assign(count, 0.0);
    packing.vy.assign(count, 0.0);
    packing.spin.assign(count, 0.0);
    packing.diameter.assign(count, 1.0);
    ContactCoefficients coefficients;
    coefficients.mu = 0.5;
    Dynamics dynamics(packing, coefficients, kNeighbourSkin);
    const ForceTotals totals = dynamics.compute_forces(gamma, 0.0, 0.0);
    const double length = packing.box_length;
    const double bond = a * std::sqrt(1.0 + gamma * gamma);
    const double f_y = coefficients.kn * (1.0 - bond);
    const double f_x = coefficients.kn * (1.0 - a);
    // SPEC.md: sigma = -(1/(2 L^2)) sum (x_ij F_y + y_ij F_x); per y bond 2 f gamma a^2 / |r|.
    const double sigma_expected =
        -(1.0 / (2.0 * length * length)) * count * 2.0 * f_y * gamma * a * a / bond;
    const double sigma = -totals.virial_xy / (2.0 * length * length);
    EXPECT_EQ(totals.contacts, 2 * count);
    EXPECT_NEAR(sigma, sigma_expected, 1e-15);
    EXPECT_NEAR(totals.virial_trace, count * (a * f_x + bond * f_y), 1e-12);
    // Force balance: every disk's neighbours cancel.
    for (int k = 0; k < count; ++k) {
      EXPECT_NEAR(dynamics.force_x(k), 0.0, 1e-15);
      EXPECT_NEAR(dynamics.force_y(k), 0.0, 1e-15);
    }
  }
}

// The AVX2 force loop (paper's law and mu = 0) must give exactly the scalar loop's numbers,
// so that workers with and without AVX2 agree bit for bit (SPEC.md "Determinism"), on steps
// with diagnostics (every third here) as on those without. Random overlapping systems with
// random u_t exercise sticking, sliding and opening contacts; pairs with coincident centres
// exercise the scalar fallback (the vector lanes alone would give them NaN normals).
TEST(VectorKernel, StepsAreBitIdenticalToTheScalarLoop) {
  if (!vector_kernel_available()) {
    GTEST_SKIP() << "no AVX2 loop here (a CPU without AVX2, or GRANRHEO_SCALAR_KERNEL set)";
  }
  for (double mu : {0.0, 0.05, 0.5, 10.0}) {
    SCOPED_TRACE(testing::Message() << "mu " << mu);
    Dynamics scalar = random_system(150, mu, contract::ContactLaw::kPaper, 0.1, 5);
    // Particles 2k + 1 onto particle 2k's centre, moving with it, so that they still coincide
    // when the first step evaluates the forces (ten pairs: some fall in full groups of eight).
    for (int k = 0; k < 10; ++k) {
      const int a = scalar.slot(2 * k);
      const int b = scalar.slot(2 * k + 1);
      scalar.set_position(b, scalar.position_s(a), scalar.position_y(a));
      scalar.set_velocity(b, scalar.velocity_x(a), scalar.velocity_y(a), scalar.spin_of(b));
      scalar.set_acceleration(b, scalar.acceleration_x(a), scalar.acceleration_y(a));
    }
    Dynamics vector = scalar;
    scalar.use_vector_kernel = false;
    vector.use_vector_kernel = true;
    double sliding = 0.0, frozen = 0.0;
    int64_t sliding_contacts = 0;
    const double dt = 0.02;
    for (int k = 1; k <= 200; ++k) {
      const double gamma_mid = 0.1 + 0.01 * std::sin(0.05 * (k - 0.5));
      const double gamma_end = 0.1 + 0.01 * std::sin(0.05 * k);
      const double gdot = 0.01 * 0.05 / dt * std::cos(0.05 * k);
      const bool diagnostics = k % 3 == 0;
      const ForceTotals a = scalar.step(dt, gamma_mid, gamma_end, gdot, diagnostics);
      const ForceTotals b = vector.step(dt, gamma_mid, gamma_end, gdot, diagnostics);
      ASSERT_EQ(a.has_diagnostics, diagnostics) << "step " << k;
      ASSERT_EQ(b.has_diagnostics, diagnostics) << "step " << k;
      ASSERT_EQ(a.virial_trace, b.virial_trace) << "step " << k;
      ASSERT_EQ(a.spring_energy, b.spring_energy) << "step " << k;
      ASSERT_EQ(a.max_overlap_ratio, b.max_overlap_ratio) << "step " << k;
      ASSERT_EQ(a.contacts, b.contacts) << "step " << k;
      ASSERT_EQ(a.sliding_contacts, b.sliding_contacts) << "step " << k;
      sliding_contacts += a.sliding_contacts;
      if (diagnostics) {
        ASSERT_GT(a.contacts, 0) << "step " << k;
        ASSERT_GT(a.spring_energy, 0.0) << "step " << k;
      }
      ASSERT_EQ(a.virial_xy, b.virial_xy) << "step " << k;
      ASSERT_EQ(a.normal_dashpot_loss, b.normal_dashpot_loss) << "step " << k;
      ASSERT_EQ(a.tangential_dashpot_loss, b.tangential_dashpot_loss) << "step " << k;
      ASSERT_EQ(a.sliding_loss, b.sliding_loss) << "step " << k;
      ASSERT_EQ(a.frozen_loss, b.frozen_loss) << "step " << k;
      ASSERT_TRUE(std::isfinite(b.virial_xy)) << "step " << k;
      sliding += a.sliding_loss;
      frozen += a.frozen_loss;
    }
    expect_same_state(scalar, vector);
    if (mu > 0.0) {
      // The states the comparison must cover did occur.
      EXPECT_GT(sliding, 0.0);
      EXPECT_GT(frozen, 0.0);
      EXPECT_GT(sliding_contacts, 0);
    }
  }
}

// Without the dissipation booking (Dynamics::book_dissipation off, a job without
// protocol.dissipation_channels) the loops skip the channels' sums and nothing else: forces,
// torques, positions, velocities, spins, contact histories and the stress stay the same bits,
// under both laws, in the scalar loop (diagnostics steps and the LAMMPS law) and the AVX2 one,
// and the channels' losses stay 0.
TEST(DissipationBooking, OffChangesNothingButTheChannels) {
  for (contract::ContactLaw law : {contract::ContactLaw::kPaper, contract::ContactLaw::kLammps}) {
    for (double mu : {0.0, 0.5, 10.0}) {
      for (bool vector_loop : {false, true}) {
        SCOPED_TRACE(testing::Message() << "law " << contract::to_string(law) << " mu " << mu
                                        << (vector_loop ? " AVX2 loop" : " scalar loop"));
        Dynamics booked = random_system(150, mu, law, 0.1, 7);
        booked.use_vector_kernel = vector_loop && vector_kernel_available();
        Dynamics plain = booked;
        plain.book_dissipation = false;
        double sliding = 0.0;
        const double dt = 0.02;
        for (int k = 1; k <= 200; ++k) {
          const double gamma_mid = 0.1 + 0.01 * std::sin(0.05 * (k - 0.5));
          const double gamma_end = 0.1 + 0.01 * std::sin(0.05 * k);
          const double gdot = 0.01 * 0.05 / dt * std::cos(0.05 * k);
          const bool diagnostics = k % 16 == 0;
          const ForceTotals a = booked.step(dt, gamma_mid, gamma_end, gdot, diagnostics);
          const ForceTotals b = plain.step(dt, gamma_mid, gamma_end, gdot, diagnostics);
          ASSERT_EQ(a.virial_xy, b.virial_xy) << "step " << k;
          ASSERT_EQ(a.virial_trace, b.virial_trace) << "step " << k;
          ASSERT_EQ(a.spring_energy, b.spring_energy) << "step " << k;
          ASSERT_EQ(a.sliding_contacts, b.sliding_contacts) << "step " << k;
          ASSERT_EQ(booked.kinetic_energy(), plain.kinetic_energy()) << "step " << k;
          for (double loss :
               {b.normal_dashpot_loss, b.tangential_dashpot_loss, b.sliding_loss, b.frozen_loss}) {
            ASSERT_EQ(loss, 0.0) << "step " << k;
          }
          sliding += a.sliding_loss + a.frozen_loss;
        }
        expect_same_state(booked, plain);
        // The booked run's sliding and opening channels were at work (the LAMMPS law's
        // sliding channel nets its spring resets, so its sign is either).
        if (mu > 0.0) {
          EXPECT_NE(sliding, 0.0);
        }
      }
    }
  }
}

TEST(Conservation, NewtonsThirdLawAndZeroMomentumUnderShear) {
  Dynamics dynamics = random_system(100, 0.5, contract::ContactLaw::kPaper, 0.0, 11);
  // Remove the random system's mean momentum, then shear it for a while.
  double px = 0.0, py = 0.0, total_mass = 0.0;
  for (int k = 0; k < dynamics.size(); ++k) {
    px += dynamics.mass_of(k) * dynamics.velocity_x(k);
    py += dynamics.mass_of(k) * dynamics.velocity_y(k);
    total_mass += dynamics.mass_of(k);
  }
  for (int k = 0; k < dynamics.size(); ++k) {
    dynamics.set_velocity(k, dynamics.velocity_x(k) - px / total_mass,
                          dynamics.velocity_y(k) - py / total_mass, dynamics.spin_of(k));
  }
  const double dt = 0.02, omega = 0.1, gamma0 = 0.1;
  dynamics.initialize(0.0, gamma0 * omega, dt);
  for (int k = 1; k <= 2000; ++k) {
    const double t = k * dt;
    dynamics.step(dt, gamma0 * std::sin(omega * (t - 0.5 * dt)), gamma0 * std::sin(omega * t),
                  gamma0 * omega * std::cos(omega * t));
    double fx = 0.0, fy = 0.0;
    px = py = 0.0;
    for (int i = 0; i < dynamics.size(); ++i) {
      fx += dynamics.force_x(i);
      fy += dynamics.force_y(i);
      px += dynamics.mass_of(i) * dynamics.velocity_x(i);
      py += dynamics.mass_of(i) * dynamics.velocity_y(i);
    }
    ASSERT_NEAR(fx, 0.0, 1e-12);
    ASSERT_NEAR(fy, 0.0, 1e-12);
    ASSERT_NEAR(px, 0.0, 1e-12);
    ASSERT_NEAR(py, 0.0, 1e-12);
  }
}

// The list stores each entry's image shift as whole box lengths in 16 bits: a pair seen across
// 30000 boxes of unwrapped coordinates still gets its exact contact force, and one 40000
// boxes apart (a blow-up) fails the evaluation with kDiverged naming both particles.
TEST(ImageShifts, FarImagesAreExactAndTooFarOnesFailByName) {
  auto pair_at = [](double boxes) {
    Packing packing;
    packing.box_length = 10.0;
    packing.diameter = {1.0, 1.0};
    packing.x = {1.0, 1.9 + boxes * packing.box_length};
    packing.y = {5.0, 5.0};
    packing.vx = packing.vy = packing.spin = {0.0, 0.0};
    return Dynamics(packing, ContactCoefficients(), kNeighbourSkin);
  };
  for (double boxes : {0.0, -30000.0, 30000.0}) {
    SCOPED_TRACE(testing::Message() << boxes << " boxes");
    Dynamics dynamics = pair_at(boxes);
    const ForceTotals totals = dynamics.compute_forces(0.0, 0.0, 0.0);
    EXPECT_EQ(totals.contacts, 1);
    // kn (d - r) pushes particle 0 (the left one) to -x.
    const double expected = -ContactCoefficients().kn * (1.0 - 0.9);
    EXPECT_NEAR(dynamics.force_x(dynamics.slot(0)), expected, 1e-8 * std::fabs(expected));
  }
  for (double boxes : {-40000.0, 40000.0}) {
    Dynamics dynamics = pair_at(boxes);
    try {
      dynamics.compute_forces(0.0, 0.0, 0.0);
      ADD_FAILURE() << boxes << " boxes apart did not fail";
    } catch (const EngineError& error) {
      EXPECT_EQ(error.code(), ErrorCode::kDiverged);
      EXPECT_NE(std::string(error.what()).find("particles 0 and 1"), std::string::npos)
          << error.what();
    }
  }
}

// The rebuild finds a candidate pair's nearest image with nearest_image() (comparisons with
// half the box) instead of d - length * round(d / length): the same bits for every difference
// of two wrapped coordinates, checked at the edges (+-length / 2 and its neighbours, zero,
// +-the largest difference) and at random, in boxes whose half is a power of two and in
// others.
TEST(ImageShifts, NearestImageIsTheRoundedFormBitForBit) {
  auto rounded = [](double d, double length) { return d - length * std::round(d / length); };
  auto same_bits = [](double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; };
  std::mt19937_64 rng(7);
  int checked = 0;
  for (double length : {1.0, 2.0, 10.0, 31.7, 33.0, 61.234567, 122.5, 250.0, 1024.0, 3.3e3}) {
    const double half = 0.5 * length;
    std::vector<double> edges = {
        0.0, -0.0, half, -half, std::nextafter(length, 0.0), -std::nextafter(length, 0.0)};
    for (double at : {half, -half}) {
      double below = at, above = at;
      for (int k = 0; k < 8; ++k) {
        below = std::nextafter(below, -length);
        above = std::nextafter(above, length);
        edges.push_back(below);
        edges.push_back(above);
      }
    }
    std::uniform_real_distribution<double> coordinate(0.0, length);
    for (int k = 0; k < 20000; ++k) {
      const double a = wrap(coordinate(rng), length);
      const double b = wrap(coordinate(rng), length);
      edges.push_back(a - b);
    }
    for (double d : edges) {
      ASSERT_TRUE(same_bits(nearest_image(d, length), rounded(d, length)))
          << "d " << d << " length " << length << ": " << nearest_image(d, length) << " against "
          << rounded(d, length);
      ++checked;
    }
  }
  EXPECT_GT(checked, 200000);
}

}  // namespace
}  // namespace granrheo::engine::detail
