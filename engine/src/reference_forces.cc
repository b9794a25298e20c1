#include "reference_forces.h"

#include <cmath>

namespace granrheo::engine::detail {
namespace {

template <bool kFrictional, ContactLaw kLaw>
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
      const ContactResult contact = evaluate_contact<kFrictional, kLaw>(
          c, dx, dy, r2, dij, dvx, dvy, system.diameter[i], system.diameter[j], system.spin[i],
          system.spin[j], 1.0, system.dt, ut);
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
  if (!coefficients.frictional()) return compute<false, ContactLaw::kPaper>(coefficients, system);
  if (coefficients.law == ContactLaw::kPaper) {
    return compute<true, ContactLaw::kPaper>(coefficients, system);
  }
  return compute<true, ContactLaw::kLammps>(coefficients, system);
}

}  // namespace granrheo::engine::detail
