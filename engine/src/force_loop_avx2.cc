// Dynamics' AVX2 force loop (x86-64 builds, chosen at run time), for the steps under the
// paper's law and mu = 0, with and without diagnostics: contact_law_avx2.h's law four contacts
// at a time, booked as force_loop.h books the scalar loop's contacts.
#include <cstdlib>
#include <string>

#include "dynamics.h"
#include "force_loop.h"

#if GRANRHEO_HAVE_AVX2_KERNEL
#include <immintrin.h>

#include "contact_law_avx2.h"
#endif

namespace granrheo::engine::detail {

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
// evaluated in two groups of four lanes by evaluate_contacts_avx2 (contact_law_avx2.h, each
// lane bit-identical to evaluate_contact), each lane's forces are then added into the
// particles by RowSums::add_particles, lane by lane in list order, and the totals into
// EntryTotals' four lanes as vectors (entry e into lane e % 4, in entry order): the scalar
// loop's operands in the scalar loop's order, so the result is bit-identical to force_loop's.
// A listed pair that does not touch is booked as zeros; a group with coincident centres goes
// to the scalar law whole. (no-tree-slp-vectorize: GCC's SLP pass paired the scalar row
// sums into 16-byte loads of two 8-byte stores, a store-forwarding stall, in this loop's
// first form.) Without kChannels only the forces, torques, histories and the virial are formed.
// Entries [begin, end) (whole rows): the serial step passes the whole list; the threaded step
// (kBuffered) one part's rows, with the totals' operands and the shared particles' sides
// stored (RowSums' kBuffered) rather than added. kDiagnostics (a diagnostics step): each
// touching lane's pressure virial, spring energy, overlap ratio and sliding flag are formed
// four at a time too and added into `totals` lane by lane in list order, as RowSums::add adds
// them (stored per entry when kBuffered, zeros for a pair that does not touch, as
// RowSums::open stores them).
template <bool kFrictional, bool kChannels, bool kBuffered, bool kDiagnostics>
__attribute__((target("avx2"), optimize("no-tree-slp-vectorize"))) void Dynamics::force_loop_avx2(
    double gamma, double gdot, double dt, int begin, int entries, const LoopArrays& arrays,
    EntryTotals& spilled, ForceTotals& totals) {
  const LoopArrays a = arrays;  // a local copy: its pointers stay in registers
  using Sums = RowSums<kFrictional, kDiagnostics, kChannels, kBuffered>;
  const ContactCoefficients c = coefficients_;
  const int* __restrict owner = owner_.data();
  const __m256d v_gamma = _mm256_set1_pd(gamma);
  const __m256d v_length = _mm256_set1_pd(a.box_length);
  const __m256d v_gdot = _mm256_set1_pd(gdot);
  const __m256d v_dt = _mm256_set1_pd(dt);
  const __m256d v_half = _mm256_set1_pd(0.5);
  const __m256d v_zero = _mm256_setzero_pd();
  const __m256d v_half_kt = _mm256_set1_pd(0.5 * c.kt);
  const __m256d v_half_kn = _mm256_set1_pd(0.5 * c.kn);
  const __m256d v_sign = _mm256_set1_pd(-0.0);
  const VectorCoefficients law = VectorCoefficients::from(c);

  // Per lane of a group of eight: what its Booking adds to the particles (zeros for a pair
  // that does not touch) and its new u_t; per half, what it adds to the totals.
  alignas(64) double lane_fx[8], lane_fy[8], lane_normal_x[8], lane_normal_y[8], lane_torque_i[8],
      lane_torque_j[8], lane_f_ny[8], lane_f_nx[8], lane_arm_i_f[8], lane_arm_j_f[8],
      lane_history[8];
  // Diagnostics per lane, +0 for a pair that does not touch (adding +0 to a sum that started
  // at +0 changes nothing, nor does a maximum with +0 of one that started at 0): dx F_x +
  // dy F_y, the spring energy and -u_n / d_ij.
  alignas(64) double lane_trace[8], lane_spring[8], lane_overlap[8];
  __m256d half_normal_affine[2], half_tangential_affine[2], half_sliding_loss[2], half_frozen[2],
      half_virial[2];
  VectorTotals sum{v_zero, v_zero, v_zero, v_zero, v_zero};
  sum.load(spilled);  // `spilled`: the totals while the scalar law adds to them

  Sums sums;
  int row = entries > begin ? owner[begin] : 0;
  // Entry e's row is `i`: flush the finished row's sums first.
  auto enter_row = [&](int i) {
    if (i != row) {
      sums.flush(row, a);
      sums = Sums();
      row = i;
    }
  };
  // Entries [begin, end) by the scalar law, the vector totals handed over and back. Inlined:
  // called out of line, it would take `sums` by reference, which then could not stay in
  // registers in the lane loop below (one load and store per row sum and entry).
  auto scalar_entries = [&](int begin, int end, VectorTotals& vector_totals)
      __attribute__((always_inline)) {
    vector_totals.store(spilled);
    for (int e = begin; e < end; ++e) {
      enter_row(owner[e]);
      scalar_entry<kFrictional, contract::ContactLaw::kPaper, kDiagnostics, kChannels, kBuffered>(
          owner[e], e, a, c, gamma, gdot, dt, sums, spilled, totals);
    }
    vector_totals.load(spilled);
  };
  int e0 = begin;
  // Groups of eight entries, evaluated as two independent groups of four so that the two
  // square roots and divisions overlap, then added lane by lane.
  for (; e0 + 8 <= entries; e0 += 8) {
    int scalar_bits = 0;  // halves with coincident centres (the group goes to the scalar law)
    int touch_bits = 0;   // diagnostics: lane k touches (bit k), and slides
    int sliding_bits = 0;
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
      const __m256d shift_y = _mm256_mul_pd(
          v_length, _mm256_cvtepi32_pd(_mm_cvtepi16_epi32(
                        _mm_loadl_epi64(reinterpret_cast<const __m128i*>(a.image_y + eh)))));
      const __m256d shift_s = _mm256_mul_pd(
          v_length, _mm256_cvtepi32_pd(_mm_cvtepi16_epi32(
                        _mm_loadl_epi64(reinterpret_cast<const __m128i*>(a.image_s + eh)))));
      const __m256d dy = _mm256_sub_pd(_mm256_sub_pd(yi, yj), shift_y);
      const __m256d dx =
          _mm256_add_pd(_mm256_sub_pd(_mm256_sub_pd(si, sj), shift_s), _mm256_mul_pd(v_gamma, dy));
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
      __m256d wi = v_zero, wj = v_zero, ut = v_zero;
      if constexpr (kFrictional) {
        wi = GRANRHEO_LOAD_I(a.w);
        wj = GRANRHEO_LOAD_J(a.w);
        ut = _mm256_loadu_pd(a.history + eh);
      }
      const VectorContact contact = evaluate_contacts_avx2<kFrictional>(
          law, dx, dy, r2, dij, dvx, dvy, di, dj, wi, wj, ut, v_dt);
      if constexpr (kDiagnostics) {
        // As evaluate_contact forms them: 0.5 kn un un + 0.5 kt ut ut, -un / dij.
        __m256d spring = _mm256_mul_pd(_mm256_mul_pd(v_half_kn, contact.un), contact.un);
        if constexpr (kFrictional) {
          spring = _mm256_add_pd(
              spring, _mm256_mul_pd(_mm256_mul_pd(v_half_kt, contact.history), contact.history));
        }
        _mm256_store_pd(lane_spring + h, _mm256_and_pd(touch, spring));
        _mm256_store_pd(lane_trace + h,
                        _mm256_and_pd(touch, _mm256_add_pd(_mm256_mul_pd(dx, contact.fx),
                                                           _mm256_mul_pd(dy, contact.fy))));
        _mm256_store_pd(
            lane_overlap + h,
            _mm256_and_pd(touch, _mm256_div_pd(_mm256_xor_pd(contact.un, v_sign), dij)));
        touch_bits |= _mm256_movemask_pd(touch) << h;
        if constexpr (kFrictional) {
          sliding_bits |= _mm256_movemask_pd(_mm256_and_pd(touch, contact.sliding)) << h;
        }
      }
      // The lanes booked as book() books a contact, a pair that does not touch as zeros.
      const __m256d fx = _mm256_and_pd(touch, contact.fx);
      const __m256d fy = _mm256_and_pd(touch, contact.fy);
      _mm256_store_pd(lane_fx + h, fx);
      _mm256_store_pd(lane_fy + h, fy);
      if constexpr (kChannels) {
        const __m256d normal_x =
            _mm256_and_pd(touch, _mm256_mul_pd(contact.normal_damping, contact.nx));
        const __m256d normal_y =
            _mm256_and_pd(touch, _mm256_mul_pd(contact.normal_damping, contact.ny));
        _mm256_store_pd(lane_normal_x + h, normal_x);
        _mm256_store_pd(lane_normal_y + h, normal_y);
        half_normal_affine[h / 4] = _mm256_and_pd(touch, _mm256_mul_pd(normal_x, dy));
      }
      half_virial[h / 4] =
          _mm256_and_pd(touch, _mm256_add_pd(_mm256_mul_pd(dx, fy), _mm256_mul_pd(dy, fx)));
      if constexpr (kFrictional) {
        _mm256_store_pd(lane_torque_i + h, _mm256_and_pd(touch, contact.torque_i));
        _mm256_store_pd(lane_torque_j + h, _mm256_and_pd(touch, contact.torque_j));
        if constexpr (kChannels) {
          const __m256d f = contact.tangential_dissipative;
          const __m256d f_ny = _mm256_and_pd(touch, _mm256_mul_pd(f, contact.ny));
          _mm256_store_pd(lane_f_ny + h, f_ny);
          _mm256_store_pd(lane_f_nx + h, _mm256_and_pd(touch, _mm256_mul_pd(f, contact.nx)));
          _mm256_store_pd(lane_arm_i_f + h, _mm256_and_pd(touch, _mm256_mul_pd(contact.arm_i, f)));
          _mm256_store_pd(lane_arm_j_f + h, _mm256_and_pd(touch, _mm256_mul_pd(contact.arm_j, f)));
          half_tangential_affine[h / 4] = _mm256_and_pd(touch, _mm256_mul_pd(f_ny, dy));
          half_sliding_loss[h / 4] =
              _mm256_and_pd(touch, _mm256_mul_pd(contact.sliding_loss_rate, v_dt));
          half_frozen[h / 4] =
              _mm256_andnot_pd(touch, _mm256_mul_pd(_mm256_mul_pd(v_half_kt, ut), ut));
        }
        // u_t: the law's on touching pairs; an opening contact forgets it (its frozen spring
        // energy is lost), becoming +0 only if it was not zero, as in RowSums::open().
        const __m256d opened = _mm256_andnot_pd(_mm256_cmp_pd(ut, v_zero, _CMP_NEQ_UQ), ut);
        _mm256_store_pd(lane_history + h, _mm256_blendv_pd(opened, contact.history, touch));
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
    if constexpr (kBuffered) {
      // The totals' operands, eight entries at a time.
      EntryBuffers& out = *a.buffers;
      for (int k = 0; k < 2; ++k) {
        const int eh = e0 + 4 * k;
        _mm256_storeu_pd(out.virial_xy + eh, half_virial[k]);
        if constexpr (kChannels) _mm256_storeu_pd(out.normal_affine + eh, half_normal_affine[k]);
        if constexpr (kFrictional && kChannels) {
          _mm256_storeu_pd(out.tangential_affine + eh, half_tangential_affine[k]);
          _mm256_storeu_pd(out.sliding_half_step_loss + eh, half_sliding_loss[k]);
          _mm256_storeu_pd(out.sliding_spring_change + eh, v_zero);
          _mm256_storeu_pd(out.frozen_loss + eh, half_frozen[k]);
        }
      }
    } else {
      for (int k = 0; k < 2; ++k) {
        if constexpr (kChannels) {
          sum.normal_affine = _mm256_add_pd(sum.normal_affine, half_normal_affine[k]);
        }
        sum.virial_xy = _mm256_add_pd(sum.virial_xy, half_virial[k]);
        if constexpr (kFrictional && kChannels) {
          // (x - y is x + (-y): the scalar law's tangential_affine -= ...)
          sum.tangential_affine = _mm256_sub_pd(sum.tangential_affine, half_tangential_affine[k]);
          sum.sliding_half_step_loss =
              _mm256_add_pd(sum.sliding_half_step_loss, half_sliding_loss[k]);
          sum.frozen_loss = _mm256_add_pd(sum.frozen_loss, half_frozen[k]);
        }
      }
    }
    if constexpr (kFrictional) {
      _mm256_storeu_pd(a.history + e0, _mm256_load_pd(lane_history));
      _mm256_storeu_pd(a.history + e0 + 4, _mm256_load_pd(lane_history + 4));
    }
    // The lanes into the particles; kStored: some lane's partner is a shared particle that
    // this part stores for (threaded only; RowSums::add_partner), else every lane adds.
    auto book_lanes = [&]<bool kStored>() __attribute__((always_inline)) {
      for (int lane = 0; lane < 8; ++lane) {
        const int e = e0 + lane;
        enter_row(owner[e]);
        Booking booking{};
        booking.fx = lane_fx[lane];
        booking.fy = lane_fy[lane];
        if constexpr (kChannels) {
          booking.normal_x = lane_normal_x[lane];
          booking.normal_y = lane_normal_y[lane];
        }
        if constexpr (kFrictional) {
          booking.torque_i = lane_torque_i[lane];
          booking.torque_j = lane_torque_j[lane];
          if constexpr (kChannels) {
            booking.f_ny = lane_f_ny[lane];
            booking.f_nx = lane_f_nx[lane];
            booking.arm_i_f = lane_arm_i_f[lane];
            booking.arm_j_f = lane_arm_j_f[lane];
          }
        }
        if constexpr (kStored) {
          sums.add_particles(booking, a.partner[e], e, a);
        } else {
          sums.add_own(booking);
          Sums::scatter(booking, a.sums, a.partner[e]);
        }
        if constexpr (kDiagnostics) {
          if constexpr (kBuffered) {
            a.buffers->virial_trace[e] = lane_trace[lane];
            a.buffers->spring_energy[e] = lane_spring[lane];
          } else {
            totals.virial_trace += lane_trace[lane];
            totals.spring_energy += lane_spring[lane];
          }
          totals.max_overlap_ratio = std::max(totals.max_overlap_ratio, lane_overlap[lane]);
        }
      }
    };
    bool stored = false;
    if constexpr (kBuffered) {
      // (shared_place is -1, sign bit set, for an entry that adds directly.)
      stored = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_loadu_si256(
                   reinterpret_cast<const __m256i*>(a.shared_place + e0)))) != 0xff;
    }
    if (stored) {
      book_lanes.template operator()<true>();
    } else {
      book_lanes.template operator()<false>();
    }
    if constexpr (kDiagnostics) {
      totals.contacts += __builtin_popcount(touch_bits);
      spilled.sliding_contacts += __builtin_popcount(sliding_bits);
    }
  }
  scalar_entries(e0, entries, sum);  // past the last full group
  sum.store(spilled);
  if (entries > begin) sums.flush(row, a);
}

#define GRANRHEO_INSTANTIATE(kFrictional, kChannels, kBuffered, kDiagnostics)               \
  template void Dynamics::force_loop_avx2<kFrictional, kChannels, kBuffered, kDiagnostics>( \
      double gamma, double gdot, double dt, int begin, int end, const LoopArrays& a,        \
      EntryTotals& spilled, ForceTotals& totals);
#define GRANRHEO_INSTANTIATE_ALL(kFrictional, kChannels)     \
  GRANRHEO_INSTANTIATE(kFrictional, kChannels, false, false) \
  GRANRHEO_INSTANTIATE(kFrictional, kChannels, false, true)  \
  GRANRHEO_INSTANTIATE(kFrictional, kChannels, true, false)  \
  GRANRHEO_INSTANTIATE(kFrictional, kChannels, true, true)
GRANRHEO_INSTANTIATE_ALL(false, false)
GRANRHEO_INSTANTIATE_ALL(false, true)
GRANRHEO_INSTANTIATE_ALL(true, false)
GRANRHEO_INSTANTIATE_ALL(true, true)
#undef GRANRHEO_INSTANTIATE_ALL
#undef GRANRHEO_INSTANTIATE

#endif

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

}  // namespace granrheo::engine::detail
