// Dynamics' particles and time integration: construction from a packing, the velocity-Verlet
// step with its dissipation booking, rescaling, and the state as a packing. The force
// evaluation is in force_loop_scalar.cc and force_loop_avx2.cc, the neighbour list in
// neighbour_list.cc.
#include "dynamics.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

#include "dynamics_loops.h"
#include "force_loop.h"
#include "granrheo/engine/errors.h"
#include "thread_team.h"

namespace granrheo::engine::detail {
namespace {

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
    : coefficients_(contact_coefficients), box_length_(packing.box_length), skin(neighbour_skin) {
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
    max_diameter_ = std::max(max_diameter_, d);
  }
  ax.assign(n, 0.0);
  ay.assign(n, 0.0);
  spin_acceleration.assign(n, 0.0);
  fx.assign(n, 0.0);
  fy.assign(n, 0.0);
  torque.assign(n, 0.0);
  loop_s0_ = s;
  loop_y0_ = y;
  loop_area_.assign(n, 0.0);
}

void Dynamics::add_newton_term(double gddot) {
  const int n = size();
  for (int i = 0; i < n; ++i) ax[i] -= gddot * wrap(y[i], box_length_);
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
    if (coefficients_.frictional()) {
      spin_acceleration[i] = torque[i] * inverse_inertia[i];
      kinetic += 0.5 * inertia[i] * spin[i] * spin[i];
    }
  }
  if (gddot != 0.0) add_newton_term(gddot);
  kinetic_energy_ = kinetic;
  kinetic_sum_ = translational;
}

// The arrays of the closing kicks, from the first particle of a loop's range (the channels'
// arrays are empty, so null, without the channels).
struct KickArrays {
  const double* __restrict y;
  const double* __restrict fx;
  const double* __restrict fy;
  const double* __restrict torque;
  const double* __restrict inverse_mass;
  const double* __restrict mass;
  const double* __restrict inverse_inertia;
  const double* __restrict inertia;
  const double* __restrict damp_nx;
  const double* __restrict damp_ny;
  const double* __restrict damp_tx;
  const double* __restrict damp_ty;
  const double* __restrict damp_tw;
  double* __restrict ax;
  double* __restrict ay;
  double* __restrict vx;
  double* __restrict vy;
  double* __restrict spin_acceleration;
  double* __restrict spin;
};

namespace {

// The integration loops of step(), as free functions compiled for AVX2 and the baseline
// (dynamics_loops.h).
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

// The closing kick of particle i's translational velocity (v_y first, then v_x with SLLOD's
// -gdot v_y term and, when gddot != 0, Newton's -gddot y with y wrapped into [0, L)): returns
// m v^2 and, when `channels`, sets `power` to the normal dashpots' power at the integer-time
// velocity.
[[gnu::always_inline]] inline double kick_translation_of(int i, double half, bool channels,
                                                         double gdot, double gddot,
                                                         double box_length, const KickArrays& a,
                                                         double& power) {
  a.ay[i] = a.fy[i] * a.inverse_mass[i];
  a.vy[i] += half * a.ay[i];
  a.ax[i] = a.fx[i] * a.inverse_mass[i] - gdot * a.vy[i];
  if (gddot != 0.0) a.ax[i] -= gddot * wrap(a.y[i], box_length);
  a.vx[i] += half * a.ax[i];
  if (channels) power = a.damp_nx[i] * a.vx[i] + a.damp_ny[i] * a.vy[i];
  return a.mass[i] * (a.vx[i] * a.vx[i] + a.vy[i] * a.vy[i]);
}

// The closing kick of particle i's spin: returns I w^2 and, when `channels`, sets `power` to
// the tangential channel's power.
[[gnu::always_inline]] inline double kick_rotation_of(int i, double half, bool channels,
                                                      const KickArrays& a, double& power) {
  a.spin_acceleration[i] = a.torque[i] * a.inverse_inertia[i];
  a.spin[i] += half * a.spin_acceleration[i];
  if (channels) {
    power = a.damp_tx[i] * a.vx[i] + a.damp_ty[i] * a.vy[i] + a.damp_tw[i] * a.spin[i];
  }
  return a.inertia[i] * a.spin[i] * a.spin[i];
}

// The serial step's closing kicks of n particles, their sums added into four-lane partial
// sums (lane i % 4 when the particles start at a multiple of 4; `channels` is the same for
// every i: the compiler takes the branch out of the loop).
GRANRHEO_AVX2_CLONES void kick_translation(int n, double half, bool channels, double gdot,
                                           double gddot, double box_length, KickArrays a,
                                           double* __restrict translational,
                                           double* __restrict normal_power) {
  double t[kLanes], p[kLanes];
  for (int lane = 0; lane < kLanes; ++lane) {
    t[lane] = translational[lane];
    p[lane] = normal_power[lane];
  }
  auto one = [&](int i, int lane) {
    double power = 0.0;
    t[lane] += kick_translation_of(i, half, channels, gdot, gddot, box_length, a, power);
    if (channels) p[lane] += power;
  };
  int i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    for (int lane = 0; lane < kLanes; ++lane) one(i + lane, lane);
  }
  for (int lane = 0; i < n; ++i, ++lane) one(i, lane);
  for (int lane = 0; lane < kLanes; ++lane) {
    translational[lane] = t[lane];
    normal_power[lane] = p[lane];
  }
}

GRANRHEO_AVX2_CLONES void kick_rotation(int n, double half, bool channels, KickArrays a,
                                        double* __restrict rotational,
                                        double* __restrict tangential_power) {
  double r[kLanes], p[kLanes];
  for (int lane = 0; lane < kLanes; ++lane) {
    r[lane] = rotational[lane];
    p[lane] = tangential_power[lane];
  }
  auto one = [&](int i, int lane) {
    double power = 0.0;
    r[lane] += kick_rotation_of(i, half, channels, a, power);
    if (channels) p[lane] += power;
  };
  int i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    for (int lane = 0; lane < kLanes; ++lane) one(i + lane, lane);
  }
  for (int lane = 0; i < n; ++i, ++lane) one(i, lane);
  for (int lane = 0; lane < kLanes; ++lane) {
    rotational[lane] = r[lane];
    tangential_power[lane] = p[lane];
  }
}

// The threaded step's kicks of n particles: each particle's operands of the sums are stored
// (m v^2 and, with the channels, the normal power; I w^2 and the tangential power), for the
// caller to add in particle order.
GRANRHEO_AVX2_CLONES void kick_terms(int n, double half, bool channels, bool frictional,
                                     double gdot, double gddot, double box_length, KickArrays a,
                                     double* __restrict v2, double* __restrict normal_power,
                                     double* __restrict w2, double* __restrict tangential_power) {
  for (int i = 0; i < n; ++i) {
    double power = 0.0;
    v2[i] = kick_translation_of(i, half, channels, gdot, gddot, box_length, a, power);
    if (channels) normal_power[i] = power;
  }
  if (!frictional) return;
  for (int i = 0; i < n; ++i) {
    double power = 0.0;
    w2[i] = kick_rotation_of(i, half, channels, a, power);
    if (channels) tangential_power[i] = power;
  }
}

}  // namespace

const ForceTotals& Dynamics::step(double dt, double gamma_mid, double gamma_end, double gdot_end,
                                  bool diagnostics, double gddot_end) {
  const KickSums sums =
      threads_ > 1 ? step_threaded(dt, gamma_mid, gamma_end, gdot_end, diagnostics, gddot_end)
                   : step_serial(dt, gamma_mid, gamma_end, gdot_end, diagnostics, gddot_end);
  const bool channels = book_dissipation;
  double kinetic = 0.5 * sums.translational;
  if (channels)
    totals_.normal_dashpot_loss = -dt * (sums.normal_power + gdot_end * totals_.normal_affine);
  if (coefficients_.frictional()) {
    kinetic += 0.5 * sums.rotational;
    if (channels) {
      const double tangential_total =
          -dt * (sums.tangential_power + gdot_end * totals_.tangential_affine);
      totals_.sliding_loss = totals_.sliding_half_step_loss - totals_.sliding_spring_change;
      totals_.tangential_dashpot_loss = tangential_total - totals_.sliding_half_step_loss;
    }
  }
  kinetic_energy_ = kinetic;
  kinetic_sum_ = sums.translational;
  return totals_;
}

// The kicks' arrays from slot `begin`.
KickArrays Dynamics::kick_arrays(int begin) {
  const auto at = [begin](std::vector<double>& values) {
    return values.empty() ? nullptr : values.data() + begin;
  };
  return {at(y),
          at(fx),
          at(fy),
          at(torque),
          at(inverse_mass),
          at(mass),
          at(inverse_inertia),
          at(inertia),
          at(normal_damping_x),
          at(normal_damping_y),
          at(tangential_damping_x),
          at(tangential_damping_y),
          at(tangential_damping_torque),
          at(ax),
          at(ay),
          at(vx),
          at(vy),
          at(spin_acceleration),
          at(spin)};
}

double Dynamics::drift_part(int begin, int end, double dt, double gamma_mid, double gamma_end) {
  drift(end - begin, dt, gamma_mid, track_loop_area_, s.data() + begin, y.data() + begin,
        vx.data() + begin, vy.data() + begin, ax.data() + begin, ay.data() + begin,
        loop_s0_.data() + begin, loop_area_.data() + begin);
  if (coefficients_.frictional()) {
    const double half = 0.5 * dt;
    for (int i = begin; i < end; ++i) spin[i] += half * spin_acceleration[i];
  }
  return force_rebuild_ ? 0.0 : largest_displacement2(gamma_end, begin, end);
}

Dynamics::KickSums Dynamics::step_serial(double dt, double gamma_mid, double gamma_end,
                                         double gdot_end, bool diagnostics, double gddot_end) {
  const int n = size();
  const double half = 0.5 * dt;
  const bool frictional = coefficients_.frictional();
  // The loops before and after the forces go through the particles in chunks, each chunk
  // through all of them, so that the arrays a chunk shares (s and y: drift and rebuild test;
  // v and w: the two kicks) are still in cache for the second loop. Every loop is elementwise
  // and a maximum or a sum of lane i % 4 does not see the chunks, so the bits are those of
  // whole-array loops.
  constexpr int kChunk = 2048;  // a multiple of kLanes
  double largest2 = 0.0;
  for (int begin = 0; begin < n; begin += kChunk) {
    largest2 = std::max(largest2,
                        drift_part(begin, std::min(n, begin + kChunk), dt, gamma_mid, gamma_end));
  }
  if (force_rebuild_ || rebuild_due(gamma_end, largest2)) rebuild(gamma_end);
  evaluate(gamma_end, gdot_end, dt, diagnostics);
  const bool channels = book_dissipation;
  double translational[kLanes] = {}, normal_power[kLanes] = {};
  double rotational[kLanes] = {}, tangential_power[kLanes] = {};
  for (int begin = 0; begin < n; begin += kChunk) {
    const int count = std::min(n, begin + kChunk) - begin;
    const KickArrays arrays = kick_arrays(begin);
    kick_translation(count, half, channels, gdot_end, gddot_end, box_length_, arrays, translational,
                     normal_power);
    if (frictional) {
      kick_rotation(count, half, channels, arrays, rotational, tangential_power);
    }
  }
  KickSums sums;
  sums.translational = lane_total(translational);
  sums.normal_power = lane_total(normal_power);
  if (frictional) {
    sums.rotational = lane_total(rotational);
    sums.tangential_power = lane_total(tangential_power);
  }
  return sums;
}

namespace {

// lanes[k][i % 4] += sign_k values[k][i] for i = 0 .. n-1 in order, for K arrays at once (K
// chains of dependent adds in one loop take about the time of one). -x is exact, so "s -= x"
// is "s += -x".
template <int K>
[[gnu::always_inline]] inline void add_lanes_of(const double* const (&values)[K],
                                                const bool (&subtract)[K],
                                                double* const (&lanes)[K], int n) {
  double sums[K][kLanes], sign[K];
  for (int k = 0; k < K; ++k) {
    sign[k] = subtract[k] ? -1.0 : 1.0;
    for (int lane = 0; lane < kLanes; ++lane) sums[k][lane] = lanes[k][lane];
  }
  int i = 0;
  for (; i + kLanes <= n; i += kLanes) {
    for (int k = 0; k < K; ++k) {
      for (int lane = 0; lane < kLanes; ++lane) sums[k][lane] += sign[k] * values[k][i + lane];
    }
  }
  for (int lane = 0; i < n; ++i, ++lane) {
    for (int k = 0; k < K; ++k) sums[k][lane] += sign[k] * values[k][i];
  }
  for (int k = 0; k < K; ++k) {
    for (int lane = 0; lane < kLanes; ++lane) lanes[k][lane] = sums[k][lane];
  }
}

}  // namespace

GRANRHEO_AVX2_CLONES void add_lanes(const double* __restrict values, int n, bool subtract,
                                    double* __restrict lanes) {
  add_lanes_of<1>({values}, {subtract}, {lanes}, n);
}

GRANRHEO_AVX2_CLONES void add_lanes_pair(const double* __restrict values_a, bool subtract_a,
                                         double* __restrict lanes_a,
                                         const double* __restrict values_b, bool subtract_b,
                                         double* __restrict lanes_b, int n) {
  add_lanes_of<2>({values_a, values_b}, {subtract_a, subtract_b}, {lanes_a, lanes_b}, n);
}

namespace {

// Particles [begin, end) of n split evenly into `parts`: part t's.
std::pair<int, int> even_part(int n, int parts, int t) {
  return {even_boundary(n, parts, t), even_boundary(n, parts, t + 1)};
}

// The four-lane total of values[0 .. n) (lane i % 4, as the serial loops' sums).
double lane_sum(const double* values, int n) {
  double lanes[kLanes] = {};
  add_lanes(values, n, false, lanes);
  return lane_total(lanes);
}

}  // namespace

// The threaded step: the serial step's loops, each split into parts, each thread running its
// own block of them and then what is left of the others' (ThreadTeam::run_parts). Drift, the
// rebuild test and the zeroing of the force sums by even parts; the forces by the rows of
// row_split_ (evaluate_rows), then each part's shared particles' stored sides added
// (add_shared_sides) and its particles kicked; the sums from the stored operands in the serial
// loops' order.
Dynamics::KickSums Dynamics::step_threaded(double dt, double gamma_mid, double gamma_end,
                                           double gdot_end, bool diagnostics, double gddot_end) {
  const int n = size();
  const int parts = parts_count();
  const double half = 0.5 * dt;
  const bool frictional = coefficients_.frictional();
  const bool channels = book_dissipation;
  if (!team_.team) team_.team = std::make_shared<ThreadTeam>(threads_);
  ThreadTeam& team = *team_.team;
  thread_largest_.assign(threads_, 0.0);
  size_sums();
  team.run_parts(parts, [&](int part, int t) {
    const auto [begin, end] = even_part(n, parts, part);
    thread_largest_[t] =
        std::max(thread_largest_[t], drift_part(begin, end, dt, gamma_mid, gamma_end));
    // (Zeroed here, not by each part's rows: a part may add into a later one's particles.)
    clear_sums(begin, end);
  });
  double largest2 = 0.0;  // the serial test's maximum (a maximum in any order is the same)
  for (double value : thread_largest_) largest2 = largest2 < value ? value : largest2;
  if (force_rebuild_ || rebuild_due(gamma_end, largest2)) rebuild(gamma_end);
  prepare_threaded_evaluation();

  thread_totals_.assign(threads_, ForceTotals());
  team.run_parts(parts, [&](int part, int t) {
    EntryTotals entry_totals;  // buffered: only the sliding count is added here
    ForceTotals& totals = thread_totals_[t];
    if (channels) {
      evaluate_rows<true>(gamma_end, gdot_end, dt, diagnostics, row_split_[part],
                          row_split_[part + 1], entry_totals, totals);
    } else {
      evaluate_rows<false>(gamma_end, gdot_end, dt, diagnostics, row_split_[part],
                           row_split_[part + 1], entry_totals, totals);
    }
    totals.sliding_contacts += entry_totals.sliding_contacts;
  });
  kick_terms_.resize(4 * static_cast<size_t>(n));
  double* translation_terms = kick_terms_.data();  // m v^2 [0, n), normal power [n, 2n)
  double* rotation_terms = kick_terms_.data() + 2 * static_cast<size_t>(n);
  team.run_parts(parts, [&](int part, int) {
    const int begin = row_split_[part];
    const int end = row_split_[part + 1];
    add_shared_sides(part);
    kick_terms(end - begin, half, channels, frictional, gdot_end, gddot_end, box_length_,
               kick_arrays(begin), translation_terms + begin, translation_terms + n + begin,
               rotation_terms + begin, rotation_terms + n + begin);
  });
  KickSums sums;
  // The kicks' lane sums two at a time (add_lanes_pair), each in particle order.
  const auto pair = [n](const double* a, double& sum_a, const double* b, double& sum_b) {
    double lanes_a[kLanes] = {}, lanes_b[kLanes] = {};
    add_lanes_pair(a, false, lanes_a, b, false, lanes_b, n);
    sum_a = lane_total(lanes_a);
    sum_b = lane_total(lanes_b);
  };
  const auto kick_sums = [&] {
    if (frictional) {
      pair(translation_terms, sums.translational, rotation_terms, sums.rotational);
      if (channels) {
        pair(translation_terms + n, sums.normal_power, rotation_terms + n, sums.tangential_power);
      }
    } else {
      sums.translational = lane_sum(translation_terms, n);
      if (channels) sums.normal_power = lane_sum(translation_terms + n, n);
    }
  };
  // The force totals from their stored operands and the kick sums: each a chain of dependent
  // adds in the serial loops' order that no split can shorten, so the two run at once, on
  // two threads.
  ForceTotals totals;
  const int second = team.size() > 1 ? 1 : 0;
  team.run([&](int thread) {
    if (thread == 0) reduce_entry_totals(diagnostics, totals);
    if (thread == second) kick_sums();
  });
  for (const ForceTotals& share : thread_totals_) {
    totals.contacts += share.contacts;
    totals.sliding_contacts += share.sliding_contacts;
    totals.max_overlap_ratio = std::max(totals.max_overlap_ratio, share.max_overlap_ratio);
  }
  totals.has_diagnostics = diagnostics;
  totals_ = totals;
  return sums;
}

int Dynamics::parts_count() const {
  const int per_thread = size() / (std::max(part_particles, 1) * threads_);
  return threads_ * std::clamp(per_thread, 1, kMaxPartsPerThread);
}

void Dynamics::set_threads(int threads) {
  if (const std::string problem = contract::limits::threads_problem(threads); !problem.empty()) {
    throw std::invalid_argument("threads " + problem);
  }
  if (threads != threads_) team_.team.reset();
  threads_ = threads;
}

void Dynamics::set_velocity(int slot, double velocity_x, double velocity_y, double spin_value) {
  vx[slot] = velocity_x;
  vy[slot] = velocity_y;
  spin[slot] = spin_value;
}

void Dynamics::stop_all() {
  std::fill(vx.begin(), vx.end(), 0.0);
  std::fill(vy.begin(), vy.end(), 0.0);
  std::fill(spin.begin(), spin.end(), 0.0);
}

void Dynamics::set_position(int slot, double position_s, double position_y) {
  s[slot] = position_s;
  y[slot] = position_y;
}

void Dynamics::set_acceleration(int slot, double acceleration_x, double acceleration_y) {
  ax[slot] = acceleration_x;
  ay[slot] = acceleration_y;
}

void Dynamics::start_loop_areas() {
  loop_s0_ = s;
  loop_y0_ = y;
  std::fill(loop_area_.begin(), loop_area_.end(), 0.0);
}

double Dynamics::kinetic_temperature() const { return kinetic_sum_ / size(); }

void Dynamics::rescale(double factor) {
  for (double& value : s) value *= factor;
  for (double& value : y) value *= factor;
  box_length_ *= factor;
  force_rebuild_ = true;
}

Packing Dynamics::packing(double gamma) const {
  const int n = size();
  Packing out;
  out.box_length = box_length_;
  out.x.resize(n);
  out.y.resize(n);
  out.vx.resize(n);
  out.vy.resize(n);
  out.spin.resize(n);
  out.diameter.resize(n);
  for (int k = 0; k < n; ++k) {
    const int particle = id[k];
    const double y_wrapped = wrap(y[k], box_length_);
    out.x[particle] = wrap(s[k] + gamma * y_wrapped, box_length_);
    out.y[particle] = y_wrapped;
    out.vx[particle] = vx[k];
    out.vy[particle] = vy[k];
    out.spin[particle] = spin[k];
    out.diameter[particle] = diameter[k];
  }
  return out;
}

}  // namespace granrheo::engine::detail
