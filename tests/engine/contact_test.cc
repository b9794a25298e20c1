// The contact law alone and two-disk dynamics: restitution coefficients and their convergence
// in dt, stick below and slip above mu F_el (= mu kn |u_n|, whatever the normal dashpot) with
// the spring frozen while sliding, the spin term of v_t (rolling without slip loads no
// spring), the LAMMPS variant's reset, coincident centres,
// and Newton's third law for forces and torques.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "engine/src/contact_law.h"
#include "engine/src/dynamics.h"

namespace granrheo::engine::detail {
namespace {

// Head-on collision of two disks touching at t = 0 (so every dt sees the contact start on a
// step), approaching at relative speed 1, no friction. Returns the restitution coefficient.
double restitution(double d_small, double dt) {
  Packing packing;
  packing.box_length = 20.0;
  const double contact = 0.5 * (1.0 + d_small);
  packing.x = {5.0, 5.0 + contact};
  packing.y = {10.0, 10.0};
  const double m1 = 1.0;
  const double m2 = d_small * d_small;
  // Zero total momentum, relative velocity 1.
  packing.vx = {m2 / (m1 + m2), -m1 / (m1 + m2)};
  packing.vy = {0.0, 0.0};
  packing.spin = {0.0, 0.0};
  packing.diameter = {1.0, d_small};
  ContactCoefficients coefficients;
  coefficients.mu = 0.0;
  Dynamics dynamics(packing, coefficients, kNeighbourSkin);
  dynamics.initialize(0.0, 0.0, dt);
  const int steps = static_cast<int>(std::ceil(20.0 / dt));
  for (int k = 0; k < steps; ++k) dynamics.step(dt, 0.0, 0.0, 0.0);
  const int a = dynamics.slot(0);
  const int b = dynamics.slot(1);
  return -(dynamics.velocity_x(a) - dynamics.velocity_x(b));
}

// The scheme is first order for damped motion (the dashpot sees the half-step velocity), so
// error / dt must stay in a band as dt shrinks 32-fold. The band's width is the noise of where
// the contact's end falls between two steps. Measured (docs/engine.md): error / dt is
// 0.064 .. 0.109 for d0-d0 and 0.059 .. 0.073 for d0-d0/1.4 over dt = 0.05 .. 0.0015625.
void expect_first_order(double d_small, double exact, double low, double high) {
  double error = 0.0;
  for (double dt : {0.05, 0.025, 0.0125, 0.00625, 0.003125, 0.0015625}) {
    const double e = restitution(d_small, dt);
    error = std::fabs(e - exact);
    std::printf("measured restitution d %.4g: dt %-9g e %.6g error/dt %.3g\n", d_small, dt, e,
                error / dt);
    EXPECT_GT(error / dt, low) << "dt " << dt;
    EXPECT_LT(error / dt, high) << "dt " << dt;
  }
}

TEST(Restitution, LargeLargeConvergesToExpMinusPi) {
  const double exact = std::exp(-std::numbers::pi);
  EXPECT_NEAR(restitution(1.0, 0.05), 0.040, 0.0005);  // LAMMPS's value at dt = 0.05 (SPEC.md)
  expect_first_order(1.0, exact, 0.05, 0.13);
}

TEST(Restitution, LargeSmallConvergesTo0p00499) {
  // Analytic: gamma = eta / (2 m_eff), w = sqrt(kn / m_eff - gamma^2), e = exp(-pi gamma / w).
  const double m_eff = 1.0 * (1.0 / 1.96) / (1.0 + 1.0 / 1.96);
  const double gamma = 1.0 / (2.0 * m_eff);
  const double exact = std::exp(-std::numbers::pi * gamma / std::sqrt(1.0 / m_eff - gamma * gamma));
  EXPECT_NEAR(exact, 0.00499, 5e-6);
  expect_first_order(1.0 / 1.4, exact, 0.05, 0.085);
}

// A static pair overlapping by 0.01 along x with a given u_t and tangential velocity.
ContactResult static_contact(const ContactCoefficients& c, double& ut, double vt) {
  const double dx = 0.99;
  // Relative velocity along t = (0, 1) is v_y.
  return evaluate_contact<true, contract::ContactLaw::kPaper>(c, dx, 0.0, dx * dx, 1.0, 0.0, vt,
                                                              1.0, 1.0, 0.0, 0.0, 1.0, 0.05, ut);
}

TEST(StickSlip, SticksBelowCoulombAndSlidesAbove) {
  ContactCoefficients c;
  c.mu = 0.5;
  const double elastic = c.kn * 0.01;
  // Spring force below mu F_el: sticking, F_t = -kt u_t, u_t advances by v_t dt.
  double ut = 0.9 * c.mu * elastic / c.kt;
  const double before = ut;
  ContactResult stick = static_contact(c, ut, 1e-4);
  EXPECT_FALSE(stick.sliding);
  EXPECT_NEAR(stick.fy, -(c.kt * before + c.eta_t * 1e-4), 1e-15);
  EXPECT_DOUBLE_EQ(ut, before + 1e-4 * 0.05);
  // Above: sliding, F_t = mu F_el sgn(F~) and u_t frozen.
  ut = 1.1 * c.mu * elastic / c.kt;
  const double frozen = ut;
  ContactResult slide = static_contact(c, ut, 1e-4);
  EXPECT_TRUE(slide.sliding);
  EXPECT_NEAR(slide.fy, -c.mu * elastic, 1e-15);
  EXPECT_EQ(ut, frozen);
  // The torque on each disk is -(d/2) F_t.
  EXPECT_NEAR(slide.torque_i, 0.5 * c.mu * elastic, 1e-15);
  EXPECT_NEAR(slide.torque_j, 0.5 * c.mu * elastic, 1e-15);
}

TEST(StickSlip, DrivenContactCapsAtCoulomb) {
  // Two pressed disks, one spun at a constant rate: the tangential force grows with the
  // spring and stops at mu F_el, where it slides.
  ContactCoefficients c;
  c.mu = 0.3;
  double ut = 0.0;
  double largest = 0.0;
  int sliding_steps = 0;
  for (int k = 0; k < 2000; ++k) {
    const double dx = 0.99;
    const ContactResult r = evaluate_contact<true, contract::ContactLaw::kPaper>(
        c, dx, 0.0, dx * dx, 1.0, 0.0, 0.0, 1.0, 1.0, 0.01, 0.0, 1.0, 0.05, ut);
    largest = std::max(largest, std::fabs(r.fy));
    sliding_steps += r.sliding ? 1 : 0;
  }
  EXPECT_NEAR(largest, c.mu * c.kn * 0.01, 1e-15);
  EXPECT_GT(sliding_steps, 1000);
}

// The paper's law on a pair overlapping by `overlap` along x (n = (1, 0), t = (0, 1)) with
// normal velocity vn (the normal dashpot is then -eta_n vn, so F_n != F_el) and tangential
// velocity vt. Overlaps are powers of two, so u_n = r - d_ij and the caps are exact.
ContactResult paper_contact(const ContactCoefficients& c, double overlap, double vn, double vt,
                            double& ut) {
  const double dx = 1.0 - overlap;
  return evaluate_contact<true, contract::ContactLaw::kPaper>(c, dx, 0.0, dx * dx, 1.0, vn, vt, 1.0,
                                                              1.0, 0.0, 0.0, 1.0, 0.05, ut);
}

TEST(StickSlip, PaperCapIsMuTimesTheElasticForceWhateverTheNormalDashpot) {
  // SPEC.md: the paper caps at mu F_el = mu kn |u_n|, not at mu |F_el + F_damp| as LAMMPS
  // does. With v_n != 0 the two caps differ by mu eta_n |v_n|; each trial force below lies
  // between them, so a law capping on the total normal force gets stick and slip backwards.
  ContactCoefficients c;
  c.mu = 0.5;
  const double overlap = 1.0 / 128;
  const double cap = c.mu * c.kn * overlap;
  const double vt = 1e-4;
  for (double vn : {-1.0 / 256, 1.0 / 256}) {  // approaching (F_n > F_el), separating (F_n < F_el)
    SCOPED_TRACE(testing::Message() << "v_n " << vn);
    const double total_cap = c.mu * std::fabs(c.kn * overlap - c.eta_n * vn);
    ASSERT_GT(std::fabs(total_cap - cap), 1e-3);
    const double between = 0.5 * (cap + total_cap);  // inside the band between the caps
    // Trial force -(kt u_t + eta_t v_t) = -between (slides in the paper iff between > cap).
    double ut = (between - c.eta_t * vt) / c.kt;
    const double before = ut;
    const ContactResult r = paper_contact(c, overlap, vn, vt, ut);
    const double fn = c.kn * overlap - c.eta_n * vn;
    EXPECT_EQ(r.fx, fn);  // the normal force itself does include the dashpot
    if (between > cap) {
      EXPECT_TRUE(r.sliding);
      EXPECT_EQ(r.fy, -cap);  // exactly mu kn |u_n|, sign of the trial force
      EXPECT_EQ(ut, before);  // frozen
    } else {
      EXPECT_FALSE(r.sliding);
      EXPECT_DOUBLE_EQ(r.fy, -between);
      EXPECT_DOUBLE_EQ(ut, before + vt * 0.05);
    }
    // Far above both caps, either sign: F_t = mu kn |u_n| sgn(F~) exactly.
    for (double sign : {1.0, -1.0}) {
      double far = sign * 10.0 * cap / c.kt;
      const ContactResult slide = paper_contact(c, overlap, vn, -sign * vt, far);
      EXPECT_TRUE(slide.sliding);
      EXPECT_EQ(slide.fy, -sign * cap);
      EXPECT_EQ(far, sign * 10.0 * cap / c.kt);
    }
  }
}

TEST(StickSlip, SpringStaysFrozenWhenTheNormalForceDrops) {
  // A sticking contact near its cap starts to slide when the overlap (and with it mu F_el)
  // halves while the pair separates. The paper freezes u_t: it is neither rescaled to the
  // new cap (Cundall–Strack) nor reset (LAMMPS), so when the overlap is restored and the
  // tangential motion stops, the contact sticks again with exactly the spring force it had.
  ContactCoefficients c;
  c.mu = 0.5;
  const double overlap = 1.0 / 128;
  double ut = 0.9 * c.mu * c.kn * overlap / c.kt;
  const double loaded = ut;
  const ContactResult squeezed = paper_contact(c, overlap, 0.0, 0.0, ut);
  ASSERT_FALSE(squeezed.sliding);
  EXPECT_EQ(squeezed.fy, -c.kt * loaded);
  EXPECT_EQ(ut, loaded);
  for (int k = 0; k < 3; ++k) {  // separating and still sliding tangentially
    const double smaller = std::ldexp(overlap, -1 - k);
    const ContactResult slide = paper_contact(c, smaller, 0.02, 1e-3, ut);
    EXPECT_TRUE(slide.sliding) << k;
    EXPECT_EQ(slide.fy, -c.mu * c.kn * smaller) << k;
    EXPECT_EQ(ut, loaded) << k;
  }
  const ContactResult again = paper_contact(c, overlap, 0.0, 0.0, ut);
  EXPECT_FALSE(again.sliding);
  EXPECT_EQ(again.fy, -c.kt * loaded);
  EXPECT_EQ(ut, loaded);
}

// A d0 disk i and a d0/1.4 disk j overlapping by 1/128 along x (n = (1, 0), t = (0, 1)), with
// relative velocity (0, dvy) and spins wi, wj, under either law.
ContactResult spinning_contact(const ContactCoefficients& c, double dvy, double wi, double wj,
                               double& ut) {
  const double dj = 1.0 / 1.4;
  const double dij = 0.5 * (1.0 + dj);
  const double dx = dij - 1.0 / 128;
  if (c.law == contract::ContactLaw::kPaper) {
    return evaluate_contact<true, contract::ContactLaw::kPaper>(c, dx, 0.0, dx * dx, dij, 0.0, dvy,
                                                                1.0, dj, wi, wj, 1.0, 0.05, ut);
  }
  return evaluate_contact<true, contract::ContactLaw::kLammps>(c, dx, 0.0, dx * dx, dij, 0.0, dvy,
                                                               1.0, dj, wi, wj, 1.0, 0.05, ut);
}

TEST(Rolling, WithoutSlipTheSpringHoldsAndSpinsAloneLoadIt) {
  // SPEC.md: v_t = (v_i - v_j) . t - (d_i w_i + d_j w_j)/2. A pair rolling without slip
  // ((v_i - v_j) . t equal to the spin term) has v_t = 0: u_t stays as it is and the
  // tangential force is the spring's alone, -kt u_t. Spins with no relative motion shear the
  // contact at v_t = -(d_i w_i + d_j w_j)/2; the spins differ and the disks differ in size, so
  // a flipped sign, a lost spin term, or d_i and d_j swapped all change v_t.
  const double dj = 1.0 / 1.4;
  const double wi = 0.004, wj = 0.0028;
  const double roll = 0.5 * (1.0 * wi + dj * wj);
  for (contract::ContactLaw law : {contract::ContactLaw::kPaper, contract::ContactLaw::kLammps}) {
    SCOPED_TRACE(law == contract::ContactLaw::kPaper ? "paper" : "lammps");
    ContactCoefficients c;
    c.mu = 0.5;
    c.law = law;
    // Rolling without slip, spring loaded to half the cap.
    const double loaded = 0.5 * c.mu * c.kn / 128 / c.kt;
    double ut = loaded;
    const ContactResult rolling = spinning_contact(c, roll, wi, wj, ut);
    EXPECT_FALSE(rolling.sliding);
    EXPECT_EQ(ut, loaded);
    EXPECT_NEAR(rolling.fy, -c.kt * loaded, 1e-18);
    EXPECT_NEAR(rolling.tangential_dissipative, 0.0, 1e-18);
    // Spinning in place: three sticking steps from a fresh contact.
    const double vt = -roll;
    ut = 0.0;
    for (int k = 0; k < 3; ++k) {
      const double before = ut;
      const ContactResult r = spinning_contact(c, 0.0, wi, wj, ut);
      EXPECT_FALSE(r.sliding) << k;
      EXPECT_NEAR(ut, before + vt * 0.05, 1e-18) << k;
      // The paper's trial force uses u_t before the step's advance, LAMMPS's after it.
      const double spring = law == contract::ContactLaw::kPaper ? before : ut;
      EXPECT_NEAR(r.fy, -(c.kt * spring + c.eta_t * vt), 1e-18) << k;
      EXPECT_GT(r.fy, 0.0) << k;  // i's contact point slides along -t relative to j's
    }
  }
}

TEST(LammpsLaw, ResetsSpringWhenSlidingAndCapsSpringPlusDashpot) {
  ContactCoefficients c;
  c.mu = 0.5;
  c.law = contract::ContactLaw::kLammps;
  const double dx = 0.99;
  const double vn = -0.002;  // approaching: F_damp = +eta vn... adds to the cap
  const double vt = 0.003;
  double ut = 0.2;  // far above the cap
  const ContactResult r = evaluate_contact<true, contract::ContactLaw::kLammps>(
      c, dx, 0.0, dx * dx, 1.0, vn, vt, 1.0, 1.0, 0.0, 0.0, 1.0, 0.05, ut);
  const double fn = c.kn * 0.01 - c.eta_n * vn;
  const double cap = c.mu * std::fabs(fn);
  EXPECT_TRUE(r.sliding);
  EXPECT_NEAR(r.fy, -cap, 1e-15);
  EXPECT_NEAR(ut, (cap - c.eta_t * vt) / c.kt, 1e-14);
  // Torque arm r_i - delta/2 = 0.5 - 0.005.
  EXPECT_NEAR(r.torque_i, 0.495 * cap, 1e-15);
  // A contact with no history yet that slides on its first evaluation gets the cap too: LAMMPS
  // tests the history after its update (0.05 here), and resets it.
  double fresh = 0.0;
  const ContactResult first = evaluate_contact<true, contract::ContactLaw::kLammps>(
      c, dx, 0.0, dx * dx, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.05, fresh);
  const double elastic_cap = c.mu * c.kn * 0.01;
  EXPECT_TRUE(first.sliding);
  EXPECT_NEAR(first.fy, -elastic_cap, 1e-15);
  EXPECT_NEAR(fresh, (elastic_cap - c.eta_t * 1.0) / c.kt, 1e-13);
}

TEST(Symmetry, TorquesFollowTheLawAndLammpsConservesAngularMomentum) {
  ContactCoefficients c;
  c.mu = 0.5;
  const double dx = 0.7, dy = 0.5;
  const double r = std::hypot(dx, dy);
  const double dij = 0.5 * (1.0 + 1.0 / 1.4);
  for (contract::ContactLaw law : {contract::ContactLaw::kPaper, contract::ContactLaw::kLammps}) {
    double ut = 0.01;
    const ContactResult result =
        law == contract::ContactLaw::kPaper
            ? evaluate_contact<true, contract::ContactLaw::kPaper>(
                  c, dx, dy, r * r, dij, 0.01, -0.02, 1.0, 1.0 / 1.4, 0.03, -0.01, 1.0, 0.05, ut)
            : evaluate_contact<true, contract::ContactLaw::kLammps>(
                  c, dx, dy, r * r, dij, 0.01, -0.02, 1.0, 1.0 / 1.4, 0.03, -0.01, 1.0, 0.05, ut);
    // Tangential force along t = (-dy, dx)/r.
    const double ft = (-dy * result.fx + dx * result.fy) / r;
    ASSERT_NE(ft, 0.0);
    if (law == contract::ContactLaw::kPaper) {
      EXPECT_NEAR(result.torque_i, -0.5 * ft, 1e-15);
      EXPECT_NEAR(result.torque_j, -0.5 / 1.4 * ft, 1e-15);
    } else {
      // Arms r_i - delta/2 add up to r: r_ij x F_ij + T_i + T_j = 0.
      const double orbital = dx * result.fy - dy * result.fx;
      EXPECT_NEAR(orbital + result.torque_i + result.torque_j, 0.0, 1e-15);
    }
  }
}

TEST(CoincidentCentres, FixedNormalNoNan) {
  ContactCoefficients c;
  c.mu = 0.5;
  double ut = 0.0;
  const ContactResult r = evaluate_contact<true, contract::ContactLaw::kPaper>(
      c, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.05, ut);
  EXPECT_EQ(r.fx, c.kn * 1.0);  // full overlap pushes along the fixed normal (1, 0)
  EXPECT_EQ(r.fy, 0.0);
  // Two disks on the same spot in a system: finite, opposite forces along x.
  Packing packing;
  packing.box_length = 10.0;
  packing.x = {3.0, 3.0, 6.0};
  packing.y = {4.0, 4.0, 6.0};
  packing.vx = {0.0, 0.0, 0.0};
  packing.vy = {0.0, 0.0, 0.0};
  packing.spin = {0.0, 0.0, 0.0};
  packing.diameter = {1.0, 1.0, 1.0};
  Dynamics dynamics(packing, c, kNeighbourSkin);
  dynamics.initialize(0.0, 0.0, 0.05);
  const int a = dynamics.slot(0);
  const int b = dynamics.slot(1);
  EXPECT_TRUE(std::isfinite(dynamics.force_x(a)));
  EXPECT_EQ(std::fabs(dynamics.force_x(a)), 1.0);
  EXPECT_EQ(dynamics.force_x(a), -dynamics.force_x(b));
  EXPECT_EQ(dynamics.force_y(a), 0.0);
  for (int k = 0; k < 200; ++k) dynamics.step(0.05, 0.0, 0.0, 0.0);
  EXPECT_TRUE(std::isfinite(dynamics.kinetic_energy()));
  EXPECT_GT(std::fabs(dynamics.position_s(a) - dynamics.position_s(b)), 0.9);  // pushed apart
}

}  // namespace
}  // namespace granrheo::engine::detail
