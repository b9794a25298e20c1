// The linear response's stiffness terms (engine/src/linear_response.h) against central finite
// differences of the O(N^2) reference forces (reference_forces.cc, SPEC.md's law literally),
// entry by entry; G'_0 of a triangular crystal against its lattice sum, with and without
// tangential springs; the relaxation of a packing that is off mechanical equilibrium, and its
// refusal when relaxation is not allowed.
#include "engine/src/linear_response.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "engine/src/preparation.h"
#include "engine/src/random.h"
#include "engine/src/reference_forces.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/linear_response.h"
#include "granrheo/engine/packing.h"
#include "granrheo/engine/simulation.h"

namespace granrheo::engine::detail {
namespace {

// A random overlapping packing of n bidisperse disks at packing fraction phi, with no pair
// within `margin` of touching or closer than half a contact distance (so the contact set is
// the same at q +- h), and random histories: sticking ones (|kt u_t| < mu F_el / 2) and
// sliding ones past the Coulomb limit.
ReferenceSystem random_system(int n, double phi, const ContactCoefficients& c, uint64_t seed) {
  std::mt19937_64 generator(seed);
  const std::vector<double> diameters = bidisperse_diameters(n);
  const double length = box_length_for(diameters, phi);
  const double margin = 1e-3;
  for (;;) {
    ReferenceSystem system;
    system.box_length = length;
    system.dt = 1.0;
    system.diameter = diameters;
    system.vx.assign(n, 0.0);
    system.vy.assign(n, 0.0);
    system.spin.assign(n, 0.0);
    for (int i = 0; i < n; ++i) {
      system.x.push_back(uniform_unit(generator) * length);
      system.y.push_back(uniform_unit(generator) * length);
    }
    bool acceptable = true;
    for (int i = 0; i < n && acceptable; ++i) {
      for (int j = i + 1; j < n; ++j) {
        double dx = system.x[i] - system.x[j], dy = system.y[i] - system.y[j];
        dx -= length * std::round(dx / length);
        dy -= length * std::round(dy / length);
        const double r = std::hypot(dx, dy);
        const double dij = 0.5 * (diameters[i] + diameters[j]);
        if (std::fabs(r - dij) < margin || r < 0.5 * dij) {
          acceptable = false;
          break;
        }
        if (r < dij && c.frictional()) {
          // One contact in four past the Coulomb limit (sliding, kt |u_t| in (1.2, 2) cap),
          // the others sticking (kt |u_t| < cap / 2): both stay so at q +- h.
          const double cap = c.mu * c.kn * (dij - r);
          const double u = uniform_unit(generator) - 0.5;
          const bool slide = uniform_unit(generator) < 0.25;
          system.tangential_displacement[{i, j}] =
              (slide ? std::copysign(1.2 + 1.6 * std::fabs(u), u) : u) * cap / c.kt;
        }
      }
    }
    if (acceptable) return system;
  }
}

Packing packing_of(const ReferenceSystem& system) {
  Packing packing;
  packing.box_length = system.box_length;
  packing.x = system.x;
  packing.y = system.y;
  packing.diameter = system.diameter;
  packing.vx.assign(system.x.size(), 0.0);
  packing.vy = packing.vx;
  packing.spin = packing.vx;
  return packing;
}

struct Evaluated {
  Eigen::VectorXd forces;  // generalised forces in the stiffness terms' layout
  double stress = 0.0;
};

// The reference forces after a displacement of dof `dof` by `step` (or, dof = -1, an affine
// shear by `step`), u_t advanced along the way as the engine advances it: one evaluation at
// the start with the velocity that covers the step in dt = 1 (this advances u_t by the
// relative tangential displacement), then one at the displaced state at rest.
Evaluated displaced(const ContactCoefficients& c, ReferenceSystem system, int dof, double step) {
  const int per = dofs_per_particle(c);
  const int n = static_cast<int>(system.x.size());
  if (dof < 0) {
    system.gdot = step;
  } else if (dof % per == 0) {
    system.vx[dof / per] = step;
  } else if (dof % per == 1) {
    system.vy[dof / per] = step;
  } else {
    system.spin[dof / per] = step;
  }
  compute_reference_forces(c, system);
  system.gdot = 0.0;
  std::fill(system.vx.begin(), system.vx.end(), 0.0);
  std::fill(system.vy.begin(), system.vy.end(), 0.0);
  std::fill(system.spin.begin(), system.spin.end(), 0.0);
  if (dof < 0) {
    system.gamma = step;
    for (int i = 0; i < n; ++i) system.x[i] += step * system.y[i];
  } else if (dof % per == 0) {
    system.x[dof / per] += step;
  } else if (dof % per == 1) {
    system.y[dof / per] += step;
  }  // a rotation moves no centre
  const ReferenceForces forces = compute_reference_forces(c, system);
  Evaluated out;
  out.forces = Eigen::VectorXd::Zero(per * n);
  for (int i = 0; i < n; ++i) {
    out.forces[per * i] = forces.fx[i];
    out.forces[per * i + 1] = forces.fy[i];
    if (per == 3) out.forces[per * i + 2] = forces.torque[i];
  }
  out.stress = -forces.virial_xy / (2.0 * system.box_length * system.box_length);
  return out;
}

void expect_terms_match_finite_differences(const ContactCoefficients& c, uint64_t seed) {
  const int n = 14;
  const ReferenceSystem system = random_system(n, 0.95, c, seed);
  std::vector<StaticContact> contacts = find_contacts(packing_of(system));
  ASSERT_GT(contacts.size(), 10u);
  for (StaticContact& k : contacts) {
    auto found = system.tangential_displacement.find({k.i, k.j});
    if (found != system.tangential_displacement.end()) k.ut = found->second;
  }
  const StiffnessTerms terms = stiffness_terms(c, system.box_length, system.diameter, contacts);
  if (c.frictional()) {
    EXPECT_GT(terms.sliding_contacts, 0);
    EXPECT_LT(terms.sliding_contacts, static_cast<int64_t>(contacts.size()) / 2);
  }
  const Eigen::MatrixXd stiffness(terms.stiffness);
  const int per = dofs_per_particle(c);
  // The state itself: the assembled elastic forces and stress are the reference's at rest.
  const Evaluated at_rest = displaced(c, system, 0, 0.0);
  EXPECT_LT((terms.forces - at_rest.forces).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_NEAR(terms.stress, at_rest.stress, 1e-15);
  // Central differences: truncation h^2 times third derivatives of O(1/d0) curvature, and
  // round-off ~1e-16 |F| / h; both below 1e-9 at h = 1e-6 for entries of order kn.
  const double h = 1e-6;
  const double tolerance = 1e-8;
  for (int dof = -1; dof < per * n; ++dof) {
    const Evaluated plus = displaced(c, system, dof, h);
    const Evaluated minus = displaced(c, system, dof, -h);
    const Eigen::VectorXd derivative = (plus.forces - minus.forces) / (2.0 * h);
    const double stress_derivative = (plus.stress - minus.stress) / (2.0 * h);
    if (dof < 0) {
      for (int a = 0; a < per * n; ++a) {
        EXPECT_NEAR(terms.force_gamma[a], derivative[a], tolerance) << "F_gamma row " << a;
      }
      EXPECT_NEAR(terms.stress_gamma, stress_derivative, tolerance);
      continue;
    }
    for (int a = 0; a < per * n; ++a) {
      EXPECT_NEAR(stiffness(a, dof), -derivative[a], tolerance) << "K(" << a << ", " << dof << ")";
    }
    EXPECT_NEAR(terms.stress_q[dof], stress_derivative, tolerance) << "sigma_q " << dof;
  }
}

TEST(LinearResponseStiffness, FrictionalTermsMatchFiniteDifferencesOfReferenceForces) {
  ContactCoefficients c;
  c.mu = 0.5;
  for (uint64_t seed : {1u, 2u, 3u}) expect_terms_match_finite_differences(c, seed);
}

TEST(LinearResponseStiffness, FrictionlessTermsMatchFiniteDifferencesOfReferenceForces) {
  ContactCoefficients c;
  c.mu = 0.0;
  for (uint64_t seed : {4u, 5u}) expect_terms_match_finite_differences(c, seed);
}

// Without friction the law has a potential, E = sum kn u_n^2 / 2, so K is its Hessian
// (symmetric), and L^2 sigma = dE/dgamma. E is a function of the non-affine coordinates
// (x~ = x - gamma y, y) and gamma, whose mixed derivatives commute: the generalised force on
// y~ is Q_y + gamma Q_x, so dQ/dgamma + (0, Q_x) = -L^2 dsigma/dq (the Q_x term vanishes at
// force balance; these random packings are not balanced).
TEST(LinearResponseStiffness, FrictionlessStiffnessIsAHessian) {
  ContactCoefficients c;
  c.mu = 0.0;
  const ReferenceSystem system = random_system(14, 0.95, c, 6);
  const StiffnessTerms terms =
      stiffness_terms(c, system.box_length, system.diameter, find_contacts(packing_of(system)));
  const Eigen::MatrixXd stiffness(terms.stiffness);
  EXPECT_LT((stiffness - stiffness.transpose()).cwiseAbs().maxCoeff(), 1e-15);
  const double area = system.box_length * system.box_length;
  Eigen::VectorXd shift = Eigen::VectorXd::Zero(terms.forces.size());
  for (int a = 0; a + 1 < shift.size(); a += 2) shift[a + 1] = terms.forces[a];
  EXPECT_LT((terms.force_gamma + shift + area * terms.stress_q).cwiseAbs().maxCoeff(), 1e-14);
}

// A triangular crystal of equal disks (diameter d, bonds shorter than d) in the square box:
// 26 columns by 30 rows, so the rows are L/30 = 0.8667 a apart instead of sqrt(3)/2 a = 0.8660 a
// (a = L/26), a slightly stretched lattice. Its three bonds e_k = r_k n_k, k = 0..2, are
// (a, 0), (a/2, b), (-a/2, b) with b = L/30, cell area a b; u_t = 0.
//
// Every particle is a centre of inversion, so under the affine shear dx = gamma y the forces
// on it still cancel and the centres follow the shear exactly; only the spins relax. Per bond
// (SPEC.md's sigma = -(1/2L^2) sum (x f_y + y f_x), f on i from j):
//   normal part: x f_y + y f_x = 2 F_n r n_x n_y with F_n = kn (d - r); under the shear
//     dr = gamma r n_x n_y and dn = -gamma n_y^2 t, so
//     d(2 F_n r n_x n_y)/dgamma = 2 (-kn r^2 n_x^2 n_y^2 + F_n r n_y^4);
//   tangential part: x f_y + y f_x = F_t r (n_x^2 - n_y^2), F_t = -kt u_t, and (F_t = 0 before)
//     only dF_t counts: du_t = t . (gamma y, 0) - d dtheta = -gamma r n_y^2 - d dtheta, with
//     every disk turning by the same dtheta.
// The torque on a disk, -(d/2) sum of F_t over its six bonds, vanishes when
// sum_k (-r_k n_ky^2 gamma - d dtheta) = 0, i.e. d dtheta = -(gamma/3) sum_k r_k n_ky^2
// (on the ideal lattice -gamma r/2, the rotation of simple shear). So
//   G'_0 = -(1/(2 a b)) sum_k [2 (-kn r_k^2 n_x^2 n_y^2 + F_n r_k n_y^4)
//                              - kt r_k (n_x^2 - n_y^2)(-r_k n_y^2 + S/3)],  S = sum r n_y^2,
// and the affine modulus (spins held) is the same with S = 0. On the ideal lattice the sums
// give G'_0 = (sqrt(3)/4)(kn + kt) - (3 sqrt(3)/4) F_n / r: the textbook sqrt(3) k/4 of a
// spring network, a prestress term (-3/4 of the pressure sqrt(3) F_n / r), and the tangential
// springs adding like normal ones. There the spins' turn (d dtheta = -gamma r/2, the rotation
// of simple shear) changes u_t by the same amount on every bond, and sum_k (n_x^2 - n_y^2) = 0,
// so it changes no modulus; on the stretched lattice it changes G'_0 by ~1e-4.
struct Crystal {
  Packing packing;
  double modulus = 0.0;
  double affine = 0.0;
  double ideal = 0.0;
  double spin = 0.0;  // dtheta per unit strain (0 without tangential springs)
};

Crystal triangular_crystal(double spacing, double d, const ContactCoefficients& c) {
  const int columns = 26, rows = 30;
  Crystal out;
  const double length = columns * spacing;
  const double a = spacing, b = length / rows;
  Packing& p = out.packing;
  p.box_length = length;
  for (int row = 0; row < rows; ++row) {
    for (int col = 0; col < columns; ++col) {
      p.x.push_back((col + 0.5 * (row % 2) + 0.25) * a);
      p.y.push_back((row + 0.5) * b);
      p.diameter.push_back(d);
    }
  }
  p.vx.assign(p.x.size(), 0.0);
  p.vy = p.vx;
  p.spin = p.vx;
  const double bonds[3][2] = {{a, 0.0}, {0.5 * a, b}, {-0.5 * a, b}};
  const double kt = c.frictional() ? c.kt : 0.0;
  double s = 0.0;
  for (const auto& e : bonds)
    s += std::hypot(e[0], e[1]) * std::pow(e[1] / std::hypot(e[0], e[1]), 2);
  if (c.frictional()) out.spin = -s / 3.0 / d;
  for (const double rotation_sum : {s, 0.0}) {
    double sum = 0.0;
    for (const auto& e : bonds) {
      const double r = std::hypot(e[0], e[1]);
      const double nx = e[0] / r, ny = e[1] / r;
      const double fn = c.kn * (d - r);
      sum += 2.0 * (-c.kn * r * r * nx * nx * ny * ny + fn * r * std::pow(ny, 4)) -
             kt * r * (nx * nx - ny * ny) * (-r * ny * ny + rotation_sum / 3.0);
    }
    (rotation_sum == 0.0 ? out.affine : out.modulus) = -sum / (2.0 * a * b);
  }
  out.ideal = std::sqrt(3.0) / 4.0 * (c.kn + kt) - 3.0 * std::sqrt(3.0) / 4.0 * c.kn * (d - a) / a;
  return out;
}

void expect_crystal_modulus(double mu) {
  contract::Params params;
  params.mu = mu;
  params.n_particles = 26 * 30;
  const ContactCoefficients c = ContactCoefficients::from(params);
  const Crystal crystal = triangular_crystal(0.99, 1.0, c);
  params.phi = std::numbers::pi / 4.0 * crystal.packing.size() /
               (crystal.packing.box_length * crystal.packing.box_length);
  LinearResponseOptions options;
  options.relax = false;  // at equilibrium by symmetry: refused otherwise
  options.want_displacements = true;
  const LinearResponse response = linear_response(params, crystal.packing, options);
  EXPECT_FALSE(response.relaxation.ran);
  EXPECT_LT(response.relaxation.residual_before, 1e-13);
  EXPECT_EQ(response.rattlers, 0);
  EXPECT_EQ(response.contacts, 3 * 26 * 30);
  EXPECT_NEAR(response.storage_modulus, crystal.modulus, 1e-12);
  EXPECT_NEAR(response.affine_modulus, crystal.affine, 1e-12);
  EXPECT_LT(response.solver_residual, 1e-12);
  // The stretched lattice is within its 8e-4 distortion of the ideal one.
  EXPECT_NEAR(response.storage_modulus, crystal.ideal, 2e-3 * crystal.ideal);
  // The centres follow the shear; with tangential springs every disk turns by dtheta.
  double worst_translation = 0.0, worst_rotation = 0.0;
  for (int p = 0; p < crystal.packing.size(); ++p) {
    worst_translation =
        std::max({worst_translation, std::fabs(response.dx[p]), std::fabs(response.dy[p])});
    worst_rotation = std::max(worst_rotation, std::fabs(response.dtheta[p] - crystal.spin));
  }
  EXPECT_LT(worst_translation, 1e-12);
  EXPECT_LT(worst_rotation, 1e-12);
  EXPECT_NEAR(response.nonaffine_correction, crystal.modulus - crystal.affine, 1e-12);
}

TEST(LinearResponseCrystal, TriangularLatticeWithoutFriction) { expect_crystal_modulus(0.0); }

TEST(LinearResponseCrystal, TriangularLatticeWithTangentialSprings) { expect_crystal_modulus(0.5); }

// A prepared packing read back without its tangential histories is off balance: refused
// without relaxation, relaxed below the tolerance with it, and the modulus is finite
// and positive with the affine part above it.
TEST(LinearResponseRelaxation, OffBalancePackingIsRelaxedOrRefused) {
  contract::Params params;
  params.n_particles = 64;
  params.mu = 0.5;
  params.seed = 3;
  const Packing packing = prepare_packing(params);
  LinearResponseOptions refuse;
  refuse.relax = false;
  try {
    linear_response(params, packing, refuse);
    ADD_FAILURE() << "a packing off balance was accepted without relaxation";
  } catch (const EngineError& error) {
    EXPECT_EQ(error.code(), ErrorCode::kBadPacking);
    EXPECT_NE(std::string(error.what()).find("not at mechanical equilibrium"), std::string::npos);
  }
  // The relaxation reports its progress (a worker keeps its lease with it) about every
  // kRelaxProgressInterval steps.
  LinearResponseOptions counted;
  int64_t calls = 0;
  counted.on_progress = [&calls] { ++calls; };
  const LinearResponse response = linear_response(params, packing, counted);
  ASSERT_GE(response.relaxation.steps, kRelaxProgressInterval);
  EXPECT_EQ(calls, response.relaxation.steps / kRelaxProgressInterval);
  EXPECT_TRUE(response.relaxation.ran);
  EXPECT_GT(response.relaxation.residual_before, 1e-6);
  EXPECT_LT(response.relaxation.residual_after, LinearResponseOptions{}.force_tolerance);
  EXPECT_GT(response.relaxation.max_displacement, 0.0);
  EXPECT_LT(response.relaxation.max_displacement, 0.1);
  EXPECT_GT(response.storage_modulus, 0.0);
  EXPECT_LT(response.nonaffine_correction, 0.0);
  EXPECT_LT(response.solver_residual, 1e-10);
  // FIRE reaches the tolerance too, on a path of its own: another equilibrium of the
  // history-dependent law, with a modulus near the damped dynamics'.
  LinearResponseOptions fire;
  fire.relaxation = RelaxationMethod::kFire;
  const LinearResponse slow = linear_response(params, packing, fire);
  EXPECT_LT(slow.relaxation.residual_after, fire.force_tolerance);
  EXPECT_TRUE(slow.relaxation.ran);
  EXPECT_NEAR(slow.storage_modulus, response.storage_modulus, 0.1 * response.storage_modulus);
}

// G'_0 is the small-amplitude, slow limit of the engine's own shear run: MD on the same
// prepared packing (2 cycles, last cycle's G') against the linear response relaxed on the
// damped dynamics (the path the run itself takes). On this 64-disk packing the gap falls as
// omega^2 at mu = 0 (-3e-4 at omega 1e-3, -3e-5 at 3e-4, -3e-6 at 1e-4); at mu = 0.5 a
// contact near the Coulomb limit crosses it from gamma0 = 1e-6 on (gap -4e-4), while at
// gamma0 = 1e-7 the gap is 2e-6, with the 4 contacts sliding in MD that the linear response
// finds at the limit. Hence gamma0 = 1e-7, omega = 3e-4, and 1e-4 allowed.
TEST(LinearResponseAgainstMd, SlowSmallAmplitudeShearRunApproachesIt) {
  for (const double mu : {0.0, 0.5}) {
    contract::Params params;
    params.n_particles = 64;
    params.mu = mu;
    params.seed = 5;
    params.gamma0 = 1e-7;
    params.omega = 3e-4;
    params.cycles = 2;
    const Packing packing = prepare_packing(params);
    const LinearResponse response = linear_response(params, packing);
    const JobResult md = run_job(params, &packing);
    EXPECT_NEAR(md.storage_modulus, response.storage_modulus, 1e-4 * response.storage_modulus)
        << "mu " << mu;
  }
}

}  // namespace
}  // namespace granrheo::engine::detail
