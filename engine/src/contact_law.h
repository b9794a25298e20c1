// The contact law of SPEC.md "Contact forces" as one scalar evaluator, used by the scalar force
// loop (force_loop_scalar.cc) for both laws and by the AVX2 loop for the contacts it does not
// take four at a time. The AVX2 loop evaluates the paper's law with its own vector copy,
// contact_law_avx2.h, which tests/engine/vector_law_test.cc holds bit-identical to this one
// field by field. The O(N^2) reference the loops are tested against (reference_forces.cc)
// transcribes the laws again on its own, so a slip here shows there.
//
// REQUIRES of callers: the pair touches (r^2 < d_ij^2); r_ij = r_i - r_j is the minimum-image
// separation; dv = v_i - v_j is the relative LAB velocity (peculiar difference plus
// gdot * y_ij along x).
#pragma once

#include <cmath>

#include "granrheo/contract/params.h"

namespace granrheo::engine::detail {

struct ContactCoefficients {
  double kn = 1.0;
  double kt = 0.2;
  double eta_n = 1.0;
  double eta_t = 1.0;
  double mu = 0.5;
  contract::ContactLaw law = contract::ContactLaw::kPaper;

  static ContactCoefficients from(const contract::Params& params) {
    return {params.kn, params.kt, params.eta_n, params.eta_t, params.mu, params.contact_law};
  }
  // mu = 0 carries no tangential history and no rotation (the tangential force is zero
  // under both laws).
  bool frictional() const { return mu > 0.0; }
};

// One evaluated contact. Forces are split so that the caller can book the dissipation of each
// channel with the integer-time velocity once the step's velocities are known (dynamics.h).
struct ContactResult {
  double nx = 0.0;  // unit normal n_ij (t_ij = (-ny, nx))
  double ny = 0.0;
  double fx = 0.0;  // total force on i (j receives the opposite)
  double fy = 0.0;
  double torque_i = 0.0;
  double torque_j = 0.0;
  double arm_i = 0.0;  // torque arms: torque = -arm * (tangential force)
  double arm_j = 0.0;
  double normal_damping = 0.0;  // -eta_n v_n, along n
  // The dissipative tangential force along t: the dashpot -eta_t v_t on a sticking contact,
  // the whole F_t on a sliding one.
  double tangential_dissipative = 0.0;
  // Sliding contacts: -F_t v_t with the velocities given (per unit time).
  double sliding_loss_rate = 0.0;
  // LAMMPS law only: change of kt u_t^2/2 by the spring reset of a sliding contact, which the
  // sliding channel subtracts from the contact's work.
  double sliding_spring_change = 0.0;
  double spring_energy = 0.0;  // kn u_n^2/2 + kt u_t^2/2 after this evaluation
  double overlap_ratio = 0.0;  // -u_n / d_ij
  bool sliding = false;
};

// Evaluates the contact between i and j at separation (dx, dy) with r2 = dx^2 + dy^2 and
// contact distance dij = (d_i + d_j)/2. `tangential_displacement` is the pair's u_t and is
// advanced as the law says. `coincident_normal_x` (+1 or -1) is the x component of the fixed
// unit normal used when the centres coincide (r = 0): the caller makes it antisymmetric in
// (i, j) so that the pair still obeys Newton's third law.
template <bool kFrictional, contract::ContactLaw kLaw>
inline ContactResult evaluate_contact(const ContactCoefficients& c, double dx, double dy, double r2,
                                      double dij, double dvx, double dvy, double di, double dj,
                                      double wi, double wj, double coincident_normal_x, double dt,
                                      double& tangential_displacement) {
  ContactResult out;
  const double r = std::sqrt(r2);
  double nx = coincident_normal_x;
  double ny = 0.0;
  if (r > 0.0) {
    const double inv_r = 1.0 / r;
    nx = dx * inv_r;
    ny = dy * inv_r;
  }
  out.nx = nx;
  out.ny = ny;
  const double un = r - dij;  // < 0 in contact
  const double vn = dvx * nx + dvy * ny;
  const double elastic = -c.kn * un;  // F_el > 0
  out.normal_damping = -c.eta_n * vn;
  const double fn = elastic + out.normal_damping;  // along n, not clamped (SPEC.md)
  out.overlap_ratio = -un / dij;
  if constexpr (kFrictional) {
    // t_ij = (-n_y, n_x); the contact point of i moves with v_i - (d_i/2) w_i t_ij.
    const double tx = -ny;
    const double ty = nx;
    const double vt = dvx * tx + dvy * ty - 0.5 * (di * wi + dj * wj);
    double& ut = tangential_displacement;
    double ft = 0.0;
    out.arm_i = 0.5 * di;
    out.arm_j = 0.5 * dj;
    if constexpr (kLaw == contract::ContactLaw::kPaper) {
      // Paper: Coulomb cap mu F_el on the trial force; the spring is frozen while sliding.
      const double trial = -(c.kt * ut + c.eta_t * vt);
      const double critical = c.mu * elastic;
      if (std::fabs(trial) < critical) {
        ft = trial;
        out.tangential_dissipative = -c.eta_t * vt;
        ut += vt * dt;
      } else {
        ft = trial >= 0.0 ? critical : -critical;
        out.sliding = true;
        out.tangential_dissipative = ft;
        out.sliding_loss_rate = -ft * vt;
      }
    } else {
      // LAMMPS `tangential linear_history` (pair_granular.cpp, 29 Sep 2021): the history
      // advances first; the cap is mu |F_el + F_damp| on spring + dashpot; when sliding the
      // spring is reset so that spring + dashpot equals the cap. LAMMPS tests the history
      // after this step's update, so a contact that slides on the step it forms is capped and
      // reset too; only a history that is exactly zero after the update gets no tangential
      // force (history_test.cc checks this against LAMMPS). In 2D the history stays along
      // t_ij, so LAMMPS's rotation into the tangent plane (which keeps its magnitude) leaves
      // the scalar u_t unchanged. Torque arm r_i - delta/2.
      const double previous = ut;
      ut += vt * dt;
      const double trial = -(c.kt * ut + c.eta_t * vt);
      const double critical = c.mu * std::fabs(fn);
      if (std::fabs(trial) > critical) {
        out.sliding = true;
        if (ut != 0.0) {
          ft = trial >= 0.0 ? critical : -critical;
          ut = -(ft + c.eta_t * vt) / c.kt;
        }
        out.tangential_dissipative = ft;
        out.sliding_loss_rate = -ft * vt;
        out.sliding_spring_change = 0.5 * c.kt * (ut * ut - previous * previous);
      } else {
        ft = trial;
        out.tangential_dissipative = -c.eta_t * vt;
      }
      const double half_overlap = -0.5 * un;
      out.arm_i -= half_overlap;
      out.arm_j -= half_overlap;
    }
    out.fx = fn * nx + ft * tx;
    out.fy = fn * ny + ft * ty;
    out.torque_i = -out.arm_i * ft;
    out.torque_j = -out.arm_j * ft;
    out.spring_energy = 0.5 * c.kn * un * un + 0.5 * c.kt * ut * ut;
  } else {
    out.fx = fn * nx;
    out.fy = fn * ny;
    out.spring_energy = 0.5 * c.kn * un * un;
  }
  return out;
}

}  // namespace granrheo::engine::detail
