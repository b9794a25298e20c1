// What both force loops (force_loop_scalar.cc, force_loop_avx2.cc) share: the arrays one
// evaluation reads and adds into, the booking of one evaluated contact into the particles'
// sums and the totals, and the scalar evaluation of one list entry, so that the AVX2 loop adds
// the scalar loop's operands in the scalar loop's order.
#pragma once

#include <algorithm>
#include <utility>

#include "contact_law.h"
#include "dynamics.h"

namespace granrheo::engine::detail {

// The arrays one force evaluation reads and adds into.
struct LoopArrays {
  const double* __restrict s;
  const double* __restrict y;
  const double* __restrict vx;
  const double* __restrict vy;
  const double* __restrict w;
  const double* __restrict diameter;
  SideArrays sums;  // what the contacts add into the particles (per slot)
  const int* __restrict partner;
  const int16_t* __restrict image_s;  // entry e's shift is box_length * image
  const int16_t* __restrict image_y;
  double box_length;
  double* __restrict history;
  const int* __restrict id;
  // The threaded step's buffers (Dynamics::step with set_threads > 1; null otherwise) and
  // which entries and rows store into them (Dynamics::shared_place_, shared_first_place_).
  EntryBuffers* buffers;
  const int* __restrict shared_place;
  const int* __restrict shared_first_place;
};

// Dynamics' arrays as one evaluation uses them (both loops call it once per evaluation).
inline LoopArrays Dynamics::loop_arrays() {
  return {
      s.data(),
      y.data(),
      vx.data(),
      vy.data(),
      spin.data(),
      diameter.data(),
      {fx.data(), fy.data(), torque.data(), normal_damping_x.data(), normal_damping_y.data(),
       tangential_damping_x.data(), tangential_damping_y.data(), tangential_damping_torque.data()},
      partner_.data(),
      image_s_.data(),
      image_y_.data(),
      box_length_,
      history_.data(),
      id.data(),
      nullptr,
      shared_place_.data(),
      shared_first_place_.data()};
}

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
// no-op on sums that start at +0), so the two give bit-identical results. Without kChannels
// (Dynamics::book_dissipation off) only the forces, torques and the stress's virial are added:
// the dashpot sums and the channels' totals are what the dissipation booking alone reads.
// kBuffered (the threaded step): the totals' operands are stored per entry, and so are the
// partner sides and row sums of the shared particles (EntryBuffers: a particle that an
// earlier part adds into), instead of added; Dynamics then adds them in this order.
template <bool kFrictional, bool kDiagnostics, bool kChannels, bool kBuffered = false>
struct RowSums {
  double fx = 0.0, fy = 0.0, torque = 0.0;
  double dnx = 0.0, dny = 0.0;
  double dtx = 0.0, dty = 0.0, dtw = 0.0;

  // The contact's forces on i, into the row sums.
  void add_own(const Booking& b) {
    fx += b.fx;
    fy += b.fy;
    if constexpr (kChannels) {
      dnx += b.normal_x;
      dny += b.normal_y;
    }
    if constexpr (kFrictional) {
      torque += b.torque_i;
      if constexpr (kChannels) {
        dtx -= b.f_ny;
        dty += b.f_nx;
        dtw -= b.arm_i_f;
      }
    }
  }

  // The contact's forces on its partner j, as the serial loop adds them into `to` at j.
  static void scatter(const Booking& b, const SideArrays& to, int j) {
    to.fx[j] -= b.fx;
    to.fy[j] -= b.fy;
    if constexpr (kChannels) {
      to.damp_nx[j] -= b.normal_x;
      to.damp_ny[j] -= b.normal_y;
    }
    if constexpr (kFrictional) {
      to.torque[j] += b.torque_j;
      if constexpr (kChannels) {
        to.damp_tx[j] += b.f_ny;
        to.damp_ty[j] -= b.f_nx;
        to.damp_tw[j] -= b.arm_j_f;
      }
    }
  }

  // The operands of scatter() stored at place q of `to` (a shared particle's side).
  static void store(const Booking& b, const SideArrays& to, int q) {
    to.fx[q] = b.fx;
    to.fy[q] = b.fy;
    if constexpr (kChannels) {
      to.damp_nx[q] = b.normal_x;
      to.damp_ny[q] = b.normal_y;
    }
    if constexpr (kFrictional) {
      to.torque[q] = b.torque_j;
      if constexpr (kChannels) {
        to.damp_tx[q] = b.f_ny;
        to.damp_ty[q] = b.f_nx;
        to.damp_tw[q] = b.arm_j_f;
      }
    }
  }

  // The operands store() put at place q of `from`.
  static Booking stored(const SideArrays& from, int q) {
    Booking b{};
    b.fx = from.fx[q];
    b.fy = from.fy[q];
    if constexpr (kChannels) {
      b.normal_x = from.damp_nx[q];
      b.normal_y = from.damp_ny[q];
    }
    if constexpr (kFrictional) {
      b.torque_j = from.torque[q];
      if constexpr (kChannels) {
        b.f_ny = from.damp_tx[q];
        b.f_nx = from.damp_ty[q];
        b.arm_j_f = from.damp_tw[q];
      }
    }
    return b;
  }

  // The contact's forces on its partner j (entry e): added into j, or (threaded, j shared)
  // stored at e's place in partner order.
  static void add_partner(const Booking& b, int j, int e, const LoopArrays& a) {
    if constexpr (kBuffered) {
      if (const int q = a.shared_place[e]; q >= 0) {
        store(b, a.buffers->partner, q);
        return;
      }
    }
    scatter(b, a.sums, j);
  }

  void add_particles(const Booking& b, int j, int e, const LoopArrays& a) {
    add_own(b);
    add_partner(b, j, e, a);
  }

  // The contact's share of the totals, in lane e % 4 (or its operands stored for entry e).
  static void add_totals(const Booking& b, EntryTotals& totals, int lane, int e,
                         const LoopArrays& a) {
    if constexpr (kBuffered) {
      EntryBuffers& out = *a.buffers;
      if constexpr (kChannels) out.normal_affine[e] = b.normal_affine;
      if constexpr (kFrictional && kChannels) {
        out.tangential_affine[e] = b.tangential_affine;
        out.sliding_half_step_loss[e] = b.sliding ? b.sliding_loss : 0.0;
        out.sliding_spring_change[e] = b.sliding ? b.sliding_spring_change : 0.0;
        out.frozen_loss[e] = 0.0;
      }
      if constexpr (kFrictional && kDiagnostics) {
        if (b.sliding) totals.sliding_contacts += 1;
      }
      out.virial_xy[e] = b.virial;
      return;
    }
    if constexpr (kChannels) totals.normal_affine[lane] += b.normal_affine;
    if constexpr (kFrictional) {
      if constexpr (kChannels) totals.tangential_affine[lane] -= b.tangential_affine;
      if (b.sliding) {
        if constexpr (kChannels) {
          totals.sliding_half_step_loss[lane] += b.sliding_loss;
          totals.sliding_spring_change[lane] += b.sliding_spring_change;
        }
        if constexpr (kDiagnostics) totals.sliding_contacts += 1;
      }
    }
    totals.virial_xy[lane] += b.virial;
  }

  void add(const ContactResult& contact, double dx, double dy, int j, int e, const LoopArrays& a,
           double dt, EntryTotals& entry_totals, int lane, ForceTotals& totals) {
    const Booking b = book<kFrictional>(contact, dx, dy, dt);
    add_particles(b, j, e, a);
    add_totals(b, entry_totals, lane, e, a);
    if constexpr (kDiagnostics) {
      const double trace = dx * contact.fx + dy * contact.fy;
      if constexpr (kBuffered) {
        a.buffers->virial_trace[e] = trace;
        a.buffers->spring_energy[e] = contact.spring_energy;
      } else {
        totals.virial_trace += trace;
        totals.spring_energy += contact.spring_energy;
      }
      totals.max_overlap_ratio = std::max(totals.max_overlap_ratio, contact.overlap_ratio);
      totals.contacts += 1;
    }
  }

  // A listed pair that does not touch: an opening contact forgets u_t and its frozen spring
  // energy is lost (SPEC.md). Buffered, every operand of the entry is stored as zero (the
  // frozen energy as itself).
  static void open(double& ut, const ContactCoefficients& c, EntryTotals& totals, int lane, int e,
                   const LoopArrays& a) {
    double frozen = 0.0;
    if constexpr (kFrictional) {
      if (ut != 0.0) {
        if constexpr (kChannels) frozen = 0.5 * c.kt * ut * ut;
        if constexpr (kChannels && !kBuffered) totals.frozen_loss[lane] += frozen;
        ut = 0.0;
      }
    }
    if constexpr (kBuffered) {
      // Operands that leave the sums unchanged, as the serial loop leaves them (x - +0 and
      // x + -0 are x for every x).
      Booking zero{};
      zero.sliding = false;
      zero.torque_j = -0.0;
      zero.f_ny = -0.0;
      if (const int q = a.shared_place[e]; q >= 0) store(zero, a.buffers->partner, q);
      add_totals(zero, totals, lane, e, a);
      if constexpr (kFrictional && kChannels) a.buffers->frozen_loss[e] = frozen;
      if constexpr (kDiagnostics) {
        a.buffers->virial_trace[e] = 0.0;
        a.buffers->spring_energy[e] = 0.0;
      }
    }
  }

  // The row sums into particle i (threaded, i shared: into its row buffers).
  void flush(int i, const LoopArrays& a) const {
    if constexpr (kBuffered) {
      if (a.shared_first_place[i] >= 0) {
        add_into(a.buffers->rows, i);
        return;
      }
    }
    add_into(a.sums, i);
  }

  // The row sums that flush() left at slot i of `from` (a shared particle's row buffers),
  // which are then set back to -0.0 (adding -0.0 leaves every sum unchanged).
  static RowSums take(const SideArrays& from, int i) {
    RowSums row;
    row.fx = std::exchange(from.fx[i], -0.0);
    row.fy = std::exchange(from.fy[i], -0.0);
    if constexpr (kChannels) {
      row.dnx = std::exchange(from.damp_nx[i], -0.0);
      row.dny = std::exchange(from.damp_ny[i], -0.0);
    }
    if constexpr (kFrictional) {
      row.torque = std::exchange(from.torque[i], -0.0);
      if constexpr (kChannels) {
        row.dtx = std::exchange(from.damp_tx[i], -0.0);
        row.dty = std::exchange(from.damp_ty[i], -0.0);
        row.dtw = std::exchange(from.damp_tw[i], -0.0);
      }
    }
    return row;
  }

  void add_into(const SideArrays& to, int i) const {
    to.fx[i] += fx;
    to.fy[i] += fy;
    if constexpr (kChannels) {
      to.damp_nx[i] += dnx;
      to.damp_ny[i] += dny;
    }
    if constexpr (kFrictional) {
      to.torque[i] += torque;
      if constexpr (kChannels) {
        to.damp_tx[i] += dtx;
        to.damp_ty[i] += dty;
        to.damp_tw[i] += dtw;
      }
    }
  }
};

// Entry e of row i, evaluated by the scalar contact law (both loops use it; the AVX2 loop for
// groups with coincident centres and for the entries past its last full group).
template <bool kFrictional, contract::ContactLaw kLaw, bool kDiagnostics, bool kChannels,
          bool kBuffered = false>
inline void scalar_entry(int i, int e, const LoopArrays& a, const ContactCoefficients& c,
                         double gamma, double gdot, double dt,
                         RowSums<kFrictional, kDiagnostics, kChannels, kBuffered>& sums,
                         EntryTotals& entry_totals, ForceTotals& totals) {
  using Sums = RowSums<kFrictional, kDiagnostics, kChannels, kBuffered>;
  const int j = a.partner[e];
  const int lane = e % 4;
  const double dy = a.y[i] - a.y[j] - a.box_length * a.image_y[e];
  const double dx = a.s[i] - a.s[j] - a.box_length * a.image_s[e] + gamma * dy;
  const double r2 = dx * dx + dy * dy;
  const double dij = 0.5 * (a.diameter[i] + a.diameter[j]);
  if (r2 >= dij * dij) {
    Sums::open(a.history[e], c, entry_totals, lane, e, a);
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
  sums.add(contact, dx, dy, j, e, a, dt, entry_totals, lane, totals);
}

}  // namespace granrheo::engine::detail
