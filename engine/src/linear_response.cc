// G'_0 from the stiffness matrix (granrheo/engine/linear_response.h; docs/engine.md "Linear
// response" derives the terms assembled here).
#include "linear_response.h"

#include <Eigen/SparseLU>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

#include "dynamics.h"
#include "granrheo/contract/limits.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/linear_response.h"
#include "preparation.h"

namespace granrheo::engine {
namespace detail {
namespace {

double nearest_image(double delta, double length) {
  return delta - length * std::round(delta / length);
}

}  // namespace

std::vector<StaticContact> find_contacts(const Packing& packing) {
  const int n = packing.size();
  const double length = packing.box_length;
  double max_diameter = 0.0;
  for (double d : packing.diameter) max_diameter = std::max(max_diameter, d);
  // Cells at least d_max wide, so every contact is in the 3 x 3 stencil; fewer than 3 cells a
  // side would see a cell twice, and then every pair is tried.
  const int cells = static_cast<int>(std::floor(length / max_diameter));
  std::vector<StaticContact> contacts;
  auto try_pair = [&](int a, int b) {
    const int i = std::min(a, b);
    const int j = std::max(a, b);
    const double dx = nearest_image(packing.x[i] - packing.x[j], length);
    const double dy = nearest_image(packing.y[i] - packing.y[j], length);
    const double dij = 0.5 * (packing.diameter[i] + packing.diameter[j]);
    if (dx * dx + dy * dy < dij * dij) contacts.push_back({i, j, dx, dy, 0.0});
  };
  if (cells < 3) {
    for (int i = 0; i < n; ++i) {
      for (int j = i + 1; j < n; ++j) try_pair(i, j);
    }
  } else {
    auto cell_index = [&](double value) {
      int c = static_cast<int>(std::floor(value / length * cells));
      return ((c % cells) + cells) % cells;
    };
    std::vector<std::vector<int>> members(static_cast<size_t>(cells) * cells);
    std::vector<int> cell_of(n);
    for (int p = 0; p < n; ++p) {
      cell_of[p] = cell_index(packing.y[p]) * cells + cell_index(packing.x[p]);
      members[cell_of[p]].push_back(p);
    }
    for (int p = 0; p < n; ++p) {
      const int cy = cell_of[p] / cells;
      const int cx = cell_of[p] % cells;
      for (int oy = -1; oy <= 1; ++oy) {
        for (int ox = -1; ox <= 1; ++ox) {
          const int cell = ((cy + oy + cells) % cells) * cells + (cx + ox + cells) % cells;
          for (int q : members[cell]) {
            if (q > p) try_pair(p, q);
          }
        }
      }
    }
  }
  std::sort(contacts.begin(), contacts.end(), [](const StaticContact& a, const StaticContact& b) {
    return a.i != b.i ? a.i < b.i : a.j < b.j;
  });
  return contacts;
}

StiffnessTerms stiffness_terms(const ContactCoefficients& c, double box_length,
                               const std::vector<double>& diameters,
                               const std::vector<StaticContact>& contacts) {
  const int per = dofs_per_particle(c);
  const bool frictional = c.frictional();
  const int n_dofs = per * static_cast<int>(diameters.size());
  const int local = frictional ? 4 : 2;  // s = (r_x, r_y[, theta_i, theta_j])
  const double area = box_length * box_length;
  StiffnessTerms out;
  out.force_gamma = Eigen::VectorXd::Zero(n_dofs);
  out.stress_q = Eigen::VectorXd::Zero(n_dofs);
  out.forces = Eigen::VectorXd::Zero(n_dofs);
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(contacts.size() * local * local * 4);
  for (const StaticContact& k : contacts) {
    const double r = std::sqrt(k.dx * k.dx + k.dy * k.dy);
    const double nx = k.dx / r, ny = k.dy / r;
    const double tx = -ny, ty = nx;
    const double di = diameters[k.i], dj = diameters[k.j];
    const double fn = -c.kn * (r - 0.5 * (di + dj));  // F_el > 0
    // The paper's rule at rest (no dashpot): the contact sticks while |kt u_t| < mu F_el and
    // then F_t = -kt u_t, u_t advancing by du_t = A . ds, A = (t, -d_i/2, -d_j/2); otherwise
    // it slides with F_t = mu F_el sgn(-kt u_t) and u_t frozen, so F_t follows F_el alone.
    const double trial = frictional ? -c.kt * k.ut : 0.0;
    const double cap = c.mu * fn;
    const bool sliding = frictional && !(std::fabs(trial) < cap);
    const double ft = sliding ? (trial >= 0.0 ? cap : -cap) : trial;
    const double arm[2] = {0.5 * di, 0.5 * dj};
    const double A[4] = {tx, ty, -arm[0], -arm[1]};
    double dft[4] = {};  // dF_t/ds
    if (sliding) {
      const double slope = ft / fn;  // +-mu; dF_el/dr = -kn n^T
      dft[0] = -slope * c.kn * nx;
      dft[1] = -slope * c.kn * ny;
    } else if (frictional) {
      for (int b = 0; b < 4; ++b) dft[b] = -c.kt * A[b];
    }
    out.sliding_contacts += sliding ? 1 : 0;
    // The contact's generalised force g = (f_x, f_y[, T_i, T_j]) (force on i, torques) and
    // its Jacobian J = dg/ds (docs/engine.md): f = F_n n + F_t t with dn/dr = t t^T / r,
    // dt/dr = -n t^T / r, dF_n/dr = -kn n^T; T_i = -(d_i/2) F_t, T_j = -(d_j/2) F_t.
    double g[4] = {fn * nx + ft * tx, fn * ny + ft * ty, -arm[0] * ft, -arm[1] * ft};
    double jac[4][4] = {};
    const double n_[2] = {nx, ny}, t_[2] = {tx, ty};
    for (int a = 0; a < 2; ++a) {
      for (int b = 0; b < 2; ++b) {
        jac[a][b] = -c.kn * n_[a] * n_[b] + (fn / r) * t_[a] * t_[b];
        if (frictional) jac[a][b] += t_[a] * dft[b] - (ft / r) * n_[a] * t_[b];
      }
    }
    if (frictional) {
      for (int a = 0; a < 2; ++a) {
        jac[a][2] = t_[a] * dft[2];
        jac[a][3] = t_[a] * dft[3];
      }
      for (int side = 0; side < 2; ++side) {
        for (int b = 0; b < 4; ++b) jac[2 + side][b] = -arm[side] * dft[b];
      }
    }
    // s = P q: r_ij from +x_i - x_j, theta_i, theta_j. Q += P^T g, K -= P^T J P.
    int dof[4][2];  // local index -> (dof of i or -1, dof of j or -1) with signs below
    double sign[4][2];
    for (int a = 0; a < 2; ++a) {
      dof[a][0] = per * k.i + a;
      sign[a][0] = 1.0;
      dof[a][1] = per * k.j + a;
      sign[a][1] = -1.0;
    }
    if (frictional) {
      dof[2][0] = per * k.i + 2;
      sign[2][0] = 1.0;
      dof[2][1] = -1;
      sign[2][1] = 0.0;
      dof[3][0] = per * k.j + 2;
      sign[3][0] = 1.0;
      dof[3][1] = -1;
      sign[3][1] = 0.0;
    }
    // sigma = -(1/(2L^2)) sum (r_x f_y + r_y f_x); w = dsigma/ds of this contact.
    double w[4] = {};
    for (int b = 0; b < local; ++b) w[b] = -(k.dx * jac[1][b] + k.dy * jac[0][b]) / (2.0 * area);
    w[0] += -g[1] / (2.0 * area);
    w[1] += -g[0] / (2.0 * area);
    out.stress += -(k.dx * g[1] + k.dy * g[0]) / (2.0 * area);
    out.pressure += (k.dx * g[0] + k.dy * g[1]) / (2.0 * area);
    // Affine shear: ds/dgamma = (y_ij, 0, ...).
    out.stress_gamma += w[0] * k.dy;
    for (int a = 0; a < local; ++a) {
      for (int side = 0; side < 2; ++side) {
        if (dof[a][side] < 0) continue;
        out.forces[dof[a][side]] += sign[a][side] * g[a];
        out.force_gamma[dof[a][side]] += sign[a][side] * jac[a][0] * k.dy;
        out.stress_q[dof[a][side]] += sign[a][side] * w[a];
        for (int b = 0; b < local; ++b) {
          for (int side_b = 0; side_b < 2; ++side_b) {
            if (dof[b][side_b] < 0) continue;
            triplets.emplace_back(dof[a][side], dof[b][side_b],
                                  -sign[a][side] * jac[a][b] * sign[b][side_b]);
          }
        }
      }
    }
  }
  out.stiffness.resize(n_dofs, n_dofs);
  out.stiffness.setFromTriplets(triplets.begin(), triplets.end());
  return out;
}

namespace {

// Largest |F_i| and |T_i| / (d_i/2) of generalised forces laid out as dofs_per_particle says.
double max_residual(const Eigen::VectorXd& forces, const std::vector<double>& diameters, int per,
                    const std::vector<char>* skip = nullptr) {
  double worst = 0.0;
  for (size_t p = 0; p < diameters.size(); ++p) {
    if (skip != nullptr && (*skip)[p]) continue;
    worst = std::max(worst, std::hypot(forces[per * p], forces[per * p + 1]));
    if (per == 3) worst = std::max(worst, std::fabs(forces[per * p + 2]) / (0.5 * diameters[p]));
  }
  return worst;
}

struct Relaxed {
  Packing packing;
  std::vector<StaticContact> contacts;
  std::vector<double> moved;  // distance each particle moved (unwrapped), by id
};

// FIRE (Bitzek et al., PRL 97, 170201 (2006)) on the engine's own damped dynamics with the
// job's contact law, mu and dashpots: FIRE's velocity mixing speeds up the soft modes. The
// tangential dashpot must stay: with eta_t = 0 a sliding contact's force mu F_el sgn(-kt u_t)
// follows the frozen spring, not the slip, and spins disks up (kinetic energy grew to ~10 on
// a 1000-disk packing). The step grows at most to the job's dt, the engine's stability limit
// for the dashpots (limits.h); FIRE's usual growth to several dt made the descent oscillate.
// u_t follows the paper's rule along the path (the end state is one equilibrium of the
// history-dependent law, not a minimum of a potential).
// RelaxationMethod::kDampedMd skips the mixing: the engine's damped dynamics from the
// packing's own velocities, the path the shear run's first steps take.
Relaxed relax(const contract::Params& params, const Packing& start,
              const LinearResponseOptions& options, RelaxationReport* report) {
  const ContactCoefficients c = ContactCoefficients::from(params);
  const double tolerance = options.force_tolerance;
  const int64_t max_steps = options.max_relax_steps;
  const bool fire = options.relaxation == RelaxationMethod::kFire;
  Packing rest = start;
  if (fire) {
    std::fill(rest.vx.begin(), rest.vx.end(), 0.0);
    std::fill(rest.vy.begin(), rest.vy.end(), 0.0);
    std::fill(rest.spin.begin(), rest.spin.end(), 0.0);
  }
  Dynamics dynamics(rest, c, kNeighbourSkin);
  const double dt_max = params.dt;
  double dt = params.dt;
  double alpha = 0.1;
  int positive_steps = 0;
  dynamics.initialize(0.0, 0.0, dt);
  const int n = dynamics.size();
  const bool frictional = c.frictional();
  auto residual = [&] {
    double worst = 0.0;
    for (int k = 0; k < n; ++k) {
      worst = std::max(worst, std::hypot(dynamics.force_x(k), dynamics.force_y(k)));
      if (frictional)
        worst = std::max(worst, std::fabs(dynamics.torque_on(k)) / (0.5 * dynamics.diameter_of(k)));
    }
    return worst;
  };
  int64_t steps = 0;
  // Each force evaluation advances u_t by the step's v_t dt after using it, so the stored
  // histories match the last forces only at rest: the descent ends with the velocities zeroed
  // and the forces evaluated again, and goes on if that state is still above the tolerance.
  auto stop_and_evaluate = [&] {
    dynamics.stop_all();
    dynamics.compute_forces(0.0, 0.0, dt, /*diagnostics=*/false);
    return residual() <= tolerance;
  };
  while (residual() > tolerance || !stop_and_evaluate()) {
    if (steps >= max_steps) {
      char buffer[240];
      std::snprintf(buffer, sizeof buffer,
                    "linear response: the %s relaxation did not bring the residual force below %g "
                    "kn d0 within %lld steps (reached %.3g)",
                    fire ? "FIRE" : "damped-MD", tolerance, static_cast<long long>(max_steps),
                    residual());
      throw EngineError(ErrorCode::kPreparationFailed, buffer);
    }
    dynamics.step(dt, 0.0, 0.0, 0.0, /*diagnostics=*/false);
    ++steps;
    check_divergence(dynamics, steps, "linear response relaxation", false);
    if (options.on_progress && steps % kRelaxProgressInterval == 0) options.on_progress();
    if (!fire) continue;
    double power = 0.0, v2 = 0.0, f2 = 0.0;
    for (int k = 0; k < n; ++k) {
      power += dynamics.force_x(k) * dynamics.velocity_x(k) +
               dynamics.force_y(k) * dynamics.velocity_y(k);
      v2 += dynamics.velocity_x(k) * dynamics.velocity_x(k) +
            dynamics.velocity_y(k) * dynamics.velocity_y(k);
      f2 += dynamics.force_x(k) * dynamics.force_x(k) + dynamics.force_y(k) * dynamics.force_y(k);
      if (frictional) {
        power += dynamics.torque_on(k) * dynamics.spin_of(k);
        v2 += dynamics.spin_of(k) * dynamics.spin_of(k);
        f2 += dynamics.torque_on(k) * dynamics.torque_on(k);
      }
    }
    if (power > 0.0) {
      const double mix = f2 > 0.0 ? alpha * std::sqrt(v2 / f2) : 0.0;
      for (int k = 0; k < n; ++k) {
        const double spin = dynamics.spin_of(k);
        dynamics.set_velocity(
            k, (1.0 - alpha) * dynamics.velocity_x(k) + mix * dynamics.force_x(k),
            (1.0 - alpha) * dynamics.velocity_y(k) + mix * dynamics.force_y(k),
            frictional ? (1.0 - alpha) * spin + mix * dynamics.torque_on(k) : spin);
      }
      if (++positive_steps > 5) {
        dt = std::min(dt * 1.1, dt_max);
        alpha *= 0.99;
      }
    } else {
      positive_steps = 0;
      dt *= 0.5;
      alpha = 0.1;
      dynamics.stop_all();
    }
  }
  report->steps = steps;
  Relaxed out;
  for (int p = 0; p < n; ++p) {
    const int k = dynamics.slot(p);
    out.moved.push_back(
        std::hypot(dynamics.position_s(k) - start.x[p], dynamics.position_y(k) - start.y[p]));
  }
  out.packing = dynamics.packing(0.0);
  out.contacts = find_contacts(out.packing);
  for (StaticContact& k : out.contacts) k.ut = dynamics.tangential_displacement(k.i, k.j);
  return out;
}

}  // namespace
}  // namespace detail

LinearResponse linear_response(const contract::Params& params, const Packing& packing,
                               const LinearResponseOptions& options) {
  using namespace detail;
  throw_if_invalid(params);
  if (params.contact_law != contract::ContactLaw::kPaper) {
    throw EngineError(ErrorCode::kInvalidParams, std::string("contact_law must be \"paper\": ") +
                                                     contract::limits::kLinearResponseLawReason);
  }
  if (packing.size() != params.n_particles) {
    throw EngineError(ErrorCode::kBadPacking, "the packing has " + std::to_string(packing.size()) +
                                                  " particles, n_particles is " +
                                                  std::to_string(params.n_particles));
  }
  const ContactCoefficients c = ContactCoefficients::from(params);
  const int per = dofs_per_particle(c);
  const int n = packing.size();
  LinearResponse out;

  // The packing as given (a packing carries no tangential histories: u_t = 0).
  Packing state = packing;
  std::vector<StaticContact> contacts = find_contacts(state);
  for (const StaticContact& k : contacts) {
    if (k.dx == 0.0 && k.dy == 0.0) {
      throw EngineError(ErrorCode::kBadPacking, "particles " + std::to_string(k.i) + " and " +
                                                    std::to_string(k.j) + " coincide");
    }
  }
  out.relaxation.residual_before = max_residual(
      stiffness_terms(c, state.box_length, state.diameter, contacts).forces, state.diameter, per);
  out.relaxation.residual_after = out.relaxation.residual_before;
  std::vector<double> moved(n, 0.0);
  if (out.relaxation.residual_before > options.force_tolerance) {
    if (!options.relax) {
      char buffer[300];
      std::snprintf(buffer, sizeof buffer,
                    "the packing is not at mechanical equilibrium: its largest residual force is "
                    "%.3g kn d0, above the tolerance %g (a packing file carries no tangential "
                    "histories); relax it first (drop --no-relax)",
                    out.relaxation.residual_before, options.force_tolerance);
      throw EngineError(ErrorCode::kBadPacking, buffer);
    }
    const auto start = std::chrono::steady_clock::now();
    Relaxed relaxed = relax(params, state, options, &out.relaxation);
    out.relaxation.wall_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    out.relaxation.ran = true;
    state = std::move(relaxed.packing);
    contacts = std::move(relaxed.contacts);
    moved = std::move(relaxed.moved);
  }

  const auto start = std::chrono::steady_clock::now();
  // Rattlers: particles with fewer contacts than rigidity needs (3 without friction; 2 with
  // it, where each contact fixes the contact point in both directions), removed with their
  // contacts until none is left.
  const int needed = c.frictional() ? 2 : 3;
  std::vector<char> rattler(n, 0);
  for (bool changed = true; changed;) {
    changed = false;
    std::vector<int> count(n, 0);
    for (const StaticContact& k : contacts) {
      if (!rattler[k.i] && !rattler[k.j]) {
        ++count[k.i];
        ++count[k.j];
      }
    }
    for (int p = 0; p < n; ++p) {
      if (!rattler[p] && count[p] < needed) {
        rattler[p] = 1;
        changed = true;
      }
    }
  }
  std::vector<StaticContact> network;
  for (const StaticContact& k : contacts) {
    if (!rattler[k.i] && !rattler[k.j]) network.push_back(k);
  }
  out.rattlers = static_cast<int>(std::count(rattler.begin(), rattler.end(), 1));
  for (int p = 0; p < n; ++p) {
    if (!rattler[p])
      out.relaxation.max_displacement = std::max(out.relaxation.max_displacement, moved[p]);
  }
  out.contacts = static_cast<int64_t>(network.size());
  if (network.empty()) {
    throw EngineError(ErrorCode::kBadPacking,
                      "the packing has no rigid contact network (every particle is a rattler)");
  }
  const StiffnessTerms terms = stiffness_terms(c, state.box_length, state.diameter, network);
  out.pressure = terms.pressure;
  out.sliding_contacts = terms.sliding_contacts;
  out.affine_modulus = terms.stress_gamma;
  if (out.relaxation.ran) {
    out.relaxation.residual_after = max_residual(terms.forces, state.diameter, per, &rattler);
  }
  for (const StaticContact& k : network) out.symmetric = out.symmetric && k.ut == 0.0;
  out.symmetric = out.symmetric && out.sliding_contacts == 0;

  // Keep the non-rattlers' dofs but the translation of the first of them (the global
  // translations are zero modes; every row of K sums to zero over a translation, so pinning
  // one particle loses no equation).
  int pinned = 0;
  while (rattler[pinned]) ++pinned;
  std::vector<int> reduced(per * n, -1);
  int size = 0;
  for (int p = 0; p < n; ++p) {
    if (rattler[p]) continue;
    for (int a = 0; a < per; ++a) {
      if (p == pinned && a < 2) continue;
      reduced[per * p + a] = size++;
    }
  }
  out.degrees_of_freedom = size;
  std::vector<Eigen::Triplet<double>> picks;
  for (int d = 0; d < per * n; ++d) {
    if (reduced[d] >= 0) picks.emplace_back(reduced[d], d, 1.0);
  }
  Eigen::SparseMatrix<double> select(size, per * n);
  select.setFromTriplets(picks.begin(), picks.end());
  Eigen::SparseMatrix<double> k_reduced = select * terms.stiffness * select.transpose();
  k_reduced.makeCompressed();
  const Eigen::VectorXd f_gamma = select * terms.force_gamma;
  Eigen::SparseLU<Eigen::SparseMatrix<double>, Eigen::COLAMDOrdering<int>> solver;
  solver.compute(k_reduced);
  if (solver.info() != Eigen::Success) {
    throw EngineError(ErrorCode::kBadPacking,
                      "the stiffness matrix is singular (a floppy mode beyond the global "
                      "translations): " +
                          solver.lastErrorMessage());
  }
  const Eigen::VectorXd dq = solver.solve(f_gamma);
  const double norm = f_gamma.norm();
  out.solver_residual = norm > 0.0 ? (k_reduced * dq - f_gamma).norm() / norm : 0.0;
  out.nonaffine_correction = (select * terms.stress_q).dot(dq);
  out.storage_modulus = out.affine_modulus + out.nonaffine_correction;
  if (!std::isfinite(out.storage_modulus)) {
    throw EngineError(ErrorCode::kBadPacking,
                      "the stiffness matrix is singular (G'_0 is not finite)");
  }
  if (options.want_displacements) {
    out.state = state;
    const Eigen::VectorXd full = select.transpose() * dq;
    out.dx.assign(n, 0.0);
    out.dy.assign(n, 0.0);
    out.dtheta.assign(n, 0.0);
    // The translation is arbitrary (one particle pinned): remove the network's mean.
    double mean_x = 0.0, mean_y = 0.0;
    for (int p = 0; p < n; ++p) {
      if (rattler[p]) continue;
      mean_x += full[per * p] / (n - out.rattlers);
      mean_y += full[per * p + 1] / (n - out.rattlers);
    }
    for (int p = 0; p < n; ++p) {
      if (rattler[p]) continue;
      out.dx[p] = full[per * p] - mean_x;
      out.dy[p] = full[per * p + 1] - mean_y;
      if (per == 3) out.dtheta[p] = full[per * p + 2];
    }
  }
  out.wall_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace granrheo::engine
