#include "dynamics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <string>

#include "granrheo/engine/errors.h"

namespace granrheo::engine::detail {
namespace {

uint64_t pair_key(int id_a, int id_b) {
  const auto low = static_cast<uint64_t>(std::min(id_a, id_b));
  const auto high = static_cast<uint64_t>(std::max(id_a, id_b));
  return (low << 32) | high;
}

double wrap(double value, double length) {
  double wrapped = value - length * std::floor(value / length);
  // floor() can leave exactly `length` for tiny negative values.
  if (wrapped >= length) wrapped -= length;
  if (wrapped < 0.0) wrapped = 0.0;
  return wrapped;
}

void check_packing(const Packing& packing) {
  const size_t n = packing.x.size();
  if (n == 0) throw EngineError(ErrorCode::kBadPacking, "packing has no particles");
  if (packing.y.size() != n || packing.vx.size() != n || packing.vy.size() != n ||
      packing.spin.size() != n || packing.diameter.size() != n) {
    throw EngineError(ErrorCode::kBadPacking,
                      "packing arrays differ in length (x, y, vx, vy, spin, diameter)");
  }
  if (!(std::isfinite(packing.box_length) && packing.box_length > 0.0)) {
    throw EngineError(ErrorCode::kBadPacking, "packing box_length must be finite and > 0");
  }
  for (size_t i = 0; i < n; ++i) {
    if (!(std::isfinite(packing.diameter[i]) && packing.diameter[i] > 0.0)) {
      throw EngineError(ErrorCode::kBadPacking,
                        "particle " + std::to_string(i) + " has a diameter that is not > 0");
    }
    if (!std::isfinite(packing.x[i]) || !std::isfinite(packing.y[i]) ||
        !std::isfinite(packing.vx[i]) || !std::isfinite(packing.vy[i]) ||
        !std::isfinite(packing.spin[i])) {
      throw EngineError(ErrorCode::kBadPacking,
                        "particle " + std::to_string(i) + " has a non-finite coordinate");
    }
  }
}

}  // namespace

Dynamics::Dynamics(const Packing& packing, const ContactCoefficients& contact_coefficients,
                   double neighbour_skin)
    : coefficients(contact_coefficients), box_length(packing.box_length), skin(neighbour_skin) {
  check_packing(packing);
  const int n = packing.size();
  id.resize(n);
  std::iota(id.begin(), id.end(), 0);
  slot_of_id_ = id;
  s = packing.x;
  y = packing.y;
  vx = packing.vx;
  vy = packing.vy;
  spin = packing.spin;
  diameter = packing.diameter;
  for (double d : diameter) {
    const double m = d * d;
    const double inertia_i = m * d * d / 8.0;
    mass.push_back(m);
    inertia.push_back(inertia_i);
    inverse_mass.push_back(1.0 / m);
    inverse_inertia.push_back(1.0 / inertia_i);
    max_diameter = std::max(max_diameter, d);
  }
  ax.assign(n, 0.0);
  ay.assign(n, 0.0);
  spin_acceleration.assign(n, 0.0);
  fx.assign(n, 0.0);
  fy.assign(n, 0.0);
  torque.assign(n, 0.0);
  loop_s0 = s;
  loop_y0 = y;
  loop_area.assign(n, 0.0);
}

void Dynamics::add_newton_term(double gddot) {
  const int n = size();
  for (int i = 0; i < n; ++i) ax[i] -= gddot * wrap(y[i], box_length);
}

void Dynamics::initialize(double gamma, double gdot, double dt, double gddot) {
  compute_forces(gamma, gdot, dt);
  const int n = size();
  double kinetic = 0.0;
  double translational = 0.0;
  for (int i = 0; i < n; ++i) {
    ay[i] = fy[i] * inverse_mass[i];
    ax[i] = fx[i] * inverse_mass[i] - gdot * vy[i];
    const double v2 = mass[i] * (vx[i] * vx[i] + vy[i] * vy[i]);
    translational += v2;
    kinetic += 0.5 * v2;
    if (coefficients.frictional()) {
      spin_acceleration[i] = torque[i] * inverse_inertia[i];
      kinetic += 0.5 * inertia[i] * spin[i] * spin[i];
    }
  }
  if (gddot != 0.0) add_newton_term(gddot);
  kinetic_energy_ = kinetic;
  kinetic_sum_ = translational;
}

const ForceTotals& Dynamics::step(double dt, double gamma_mid, double gamma_end, double gdot_end,
                                  bool diagnostics, double gddot_end) {
  const int n = size();
  const double half = 0.5 * dt;
  for (int i = 0; i < n; ++i) {
    const double vx_half = vx[i] + half * ax[i];
    const double vy_half = vy[i] + half * ay[i];
    const double s_old = s[i];
    const double y_old = y[i];
    const double s_new = s_old + dt * (vx_half - gamma_mid * vy_half);
    const double y_new = y_old + dt * vy_half;
    if (track_loop_area) {
      loop_area[i] += 0.5 * ((s_old - loop_s0[i]) + (s_new - loop_s0[i])) * (y_new - y_old);
    }
    s[i] = s_new;
    y[i] = y_new;
    vx[i] = vx_half;
    vy[i] = vy_half;
  }
  const bool frictional = coefficients.frictional();
  if (frictional) {
    for (int i = 0; i < n; ++i) spin[i] += half * spin_acceleration[i];
  }
  compute_forces(gamma_end, gdot_end, dt, diagnostics);
  double translational = 0.0;
  double normal_power = 0.0;
  const bool newton = gddot_end != 0.0;
  for (int i = 0; i < n; ++i) {
    ay[i] = fy[i] * inverse_mass[i];
    vy[i] += half * ay[i];
    ax[i] = fx[i] * inverse_mass[i] - gdot_end * vy[i];
    if (newton) ax[i] -= gddot_end * wrap(y[i], box_length);
    vx[i] += half * ax[i];
    translational += mass[i] * (vx[i] * vx[i] + vy[i] * vy[i]);
    normal_power += normal_damping_x[i] * vx[i] + normal_damping_y[i] * vy[i];
  }
  double kinetic = 0.5 * translational;
  totals_.normal_dashpot_loss = -dt * (normal_power + gdot_end * totals_.normal_affine);
  if (frictional) {
    double rotational = 0.0;
    double tangential_power = 0.0;
    for (int i = 0; i < n; ++i) {
      spin_acceleration[i] = torque[i] * inverse_inertia[i];
      spin[i] += half * spin_acceleration[i];
      rotational += inertia[i] * spin[i] * spin[i];
      tangential_power += tangential_damping_x[i] * vx[i] + tangential_damping_y[i] * vy[i] +
                          tangential_damping_torque[i] * spin[i];
    }
    kinetic += 0.5 * rotational;
    const double tangential_total = -dt * (tangential_power + gdot_end * totals_.tangential_affine);
    totals_.sliding_loss = totals_.sliding_half_step_loss - totals_.sliding_spring_change;
    totals_.tangential_dashpot_loss = tangential_total - totals_.sliding_half_step_loss;
  }
  kinetic_energy_ = kinetic;
  kinetic_sum_ = translational;
  return totals_;
}

double Dynamics::kinetic_temperature() const { return kinetic_sum_ / size(); }

void Dynamics::rescale(double factor) {
  for (double& value : s) value *= factor;
  for (double& value : y) value *= factor;
  box_length *= factor;
  force_rebuild_ = true;
}

const ForceTotals& Dynamics::compute_forces(double gamma, double gdot, double dt,
                                            bool diagnostics) {
  if (needs_rebuild(gamma)) rebuild(gamma);
  const bool frictional = coefficients.frictional();
  const bool paper = coefficients.law == ContactLaw::kPaper;
  if (diagnostics) {
    if (!frictional) {
      force_loop<false, ContactLaw::kPaper, true>(gamma, gdot, dt);
    } else if (paper) {
      force_loop<true, ContactLaw::kPaper, true>(gamma, gdot, dt);
    } else {
      force_loop<true, ContactLaw::kLammps, true>(gamma, gdot, dt);
    }
  } else {
    if (!frictional) {
      force_loop<false, ContactLaw::kPaper, false>(gamma, gdot, dt);
    } else if (paper) {
      force_loop<true, ContactLaw::kPaper, false>(gamma, gdot, dt);
    } else {
      force_loop<true, ContactLaw::kLammps, false>(gamma, gdot, dt);
    }
  }
  return totals_;
}

template <bool kFrictional, ContactLaw kLaw, bool kDiagnostics>
void Dynamics::force_loop(double gamma, double gdot, double dt) {
  const int n = size();
  for (std::vector<double>* values : {&fx, &fy, &normal_damping_x, &normal_damping_y}) {
    values->assign(n, 0.0);
  }
  if constexpr (kFrictional) {
    for (std::vector<double>* values :
         {&torque, &tangential_damping_x, &tangential_damping_y, &tangential_damping_torque}) {
      values->assign(n, 0.0);
    }
  }
  ForceTotals totals;
  const ContactCoefficients c = coefficients;
  const double* __restrict pos_s = s.data();
  const double* __restrict pos_y = y.data();
  const double* __restrict vel_x = vx.data();
  const double* __restrict vel_y = vy.data();
  const double* __restrict vel_w = spin.data();
  const double* __restrict diam = diameter.data();
  double* __restrict force_x = fx.data();
  double* __restrict force_y = fy.data();
  double* __restrict torques = torque.data();
  double* __restrict damp_nx = normal_damping_x.data();
  double* __restrict damp_ny = normal_damping_y.data();
  double* __restrict damp_tx = tangential_damping_x.data();
  double* __restrict damp_ty = tangential_damping_y.data();
  double* __restrict damp_tw = tangential_damping_torque.data();
  const int* __restrict partners = partner_.data();
  const double* __restrict shifts_s = shift_s_.data();
  const double* __restrict shifts_y = shift_y_.data();
  double* __restrict histories = history_.data();
  for (int i = 0; i < n; ++i) {
    const double si = pos_s[i];
    const double yi = pos_y[i];
    const double vxi = vel_x[i];
    const double vyi = vel_y[i];
    const double wi = kFrictional ? vel_w[i] : 0.0;
    const double di = diam[i];
    double fxi = 0.0, fyi = 0.0, ti = 0.0;
    double dnxi = 0.0, dnyi = 0.0;
    double dtxi = 0.0, dtyi = 0.0, dtwi = 0.0;
    const int end = list_start_[i + 1];
    for (int e = list_start_[i]; e < end; ++e) {
      const int j = partners[e];
      const double dy = yi - pos_y[j] - shifts_y[e];
      const double dx = si - pos_s[j] - shifts_s[e] + gamma * dy;
      const double r2 = dx * dx + dy * dy;
      const double dij = 0.5 * (di + diam[j]);
      if (r2 >= dij * dij) {
        if constexpr (kFrictional) {
          // A contact that opens forgets u_t; its frozen spring energy is lost (SPEC.md).
          const double ut = histories[e];
          if (ut != 0.0) {
            totals.frozen_loss += 0.5 * c.kt * ut * ut;
            histories[e] = 0.0;
          }
        }
        continue;
      }
      const double dvx = vxi - vel_x[j] + gdot * dy;
      const double dvy = vyi - vel_y[j];
      // The fixed normal for coincident centres, antisymmetric in the pair's ids.
      const double orientation = r2 > 0.0 || id[i] < id[j] ? 1.0 : -1.0;
      double unused_history = 0.0;
      double& ut = kFrictional ? histories[e] : unused_history;
      const ContactResult contact =
          evaluate_contact<kFrictional, kLaw>(c, dx, dy, r2, dij, dvx, dvy, di, diam[j], wi,
                                              kFrictional ? vel_w[j] : 0.0, orientation, dt, ut);
      fxi += contact.fx;
      fyi += contact.fy;
      force_x[j] -= contact.fx;
      force_y[j] -= contact.fy;
      const double normal_x = contact.normal_damping * contact.nx;
      const double normal_y = contact.normal_damping * contact.ny;
      dnxi += normal_x;
      dnyi += normal_y;
      damp_nx[j] -= normal_x;
      damp_ny[j] -= normal_y;
      totals.normal_affine += normal_x * dy;
      if constexpr (kFrictional) {
        ti += contact.torque_i;
        torques[j] += contact.torque_j;
        // t_ij = (-n_y, n_x).
        const double f = contact.tangential_dissipative;
        dtxi -= f * contact.ny;
        dtyi += f * contact.nx;
        dtwi -= contact.arm_i * f;
        damp_tx[j] += f * contact.ny;
        damp_ty[j] -= f * contact.nx;
        damp_tw[j] -= contact.arm_j * f;
        totals.tangential_affine -= f * contact.ny * dy;
        if (contact.sliding) {
          totals.sliding_half_step_loss += contact.sliding_loss_rate * dt;
          totals.sliding_spring_change += contact.sliding_spring_change;
          if constexpr (kDiagnostics) totals.sliding_contacts += 1;
        }
      }
      totals.virial_xy += dx * contact.fy + dy * contact.fx;
      if constexpr (kDiagnostics) {
        totals.virial_trace += dx * contact.fx + dy * contact.fy;
        totals.spring_energy += contact.spring_energy;
        totals.max_overlap_ratio = std::max(totals.max_overlap_ratio, contact.overlap_ratio);
        totals.contacts += 1;
      }
    }
    force_x[i] += fxi;
    force_y[i] += fyi;
    damp_nx[i] += dnxi;
    damp_ny[i] += dnyi;
    if constexpr (kFrictional) {
      torques[i] += ti;
      damp_tx[i] += dtxi;
      damp_ty[i] += dtyi;
      damp_tw[i] += dtwi;
    }
  }
  totals.has_diagnostics = kDiagnostics;
  totals_ = totals;
}

bool Dynamics::needs_rebuild(double gamma) const {
  if (force_rebuild_) return true;
  const int n = size();
  double max_displacement2 = 0.0;
  for (int i = 0; i < n; ++i) {
    const double dy = y[i] - y_at_build_[i];
    const double dx = s[i] - s_at_build_[i] + gamma * dy;
    max_displacement2 = std::max(max_displacement2, dx * dx + dy * dy);
  }
  const double largest = std::sqrt(max_displacement2);
  return 2.0 * largest + std::fabs(gamma - gamma_at_build_) * (max_diameter + 2.0 * largest) >=
         skin;
}

void Dynamics::apply_permutation(const std::vector<int>& order) {
  const int n = size();
  auto permute = [&](std::vector<double>& values) {
    scratch_double_.resize(n);
    for (int k = 0; k < n; ++k) scratch_double_[k] = values[order[k]];
    values.swap(scratch_double_);
  };
  for (std::vector<double>* values :
       {&s, &y, &vx, &vy, &spin, &ax, &ay, &spin_acceleration, &diameter, &inverse_mass,
        &inverse_inertia, &mass, &inertia, &fx, &fy, &torque, &loop_s0, &loop_y0, &loop_area}) {
    permute(*values);
  }
  scratch_int_.resize(n);
  for (int k = 0; k < n; ++k) scratch_int_[k] = id[order[k]];
  id.swap(scratch_int_);
  for (int k = 0; k < n; ++k) slot_of_id_[id[k]] = k;
}

void Dynamics::rebuild(double gamma) {
  const int n = size();
  const double length = box_length;
  // Histories by particle ids, so they survive re-sorting and the new list layout.
  carried_.clear();
  if (coefficients.frictional()) {
    for (int i = 0; i < n && !list_start_.empty(); ++i) {
      for (int e = list_start_[i]; e < list_start_[i + 1]; ++e) {
        if (history_[e] != 0.0)
          carried_.emplace_back(pair_key(id[i], id[partner_[e]]), history_[e]);
      }
    }
    std::sort(carried_.begin(), carried_.end());
  }

  // Cells in (s, y): wide enough in s for the tilt of the real-space cutoff circle.
  const double cutoff = max_diameter + skin;
  const int cells_s = std::max(1, static_cast<int>(length / (cutoff * (1.0 + std::fabs(gamma)))));
  const int cells_y = std::max(1, static_cast<int>(length / cutoff));
  const int cell_count = cells_s * cells_y;
  auto cell_of = [&](double s_value, double y_value) {
    const int cs =
        std::min(cells_s - 1, static_cast<int>(wrap(s_value, length) / length * cells_s));
    const int cy =
        std::min(cells_y - 1, static_cast<int>(wrap(y_value, length) / length * cells_y));
    return cy * cells_s + cs;
  };

  // Counting sort of the particles by cell (stable: ties keep their memory order).
  cell_of_slot_.resize(n);
  cell_start_.assign(cell_count + 1, 0);
  for (int i = 0; i < n; ++i) {
    cell_of_slot_[i] = cell_of(s[i], y[i]);
    cell_start_[cell_of_slot_[i] + 1] += 1;
  }
  for (int c = 0; c < cell_count; ++c) cell_start_[c + 1] += cell_start_[c];
  order_.resize(n);
  {
    scratch_int_.assign(cell_start_.begin(), cell_start_.end() - 1);
    for (int i = 0; i < n; ++i) order_[scratch_int_[cell_of_slot_[i]]++] = i;
  }
  apply_permutation(order_);

  // The list: for each i, partners j > i in the (deduplicated) 3 x 3 stencil of cells.
  list_start_.assign(n + 1, 0);
  partner_.clear();
  shift_s_.clear();
  shift_y_.clear();
  int stencil[9];
  for (int i = 0; i < n; ++i) {
    const int cell = cell_of(s[i], y[i]);
    const int cs = cell % cells_s;
    const int cy = cell / cells_s;
    int stencil_size = 0;
    for (int oy = -1; oy <= 1; ++oy) {
      for (int os = -1; os <= 1; ++os) {
        const int neighbour =
            ((cy + oy + cells_y) % cells_y) * cells_s + (cs + os + cells_s) % cells_s;
        if (std::find(stencil, stencil + stencil_size, neighbour) == stencil + stencil_size) {
          stencil[stencil_size++] = neighbour;
        }
      }
    }
    candidates_.clear();
    const double si = wrap(s[i], length);
    const double yi = wrap(y[i], length);
    for (int k = 0; k < stencil_size; ++k) {
      for (int j = cell_start_[stencil[k]]; j < cell_start_[stencil[k] + 1]; ++j) {
        if (j <= i) continue;
        double dy = yi - wrap(y[j], length);
        dy -= length * std::round(dy / length);
        double ds = si - wrap(s[j], length);
        ds -= length * std::round(ds / length);
        const double dx = ds + gamma * dy;
        const double reach = 0.5 * (diameter[i] + diameter[j]) + skin;
        if (dx * dx + dy * dy >= reach * reach) continue;
        const double shift_s = length * std::round((s[i] - s[j] - ds) / length);
        const double shift_y = length * std::round((y[i] - y[j] - dy) / length);
        candidates_.push_back({j, {shift_s, shift_y}});
      }
    }
    std::sort(candidates_.begin(), candidates_.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    for (const auto& candidate : candidates_) {
      partner_.push_back(candidate.first);
      shift_s_.push_back(candidate.second.first);
      shift_y_.push_back(candidate.second.second);
    }
    list_start_[i + 1] = static_cast<int>(partner_.size());
  }

  history_.assign(partner_.size(), 0.0);
  if (!carried_.empty()) {
    for (int i = 0; i < n; ++i) {
      for (int e = list_start_[i]; e < list_start_[i + 1]; ++e) {
        const uint64_t key = pair_key(id[i], id[partner_[e]]);
        auto found =
            std::lower_bound(carried_.begin(), carried_.end(), std::make_pair(key, -HUGE_VAL));
        if (found != carried_.end() && found->first == key) history_[e] = found->second;
      }
    }
  }
  s_at_build_ = s;
  y_at_build_ = y;
  gamma_at_build_ = gamma;
  force_rebuild_ = false;
  builds_ += 1;
}

double Dynamics::tangential_displacement(int id_a, int id_b) const {
  const int a = slot(id_a);
  const int b = slot(id_b);
  const int i = std::min(a, b);
  const int j = std::max(a, b);
  if (list_start_.empty()) return 0.0;
  for (int e = list_start_[i]; e < list_start_[i + 1]; ++e) {
    if (partner_[e] == j) return history_[e];
  }
  return 0.0;
}

bool Dynamics::set_tangential_displacement(int id_a, int id_b, double value) {
  const int a = slot(id_a);
  const int b = slot(id_b);
  const int i = std::min(a, b);
  const int j = std::max(a, b);
  if (list_start_.empty()) return false;
  for (int e = list_start_[i]; e < list_start_[i + 1]; ++e) {
    if (partner_[e] == j) {
      history_[e] = value;
      return true;
    }
  }
  return false;
}

Packing Dynamics::packing(double gamma) const {
  const int n = size();
  Packing out;
  out.box_length = box_length;
  out.x.resize(n);
  out.y.resize(n);
  out.vx.resize(n);
  out.vy.resize(n);
  out.spin.resize(n);
  out.diameter.resize(n);
  for (int k = 0; k < n; ++k) {
    const int particle = id[k];
    const double y_wrapped = wrap(y[k], box_length);
    out.x[particle] = wrap(s[k] + gamma * y_wrapped, box_length);
    out.y[particle] = y_wrapped;
    out.vx[particle] = vx[k];
    out.vy[particle] = vy[k];
    out.spin[particle] = spin[k];
    out.diameter[particle] = diameter[k];
  }
  return out;
}

}  // namespace granrheo::engine::detail

namespace granrheo::engine::detail {

void check_divergence(const Dynamics& dynamics, int64_t step, const char* context,
                      bool check_overlap) {
  // A runaway: mean kinetic energy above 1e4 kn d0^2 per particle (speeds of ~100 d0/t0, a
  // particle crossing several diameters per step); a sheared packing stays far below.
  constexpr double kMaxKineticEnergyPerParticle = 1e4;
  constexpr double kMaxOverlapRatio = 0.5;
  const double kinetic = dynamics.kinetic_energy();
  char buffer[160];
  if (!std::isfinite(kinetic) || kinetic > kMaxKineticEnergyPerParticle * dynamics.size()) {
    std::snprintf(buffer, sizeof buffer, "%s: blew up at step %lld (kinetic energy %.3g)", context,
                  static_cast<long long>(step), kinetic);
    throw EngineError(ErrorCode::kDiverged, buffer);
  }
  const double overlap = dynamics.totals().max_overlap_ratio;
  if (check_overlap && dynamics.totals().has_diagnostics && !(overlap <= kMaxOverlapRatio)) {
    std::snprintf(buffer, sizeof buffer,
                  "%s: blew up at step %lld (overlap %.3g of a contact distance)", context,
                  static_cast<long long>(step), overlap);
    throw EngineError(ErrorCode::kDiverged, buffer);
  }
}

}  // namespace granrheo::engine::detail
