#include "reference_forces.h"

#include <cmath>

namespace granrheo::engine::detail {
namespace {

// One contact, transcribed from SPEC.md "Contact forces" (and, for the LAMMPS variant, from
// its "Cross-checking against LAMMPS") on its own, without the fast path's evaluator
// (contact_law.h), so that a slip in that evaluator shows as a difference here.
struct Contact {
  double fx = 0.0, fy = 0.0;  // force on i
  double torque_i = 0.0, torque_j = 0.0;
  double spring_energy = 0.0;
  bool sliding = false;
};

Contact transcribed_contact(const ContactCoefficients& c, double dx, double dy, double d_ij,
                            double dvx, double dvy, double d_i, double d_j, double w_i, double w_j,
                            double dt, double& u_t) {
  Contact out;
  const double r = std::hypot(dx, dy);
  // n_ij = r_ij / r_ij (a fixed unit normal when the centres coincide), t_ij = (-y, x) / r.
  const double nx = r > 0.0 ? dx / r : 1.0;
  const double ny = r > 0.0 ? dy / r : 0.0;
  const double tx = -ny, ty = nx;
  const double u_n = r - d_ij;
  const double v_n = dvx * nx + dvy * ny;
  const double f_n = -(c.kn * u_n + c.eta_n * v_n);
  const double f_el = -c.kn * u_n;
  double f_t = 0.0;
  double arm_i = d_i / 2, arm_j = d_j / 2;
  if (c.mu > 0.0) {  // mu = 0: no tangential force and no history (contact_law.h)
    const double v_t = dvx * tx + dvy * ty - (d_i * w_i + d_j * w_j) / 2;
    if (c.law == contract::ContactLaw::kPaper) {
      // Trial force on the current u_t; sticking below mu F_el, else mu F_el sgn(F~) with
      // u_t frozen.
      const double trial = -(c.kt * u_t + c.eta_t * v_t);
      if (std::fabs(trial) < c.mu * f_el) {
        f_t = trial;
        u_t += v_t * dt;
      } else {
        f_t = (trial >= 0.0 ? 1.0 : -1.0) * c.mu * f_el;
        out.sliding = true;
      }
    } else {
      // LAMMPS: the history advances first; spring + dashpot capped at mu |F_n| (dashpot
      // included), the spring reset to match the cap; a history of exactly 0 gives no force.
      u_t += v_t * dt;
      const double trial = -(c.kt * u_t + c.eta_t * v_t);
      const double cap = c.mu * std::fabs(f_n);
      f_t = trial;
      if (std::fabs(trial) > cap) {
        out.sliding = true;
        f_t = 0.0;
        if (u_t != 0.0) {
          f_t = (trial >= 0.0 ? 1.0 : -1.0) * cap;
          u_t = -(f_t + c.eta_t * v_t) / c.kt;
        }
      }
      arm_i = d_i / 2 + u_n / 2;  // r_i - delta / 2, delta = -u_n
      arm_j = d_j / 2 + u_n / 2;
    }
  }
  out.fx = f_n * nx + f_t * tx;
  out.fy = f_n * ny + f_t * ty;
  out.torque_i = -arm_i * f_t;
  out.torque_j = -arm_j * f_t;
  out.spring_energy = c.kn * u_n * u_n / 2 + (c.mu > 0.0 ? c.kt * u_t * u_t / 2 : 0.0);
  return out;
}

ReferenceForces compute(const ContactCoefficients& c, ReferenceSystem& system) {
  const int n = static_cast<int>(system.x.size());
  const double length = system.box_length;
  ReferenceForces out;
  out.fx.assign(n, 0.0);
  out.fy.assign(n, 0.0);
  out.torque.assign(n, 0.0);
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      // SPEC.md minimum image of r_ij = r_i - r_j.
      double dy = system.y[i] - system.y[j];
      const double k = std::round(dy / length);
      dy -= k * length;
      double dx = system.x[i] - system.x[j] - k * system.gamma * length;
      dx -= length * std::round(dx / length);
      const double r2 = dx * dx + dy * dy;
      const double dij = 0.5 * (system.diameter[i] + system.diameter[j]);
      const auto key = std::make_pair(i, j);
      if (r2 >= dij * dij) {
        auto found = system.tangential_displacement.find(key);
        if (found != system.tangential_displacement.end()) {
          out.frozen_loss += 0.5 * c.kt * found->second * found->second;
          system.tangential_displacement.erase(found);
        }
        continue;
      }
      const double dvx = system.vx[i] - system.vx[j] + system.gdot * dy;
      const double dvy = system.vy[i] - system.vy[j];
      double ut = 0.0;
      auto found = system.tangential_displacement.find(key);
      if (found != system.tangential_displacement.end()) ut = found->second;
      const Contact contact =
          transcribed_contact(c, dx, dy, dij, dvx, dvy, system.diameter[i], system.diameter[j],
                              system.spin[i], system.spin[j], system.dt, ut);
      if (ut != 0.0) {
        system.tangential_displacement[key] = ut;
      } else if (found != system.tangential_displacement.end()) {
        system.tangential_displacement.erase(found);
      }
      out.fx[i] += contact.fx;
      out.fy[i] += contact.fy;
      out.fx[j] -= contact.fx;
      out.fy[j] -= contact.fy;
      out.torque[i] += contact.torque_i;
      out.torque[j] += contact.torque_j;
      out.virial_xy += dx * contact.fy + dy * contact.fx;
      out.virial_trace += dx * contact.fx + dy * contact.fy;
      out.spring_energy += contact.spring_energy;
      out.contacts += 1;
      out.sliding_contacts += contact.sliding ? 1 : 0;
    }
  }
  return out;
}

}  // namespace

ReferenceForces compute_reference_forces(const ContactCoefficients& coefficients,
                                         ReferenceSystem& system) {
  return compute(coefficients, system);
}

}  // namespace granrheo::engine::detail
