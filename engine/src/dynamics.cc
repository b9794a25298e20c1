#include "dynamics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <string>

#include "granrheo/engine/errors.h"

#if GRANRHEO_HAVE_AVX2_KERNEL
#include <immintrin.h>
// An AVX2 clone next to the baseline one, picked at load time (x86-64 only).
#define GRANRHEO_AVX2_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define GRANRHEO_AVX2_CLONES
#endif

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

namespace {

// The integration loops of step(), as free functions compiled twice (AVX2 and baseline, picked
// at load time). Without -ffast-math the compiler keeps every operation's order, so both
// versions compute the same numbers; the sums are written as four partial sums (lane i % 4,
// added as (l0 + l1) + (l2 + l3)) so that it can vectorize them at all.
constexpr int kLanes = 4;

double lane_total(const double* partial) {
  return (partial[0] + partial[1]) + (partial[2] + partial[3]);
}

// v(n+1/2) = v(n) + dt/2 a(n); drift (s, y); the loop areas' trapezoid sums.
GRANRHEO_AVX2_CLONES void drift(int n, double dt, double gamma_mid, bool track_loop_area,
                                double* __restrict s, double* __restrict y, double* __restrict vx,
                                double* __restrict vy, const double* __restrict ax,
                                const double* __restrict ay, const double* __restrict loop_s0,
                                double* __restrict loop_area) {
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
}

// The closing kick of the translational velocities (v_y first, then v_x with SLLOD's -gdot v_y
// term and, when gddot != 0, Newton's -gddot y with y wrapped into [0, L)), with sum m v^2 and
// the normal dashpots' power at the integer-time velocity.
GRANRHEO_AVX2_CLONES void kick_translation(
    int n, double half, double gdot, double gddot, double box_length, const double* __restrict y,
    const double* __restrict fx, const double* __restrict fy, const double* __restrict inverse_mass,
    const double* __restrict mass, const double* __restrict damp_nx,
    const double* __restrict damp_ny, double* __restrict ax, double* __restrict ay,
    double* __restrict vx, double* __restrict vy, double* __restrict translational,
    double* __restrict normal_power) {
  double t[kLanes] = {}, p[kLanes] = {};
  auto one = [&](int i, int lane) {
    ay[i] = fy[i] * inverse_mass[i];
    vy[i] += half * ay[i];
    ax[i] = fx[i] * inverse_mass[i] - gdot * vy[i];
    if (gddot != 0.0) ax[i] -= gddot * wrap(y[i], box_length);
    vx[i] += half * ax[i];
    t[lane] += mass[i] * (vx[i] * vx[i] + vy[i] * vy[i]);
    p[lane] += damp_nx[i] * vx[i] + damp_ny[i] * vy[i];
  };
  int i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    for (int lane = 0; lane < kLanes; ++lane) one(i + lane, lane);
  }
  for (int lane = 0; i < n; ++i, ++lane) one(i, lane);
  *translational = lane_total(t);
  *normal_power = lane_total(p);
}

// The closing kick of the spins, with sum I w^2 and the tangential channel's power.
GRANRHEO_AVX2_CLONES void kick_rotation(
    int n, double half, const double* __restrict torque, const double* __restrict inverse_inertia,
    const double* __restrict inertia, const double* __restrict vx, const double* __restrict vy,
    const double* __restrict damp_tx, const double* __restrict damp_ty,
    const double* __restrict damp_tw, double* __restrict spin_acceleration, double* __restrict spin,
    double* __restrict rotational, double* __restrict tangential_power) {
  double r[kLanes] = {}, p[kLanes] = {};
  auto one = [&](int i, int lane) {
    spin_acceleration[i] = torque[i] * inverse_inertia[i];
    spin[i] += half * spin_acceleration[i];
    r[lane] += inertia[i] * spin[i] * spin[i];
    p[lane] += damp_tx[i] * vx[i] + damp_ty[i] * vy[i] + damp_tw[i] * spin[i];
  };
  int i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    for (int lane = 0; lane < kLanes; ++lane) one(i + lane, lane);
  }
  for (int lane = 0; i < n; ++i, ++lane) one(i, lane);
  *rotational = lane_total(r);
  *tangential_power = lane_total(p);
}

}  // namespace

const ForceTotals& Dynamics::step(double dt, double gamma_mid, double gamma_end, double gdot_end,
                                  bool diagnostics, double gddot_end) {
  const int n = size();
  const double half = 0.5 * dt;
  drift(n, dt, gamma_mid, track_loop_area, s.data(), y.data(), vx.data(), vy.data(), ax.data(),
        ay.data(), loop_s0.data(), loop_area.data());
  const bool frictional = coefficients.frictional();
  if (frictional) {
    for (int i = 0; i < n; ++i) spin[i] += half * spin_acceleration[i];
  }
  compute_forces(gamma_end, gdot_end, dt, diagnostics);
  double translational = 0.0;
  double normal_power = 0.0;
  kick_translation(n, half, gdot_end, gddot_end, box_length, y.data(), fx.data(), fy.data(),
                   inverse_mass.data(), mass.data(), normal_damping_x.data(),
                   normal_damping_y.data(), ax.data(), ay.data(), vx.data(), vy.data(),
                   &translational, &normal_power);
  double kinetic = 0.5 * translational;
  totals_.normal_dashpot_loss = -dt * (normal_power + gdot_end * totals_.normal_affine);
  if (frictional) {
    double rotational = 0.0;
    double tangential_power = 0.0;
    kick_rotation(n, half, torque.data(), inverse_inertia.data(), inertia.data(), vx.data(),
                  vy.data(), tangential_damping_x.data(), tangential_damping_y.data(),
                  tangential_damping_torque.data(), spin_acceleration.data(), spin.data(),
                  &rotational, &tangential_power);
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
#if GRANRHEO_HAVE_AVX2_KERNEL
    if (use_vector_kernel && vector_kernel_available() && (!frictional || paper)) {
      if (frictional) {
        force_loop_avx2<true>(gamma, gdot, dt);
      } else {
        force_loop_avx2<false>(gamma, gdot, dt);
      }
      return totals_;
    }
#endif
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

// The arrays one force evaluation reads and adds into.
struct LoopArrays {
  const double* __restrict s;
  const double* __restrict y;
  const double* __restrict vx;
  const double* __restrict vy;
  const double* __restrict w;
  const double* __restrict diameter;
  double* __restrict fx;
  double* __restrict fy;
  double* __restrict torque;
  double* __restrict damp_nx;
  double* __restrict damp_ny;
  double* __restrict damp_tx;
  double* __restrict damp_ty;
  double* __restrict damp_tw;
  const int* __restrict partner;
  const double* __restrict shift_s;
  const double* __restrict shift_y;
  double* __restrict history;
  const int* __restrict id;
};

namespace {

// One evaluated contact as the force loops book it: every product the sums need, so that
// the AVX2 loop can form them four at a time and both loops then only add.
struct Booking {
  double fx, fy;              // force on i
  double normal_x, normal_y;  // normal dashpot force on i
  double normal_affine;       // normal_x * dy
  double torque_i, torque_j;
  double f_ny, f_nx;         // tangential dissipative force f times n_y, n_x
  double arm_i_f, arm_j_f;   // torque arms times f
  double tangential_affine;  // f n_y dy
  double virial;             // dx F_y + dy F_x
  bool sliding;
  double sliding_loss;  // Coulomb sliding with the half-step velocity, times dt
  double sliding_spring_change;
};

template <bool kFrictional>
inline Booking book(const ContactResult& contact, double dx, double dy, double dt) {
  Booking b;
  b.fx = contact.fx;
  b.fy = contact.fy;
  b.normal_x = contact.normal_damping * contact.nx;
  b.normal_y = contact.normal_damping * contact.ny;
  b.normal_affine = b.normal_x * dy;
  if constexpr (kFrictional) {
    // t_ij = (-n_y, n_x).
    const double f = contact.tangential_dissipative;
    b.torque_i = contact.torque_i;
    b.torque_j = contact.torque_j;
    b.f_ny = f * contact.ny;
    b.f_nx = f * contact.nx;
    b.arm_i_f = contact.arm_i * f;
    b.arm_j_f = contact.arm_j * f;
    b.tangential_affine = b.f_ny * dy;
    b.sliding = contact.sliding;
    b.sliding_loss = contact.sliding_loss_rate * dt;
    b.sliding_spring_change = contact.sliding_spring_change;
  }
  b.virial = dx * contact.fy + dy * contact.fx;
  return b;
}

// The totals a force evaluation adds up over its contacts, each as four partial sums by list
// entry (entry e into lane e % 4, the lanes added as (l0 + l1) + (l2 + l3)): the AVX2 loop
// keeps them as four-wide vector sums, the scalar loop as arrays, and both add the same
// operands in the same order.
struct EntryTotals {
  double normal_affine[4] = {};
  double tangential_affine[4] = {};
  double sliding_half_step_loss[4] = {};
  double sliding_spring_change[4] = {};
  double frozen_loss[4] = {};
  double virial_xy[4] = {};
  int64_t sliding_contacts = 0;  // diagnostics only

  static double total(const double* lanes) { return (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]); }
  void into(ForceTotals& totals) const {
    totals.normal_affine = total(normal_affine);
    totals.tangential_affine = total(tangential_affine);
    totals.sliding_half_step_loss = total(sliding_half_step_loss);
    totals.sliding_spring_change = total(sliding_spring_change);
    totals.frozen_loss = total(frozen_loss);
    totals.virial_xy = total(virial_xy);
    totals.sliding_contacts = sliding_contacts;
  }
};

// What the contacts of one particle i add up, and how one booked contact is added: the
// scalar loop's way. The AVX2 loop adds the same operands into the same sums in the same
// order (a lane's "x - y" is this "x -= y"; the contacts it skips here it adds as zeros, a
// no-op on sums that start at +0), so the two give bit-identical results.
template <bool kFrictional, bool kDiagnostics>
struct RowSums {
  double fx = 0.0, fy = 0.0, torque = 0.0;
  double dnx = 0.0, dny = 0.0;
  double dtx = 0.0, dty = 0.0, dtw = 0.0;

  // The contact's forces on i (into the row sums) and on j.
  void add_particles(const Booking& b, int j, const LoopArrays& a) {
    fx += b.fx;
    fy += b.fy;
    a.fx[j] -= b.fx;
    a.fy[j] -= b.fy;
    dnx += b.normal_x;
    dny += b.normal_y;
    a.damp_nx[j] -= b.normal_x;
    a.damp_ny[j] -= b.normal_y;
    if constexpr (kFrictional) {
      torque += b.torque_i;
      a.torque[j] += b.torque_j;
      dtx -= b.f_ny;
      dty += b.f_nx;
      dtw -= b.arm_i_f;
      a.damp_tx[j] += b.f_ny;
      a.damp_ty[j] -= b.f_nx;
      a.damp_tw[j] -= b.arm_j_f;
    }
  }

  // The contact's share of the totals, in lane e % 4.
  static void add_totals(const Booking& b, EntryTotals& totals, int lane) {
    totals.normal_affine[lane] += b.normal_affine;
    if constexpr (kFrictional) {
      totals.tangential_affine[lane] -= b.tangential_affine;
      if (b.sliding) {
        totals.sliding_half_step_loss[lane] += b.sliding_loss;
        totals.sliding_spring_change[lane] += b.sliding_spring_change;
        if constexpr (kDiagnostics) totals.sliding_contacts += 1;
      }
    }
    totals.virial_xy[lane] += b.virial;
  }

  void add(const ContactResult& contact, double dx, double dy, int j, const LoopArrays& a,
           double dt, EntryTotals& entry_totals, int lane, ForceTotals& totals) {
    const Booking b = book<kFrictional>(contact, dx, dy, dt);
    add_particles(b, j, a);
    add_totals(b, entry_totals, lane);
    if constexpr (kDiagnostics) {
      totals.virial_trace += dx * contact.fx + dy * contact.fy;
      totals.spring_energy += contact.spring_energy;
      totals.max_overlap_ratio = std::max(totals.max_overlap_ratio, contact.overlap_ratio);
      totals.contacts += 1;
    }
  }

  // A listed pair that does not touch: an opening contact forgets u_t and its frozen spring
  // energy is lost (SPEC.md).
  static void open(double& ut, const ContactCoefficients& c, EntryTotals& totals, int lane) {
    if constexpr (kFrictional) {
      if (ut != 0.0) {
        totals.frozen_loss[lane] += 0.5 * c.kt * ut * ut;
        ut = 0.0;
      }
    }
  }

  void flush(int i, const LoopArrays& a) const {
    a.fx[i] += fx;
    a.fy[i] += fy;
    a.damp_nx[i] += dnx;
    a.damp_ny[i] += dny;
    if constexpr (kFrictional) {
      a.torque[i] += torque;
      a.damp_tx[i] += dtx;
      a.damp_ty[i] += dty;
      a.damp_tw[i] += dtw;
    }
  }
};

// Entry e of row i, evaluated by the scalar contact law (both loops use it; the AVX2 loop for
// groups with coincident centres and for the entries past its last full group).
template <bool kFrictional, ContactLaw kLaw, bool kDiagnostics>
inline void scalar_entry(int i, int e, const LoopArrays& a, const ContactCoefficients& c,
                         double gamma, double gdot, double dt,
                         RowSums<kFrictional, kDiagnostics>& sums, EntryTotals& entry_totals,
                         ForceTotals& totals) {
  const int j = a.partner[e];
  const int lane = e % 4;
  const double dy = a.y[i] - a.y[j] - a.shift_y[e];
  const double dx = a.s[i] - a.s[j] - a.shift_s[e] + gamma * dy;
  const double r2 = dx * dx + dy * dy;
  const double dij = 0.5 * (a.diameter[i] + a.diameter[j]);
  if (r2 >= dij * dij) {
    RowSums<kFrictional, kDiagnostics>::open(a.history[e], c, entry_totals, lane);
    return;
  }
  const double dvx = a.vx[i] - a.vx[j] + gdot * dy;
  const double dvy = a.vy[i] - a.vy[j];
  // The fixed normal for coincident centres, antisymmetric in the pair's ids.
  const double orientation = r2 > 0.0 || a.id[i] < a.id[j] ? 1.0 : -1.0;
  double unused_history = 0.0;
  double& ut = kFrictional ? a.history[e] : unused_history;
  const ContactResult contact = evaluate_contact<kFrictional, kLaw>(
      c, dx, dy, r2, dij, dvx, dvy, a.diameter[i], a.diameter[j], kFrictional ? a.w[i] : 0.0,
      kFrictional ? a.w[j] : 0.0, orientation, dt, ut);
  sums.add(contact, dx, dy, j, a, dt, entry_totals, lane, totals);
}

}  // namespace

LoopArrays Dynamics::loop_arrays() {
  return {s.data(),
          y.data(),
          vx.data(),
          vy.data(),
          spin.data(),
          diameter.data(),
          fx.data(),
          fy.data(),
          torque.data(),
          normal_damping_x.data(),
          normal_damping_y.data(),
          tangential_damping_x.data(),
          tangential_damping_y.data(),
          tangential_damping_torque.data(),
          partner_.data(),
          shift_s_.data(),
          shift_y_.data(),
          history_.data(),
          id.data()};
}

void Dynamics::clear_sums() {
  const int n = size();
  for (std::vector<double>* values : {&fx, &fy, &normal_damping_x, &normal_damping_y}) {
    values->assign(n, 0.0);
  }
  if (coefficients.frictional()) {
    for (std::vector<double>* values :
         {&torque, &tangential_damping_x, &tangential_damping_y, &tangential_damping_torque}) {
      values->assign(n, 0.0);
    }
  }
}

template <bool kFrictional, ContactLaw kLaw, bool kDiagnostics>
void Dynamics::force_loop(double gamma, double gdot, double dt) {
  const int n = size();
  clear_sums();
  ForceTotals totals;
  EntryTotals entry_totals;
  const ContactCoefficients c = coefficients;
  const LoopArrays a = loop_arrays();
  for (int i = 0; i < n; ++i) {
    RowSums<kFrictional, kDiagnostics> row;
    const int end = list_start_[i + 1];
    for (int e = list_start_[i]; e < end; ++e) {
      scalar_entry<kFrictional, kLaw, kDiagnostics>(i, e, a, c, gamma, gdot, dt, row, entry_totals,
                                                    totals);
    }
    row.flush(i, a);
  }
  entry_totals.into(totals);
  totals.has_diagnostics = kDiagnostics;
  totals_ = totals;
}

#if GRANRHEO_HAVE_AVX2_KERNEL

namespace {

// The AVX2 loop's running totals (EntryTotals' lanes as vectors; the paper's law resets no
// spring, so it has no sliding_spring_change), and the way to and from the scalar law.
struct VectorTotals {
  __m256d normal_affine, tangential_affine, sliding_half_step_loss, frozen_loss, virial_xy;

  __attribute__((target("avx2"))) void store(EntryTotals& t) const {
    _mm256_storeu_pd(t.normal_affine, normal_affine);
    _mm256_storeu_pd(t.tangential_affine, tangential_affine);
    _mm256_storeu_pd(t.sliding_half_step_loss, sliding_half_step_loss);
    _mm256_storeu_pd(t.frozen_loss, frozen_loss);
    _mm256_storeu_pd(t.virial_xy, virial_xy);
  }
  __attribute__((target("avx2"))) void load(const EntryTotals& t) {
    normal_affine = _mm256_loadu_pd(t.normal_affine);
    tangential_affine = _mm256_loadu_pd(t.tangential_affine);
    sliding_half_step_loss = _mm256_loadu_pd(t.sliding_half_step_loss);
    frozen_loss = _mm256_loadu_pd(t.frozen_loss);
    virial_xy = _mm256_loadu_pd(t.virial_xy);
  }
};

}  // namespace

// The paper's law (and the frictionless one) for groups of eight list entries with AVX2: the
// entries are taken in list order regardless of which particle owns them, the contact law is
// evaluated in two groups of four lanes with exactly the operations of evaluate_contact (no
// FMA: each lane rounds as the scalar code does), each lane's forces are then added into the
// particles by RowSums::add_particles, lane by lane in list order, and the totals into
// EntryTotals' four lanes as vectors (entry e into lane e % 4, in entry order): the scalar
// loop's operands in the scalar loop's order, so the result is bit-identical to force_loop's.
// A listed pair that does not touch is booked as zeros; a group with coincident centres goes
// to the scalar law whole. (no-tree-slp-vectorize: GCC's SLP pass paired the scalar row
// sums into 16-byte loads of two 8-byte stores, a store-forwarding stall, in this loop's
// first form.)
template <bool kFrictional>
__attribute__((target("avx2"), optimize("no-tree-slp-vectorize"))) void Dynamics::force_loop_avx2(
    double gamma, double gdot, double dt) {
  constexpr bool kDiagnostics = false;
  using Sums = RowSums<kFrictional, kDiagnostics>;
  clear_sums();
  const ContactCoefficients c = coefficients;
  const LoopArrays a = loop_arrays();
  const int entries = static_cast<int>(partner_.size());
  if (static_cast<int>(owner_.size()) != entries) set_owners();
  const int* __restrict owner = owner_.data();
  const __m256d v_gamma = _mm256_set1_pd(gamma);
  const __m256d v_gdot = _mm256_set1_pd(gdot);
  const __m256d v_dt = _mm256_set1_pd(dt);
  const __m256d v_half = _mm256_set1_pd(0.5);
  const __m256d v_one = _mm256_set1_pd(1.0);
  const __m256d v_zero = _mm256_setzero_pd();
  const __m256d v_sign = _mm256_set1_pd(-0.0);
  const __m256d v_minus_kn = _mm256_set1_pd(-c.kn);
  const __m256d v_minus_eta_n = _mm256_set1_pd(-c.eta_n);
  const __m256d v_kt = _mm256_set1_pd(c.kt);
  const __m256d v_half_kt = _mm256_set1_pd(0.5 * c.kt);
  const __m256d v_eta_t = _mm256_set1_pd(c.eta_t);
  const __m256d v_minus_eta_t = _mm256_set1_pd(-c.eta_t);
  const __m256d v_mu = _mm256_set1_pd(c.mu);

  // Per lane of a group of eight: what its Booking adds to the particles (zeros for a pair
  // that does not touch) and its new u_t; per half, what it adds to the totals.
  alignas(64) double lane_fx[8], lane_fy[8], lane_normal_x[8], lane_normal_y[8], lane_torque_i[8],
      lane_torque_j[8], lane_f_ny[8], lane_f_nx[8], lane_arm_i_f[8], lane_arm_j_f[8],
      lane_history[8];
  __m256d half_normal_affine[2], half_tangential_affine[2], half_sliding_loss[2], half_frozen[2],
      half_virial[2];
  VectorTotals sum{v_zero, v_zero, v_zero, v_zero, v_zero};
  EntryTotals spilled;  // the totals while the scalar law adds to them
  ForceTotals no_diagnostics;

  Sums sums;
  int row = entries > 0 ? owner[0] : 0;
  // Entry e's row is `i`: flush the finished row's sums first.
  auto enter_row = [&](int i) {
    if (i != row) {
      sums.flush(row, a);
      sums = Sums();
      row = i;
    }
  };
  // Entries [begin, end) by the scalar law, the vector totals handed over and back.
  auto scalar_entries = [&](int begin, int end, VectorTotals& vector_totals) {
    vector_totals.store(spilled);
    for (int e = begin; e < end; ++e) {
      enter_row(owner[e]);
      scalar_entry<kFrictional, ContactLaw::kPaper, kDiagnostics>(
          owner[e], e, a, c, gamma, gdot, dt, sums, spilled, no_diagnostics);
    }
    vector_totals.load(spilled);
  };
  int e0 = 0;
  // Groups of eight entries, evaluated as two independent groups of four so that the two
  // square roots and divisions overlap, then added lane by lane.
  for (; e0 + 8 <= entries; e0 += 8) {
    int scalar_bits = 0;  // halves with coincident centres (the group goes to the scalar law)
    for (int h = 0; h < 8; h += 4) {
      const int eh = e0 + h;
      // Four scalar loads per operand: cheaper than vgatherdpd on the CPUs measured.
      const int i0 = owner[eh], i1 = owner[eh + 1], i2 = owner[eh + 2], i3 = owner[eh + 3];
      const int j0 = a.partner[eh], j1 = a.partner[eh + 1], j2 = a.partner[eh + 2],
                j3 = a.partner[eh + 3];
#define GRANRHEO_LOAD_I(array) _mm256_set_pd(array[i3], array[i2], array[i1], array[i0])
#define GRANRHEO_LOAD_J(array) _mm256_set_pd(array[j3], array[j2], array[j1], array[j0])
      const __m256d yi = GRANRHEO_LOAD_I(a.y);
      const __m256d yj = GRANRHEO_LOAD_J(a.y);
      const __m256d si = GRANRHEO_LOAD_I(a.s);
      const __m256d sj = GRANRHEO_LOAD_J(a.s);
      const __m256d di = GRANRHEO_LOAD_I(a.diameter);
      const __m256d dj = GRANRHEO_LOAD_J(a.diameter);
      const __m256d dy = _mm256_sub_pd(_mm256_sub_pd(yi, yj), _mm256_loadu_pd(a.shift_y + eh));
      const __m256d dx =
          _mm256_add_pd(_mm256_sub_pd(_mm256_sub_pd(si, sj), _mm256_loadu_pd(a.shift_s + eh)),
                        _mm256_mul_pd(v_gamma, dy));
      const __m256d r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
      const __m256d dij = _mm256_mul_pd(v_half, _mm256_add_pd(di, dj));
      // Touching is !(r2 >= dij^2), as in the scalar test (a NaN counts as touching there too).
      const __m256d touch = _mm256_cmp_pd(r2, _mm256_mul_pd(dij, dij), _CMP_NGE_UQ);
      // Coincident centres need the scalar law's fixed normal.
      const __m256d coincident = _mm256_andnot_pd(_mm256_cmp_pd(r2, v_zero, _CMP_GT_OQ), touch);
      if (_mm256_movemask_pd(coincident) != 0) {
        scalar_bits |= 1 << h;
        continue;
      }
      const __m256d dvx = _mm256_add_pd(_mm256_sub_pd(GRANRHEO_LOAD_I(a.vx), GRANRHEO_LOAD_J(a.vx)),
                                        _mm256_mul_pd(v_gdot, dy));
      const __m256d dvy = _mm256_sub_pd(GRANRHEO_LOAD_I(a.vy), GRANRHEO_LOAD_J(a.vy));
      const __m256d r = _mm256_sqrt_pd(r2);
      const __m256d inv_r = _mm256_div_pd(v_one, r);
      const __m256d nx = _mm256_mul_pd(dx, inv_r);
      const __m256d ny = _mm256_mul_pd(dy, inv_r);
      const __m256d un = _mm256_sub_pd(r, dij);
      const __m256d vn = _mm256_add_pd(_mm256_mul_pd(dvx, nx), _mm256_mul_pd(dvy, ny));
      const __m256d elastic = _mm256_mul_pd(v_minus_kn, un);
      const __m256d nd = _mm256_mul_pd(v_minus_eta_n, vn);
      const __m256d fn = _mm256_add_pd(elastic, nd);
      __m256d fx = _mm256_mul_pd(fn, nx);
      __m256d fy = _mm256_mul_pd(fn, ny);
      __m256d torque_i = v_zero, torque_j = v_zero, f_ny = v_zero, f_nx = v_zero;
      __m256d arm_i_f = v_zero, arm_j_f = v_zero, sliding_loss = v_zero, frozen = v_zero;
      if constexpr (kFrictional) {
        const __m256d wi = GRANRHEO_LOAD_I(a.w);
        const __m256d wj = GRANRHEO_LOAD_J(a.w);
        const __m256d tx = _mm256_xor_pd(ny, v_sign);
        const __m256d ty = nx;
        const __m256d vt = _mm256_sub_pd(
            _mm256_add_pd(_mm256_mul_pd(dvx, tx), _mm256_mul_pd(dvy, ty)),
            _mm256_mul_pd(v_half, _mm256_add_pd(_mm256_mul_pd(di, wi), _mm256_mul_pd(dj, wj))));
        const __m256d ut = _mm256_loadu_pd(a.history + eh);
        const __m256d trial = _mm256_xor_pd(
            _mm256_add_pd(_mm256_mul_pd(v_kt, ut), _mm256_mul_pd(v_eta_t, vt)), v_sign);
        const __m256d critical = _mm256_mul_pd(v_mu, elastic);
        const __m256d stick = _mm256_cmp_pd(_mm256_andnot_pd(v_sign, trial), critical, _CMP_LT_OQ);
        const __m256d positive = _mm256_cmp_pd(trial, v_zero, _CMP_GE_OQ);
        const __m256d capped =
            _mm256_blendv_pd(_mm256_xor_pd(critical, v_sign), critical, positive);
        const __m256d ft = _mm256_blendv_pd(capped, trial, stick);
        const __m256d tdiss = _mm256_blendv_pd(ft, _mm256_mul_pd(v_minus_eta_t, vt), stick);
        // u_t: advanced on sticking contacts, kept on sliding ones, forgotten by opening ones
        // (whose frozen spring energy is lost).
        const __m256d advanced = _mm256_add_pd(ut, _mm256_mul_pd(vt, v_dt));
        const __m256d kept = _mm256_blendv_pd(ut, advanced, stick);
        // An opening contact's u_t becomes +0 only if it was not zero, as in open().
        const __m256d opened = _mm256_andnot_pd(_mm256_cmp_pd(ut, v_zero, _CMP_NEQ_UQ), ut);
        _mm256_store_pd(lane_history + h, _mm256_blendv_pd(opened, kept, touch));
        frozen = _mm256_andnot_pd(touch, _mm256_mul_pd(_mm256_mul_pd(v_half_kt, ut), ut));
        fx = _mm256_add_pd(fx, _mm256_mul_pd(ft, tx));
        fy = _mm256_add_pd(fy, _mm256_mul_pd(ft, ty));
        const __m256d arm_i = _mm256_mul_pd(v_half, di);
        const __m256d arm_j = _mm256_mul_pd(v_half, dj);
        torque_i = _mm256_and_pd(touch, _mm256_mul_pd(_mm256_xor_pd(arm_i, v_sign), ft));
        torque_j = _mm256_and_pd(touch, _mm256_mul_pd(_mm256_xor_pd(arm_j, v_sign), ft));
        f_ny = _mm256_and_pd(touch, _mm256_mul_pd(tdiss, ny));
        f_nx = _mm256_and_pd(touch, _mm256_mul_pd(tdiss, nx));
        arm_i_f = _mm256_and_pd(touch, _mm256_mul_pd(arm_i, tdiss));
        arm_j_f = _mm256_and_pd(touch, _mm256_mul_pd(arm_j, tdiss));
        sliding_loss = _mm256_andnot_pd(
            stick, _mm256_and_pd(
                       touch, _mm256_mul_pd(_mm256_mul_pd(_mm256_xor_pd(ft, v_sign), vt), v_dt)));
      }
      fx = _mm256_and_pd(touch, fx);
      fy = _mm256_and_pd(touch, fy);
      const __m256d normal_x = _mm256_and_pd(touch, _mm256_mul_pd(nd, nx));
      const __m256d normal_y = _mm256_and_pd(touch, _mm256_mul_pd(nd, ny));
      _mm256_store_pd(lane_fx + h, fx);
      _mm256_store_pd(lane_fy + h, fy);
      _mm256_store_pd(lane_normal_x + h, normal_x);
      _mm256_store_pd(lane_normal_y + h, normal_y);
      half_normal_affine[h / 4] = _mm256_and_pd(touch, _mm256_mul_pd(normal_x, dy));
      half_virial[h / 4] =
          _mm256_and_pd(touch, _mm256_add_pd(_mm256_mul_pd(dx, fy), _mm256_mul_pd(dy, fx)));
      half_tangential_affine[h / 4] = _mm256_and_pd(touch, _mm256_mul_pd(f_ny, dy));
      half_sliding_loss[h / 4] = sliding_loss;
      half_frozen[h / 4] = frozen;
      if constexpr (kFrictional) {
        _mm256_store_pd(lane_torque_i + h, torque_i);
        _mm256_store_pd(lane_torque_j + h, torque_j);
        _mm256_store_pd(lane_f_ny + h, f_ny);
        _mm256_store_pd(lane_f_nx + h, f_nx);
        _mm256_store_pd(lane_arm_i_f + h, arm_i_f);
        _mm256_store_pd(lane_arm_j_f + h, arm_j_f);
      }
    }
#undef GRANRHEO_LOAD_I
#undef GRANRHEO_LOAD_J
    if (scalar_bits != 0) {
      // Coincident centres somewhere in the group: all eight by the scalar law, which keeps
      // every total's lanes in entry order.
      scalar_entries(e0, e0 + 8, sum);
      continue;
    }
    for (int k = 0; k < 2; ++k) {
      sum.normal_affine = _mm256_add_pd(sum.normal_affine, half_normal_affine[k]);
      sum.virial_xy = _mm256_add_pd(sum.virial_xy, half_virial[k]);
      if constexpr (kFrictional) {
        // (x - y is x + (-y): the scalar law's tangential_affine -= ...)
        sum.tangential_affine = _mm256_sub_pd(sum.tangential_affine, half_tangential_affine[k]);
        sum.sliding_half_step_loss =
            _mm256_add_pd(sum.sliding_half_step_loss, half_sliding_loss[k]);
        sum.frozen_loss = _mm256_add_pd(sum.frozen_loss, half_frozen[k]);
      }
    }
    if constexpr (kFrictional) {
      _mm256_storeu_pd(a.history + e0, _mm256_load_pd(lane_history));
      _mm256_storeu_pd(a.history + e0 + 4, _mm256_load_pd(lane_history + 4));
    }
    for (int lane = 0; lane < 8; ++lane) {
      const int e = e0 + lane;
      enter_row(owner[e]);
      Booking booking{};
      booking.fx = lane_fx[lane];
      booking.fy = lane_fy[lane];
      booking.normal_x = lane_normal_x[lane];
      booking.normal_y = lane_normal_y[lane];
      if constexpr (kFrictional) {
        booking.torque_i = lane_torque_i[lane];
        booking.torque_j = lane_torque_j[lane];
        booking.f_ny = lane_f_ny[lane];
        booking.f_nx = lane_f_nx[lane];
        booking.arm_i_f = lane_arm_i_f[lane];
        booking.arm_j_f = lane_arm_j_f[lane];
      }
      sums.add_particles(booking, a.partner[e], a);
    }
  }
  scalar_entries(e0, entries, sum);  // past the last full group
  sum.store(spilled);
  if (entries > 0) sums.flush(row, a);
  ForceTotals totals;
  spilled.into(totals);
  totals.has_diagnostics = kDiagnostics;
  totals_ = totals;
}
#endif

void Dynamics::set_owners() {
  owner_.resize(partner_.size());
  const int n = size();
  for (int i = 0; i < n; ++i) {
    for (int e = list_start_[i]; e < list_start_[i + 1]; ++e) owner_[e] = i;
  }
}

bool vector_kernel_available() {
#if GRANRHEO_HAVE_AVX2_KERNEL
  static const bool available = __builtin_cpu_supports("avx2") && [] {
    const char* scalar = std::getenv("GRANRHEO_SCALAR_KERNEL");
    return scalar == nullptr || *scalar == '\0' || std::string(scalar) == "0";
  }();
  return available;
#else
  return false;
#endif
}

namespace {

// The largest squared real-space displacement since the list was built. A maximum does not
// depend on the order it is taken in, so the AVX2 clone gives exactly the baseline's value.
GRANRHEO_AVX2_CLONES double largest_displacement2(int n, double gamma, const double* __restrict s,
                                                  const double* __restrict y,
                                                  const double* __restrict s0,
                                                  const double* __restrict y0) {
  double largest[kLanes] = {};
  auto one = [&](int i, int lane) {
    const double dy = y[i] - y0[i];
    const double dx = s[i] - s0[i] + gamma * dy;
    const double d2 = dx * dx + dy * dy;
    largest[lane] = largest[lane] < d2 ? d2 : largest[lane];
  };
  int i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    for (int lane = 0; lane < kLanes; ++lane) one(i + lane, lane);
  }
  for (int lane = 0; i < n; ++i, ++lane) one(i, lane);
  return std::max(std::max(largest[0], largest[1]), std::max(largest[2], largest[3]));
}

}  // namespace

bool Dynamics::needs_rebuild(double gamma) const {
  if (force_rebuild_) return true;
  const double largest = std::sqrt(largest_displacement2(size(), gamma, s.data(), y.data(),
                                                         s_at_build_.data(), y_at_build_.data()));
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
  set_owners();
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
