// The paper's contact law (and the frictionless one) for four contacts at once with AVX2: the
// vector twin of contact_law.h's evaluate_contact<kFrictional, ContactLaw::kPaper>, used by the
// AVX2 force loop (force_loop_avx2.cc). Each lane does exactly the scalar evaluator's
// operations in the scalar evaluator's order (no FMA; the build has -ffp-contract=off), so
// every field it returns is bit-identical to the scalar ContactResult's field of the same name
// (tests/engine/vector_law_test.cc checks this on random contacts, field by field).
//
// REQUIRES of callers: the CPU has AVX2 (vector_kernel_available()); every lane's pair touches
// (r2 < dij^2) with r2 > 0: coincident centres need the scalar law's fixed normal, and the
// force loop masks the lanes that do not touch. What the scalar evaluator computes only for
// diagnostics (spring_energy, overlap_ratio) the force loop forms from `un` and `history`; the
// LAMMPS law is not here: `--contact lammps` uses the scalar loop.
#pragma once

#if defined(__x86_64__)
#include <immintrin.h>

#include "contact_law.h"

namespace granrheo::engine::detail {

// ContactCoefficients as vectors (every lane the same), in the signs the law uses them.
struct VectorCoefficients {
  __m256d minus_kn, minus_eta_n, kt, eta_t, minus_eta_t, mu;

  __attribute__((target("avx2"))) static VectorCoefficients from(const ContactCoefficients& c) {
    return {_mm256_set1_pd(-c.kn),   _mm256_set1_pd(-c.eta_n), _mm256_set1_pd(c.kt),
            _mm256_set1_pd(c.eta_t), _mm256_set1_pd(-c.eta_t), _mm256_set1_pd(c.mu)};
  }
};

// Four evaluated contacts: each field is the lanes' ContactResult field of the same name.
// Without friction the tangential fields are zero and `history` is the u_t given.
struct VectorContact {
  __m256d nx, ny;  // unit normal n_ij (t_ij = (-ny, nx))
  __m256d fx, fy;  // total force on i
  __m256d torque_i, torque_j;
  __m256d arm_i, arm_j;
  __m256d normal_damping;          // -eta_n v_n, along n
  __m256d tangential_dissipative;  // along t: -eta_t v_t sticking, F_t sliding
  __m256d sliding_loss_rate;       // -F_t v_t on sliding lanes, +0 on sticking ones
  __m256d sliding;                 // all bits set on sliding lanes
  __m256d history;                 // u_t after this evaluation
  __m256d un;                      // r - d_ij (< 0 in contact), for the diagnostics
};

// The lanes' contacts at separation (dx, dy), r2 = dx^2 + dy^2, contact distance dij, relative
// lab velocity (dvx, dvy), diameters di, dj, spins wi, wj and tangential displacements ut;
// every argument one value per lane (dt too, all lanes the same).
template <bool kFrictional>
__attribute__((target("avx2"), always_inline)) inline VectorContact evaluate_contacts_avx2(
    const VectorCoefficients& c, __m256d dx, __m256d dy, __m256d r2, __m256d dij, __m256d dvx,
    __m256d dvy, __m256d di, __m256d dj, __m256d wi, __m256d wj, __m256d ut, __m256d dt) {
  const __m256d half = _mm256_set1_pd(0.5);
  const __m256d zero = _mm256_setzero_pd();
  const __m256d sign = _mm256_set1_pd(-0.0);
  VectorContact out;
  const __m256d r = _mm256_sqrt_pd(r2);
  const __m256d inv_r = _mm256_div_pd(_mm256_set1_pd(1.0), r);
  out.nx = _mm256_mul_pd(dx, inv_r);
  out.ny = _mm256_mul_pd(dy, inv_r);
  const __m256d un = _mm256_sub_pd(r, dij);  // < 0 in contact
  out.un = un;
  const __m256d vn = _mm256_add_pd(_mm256_mul_pd(dvx, out.nx), _mm256_mul_pd(dvy, out.ny));
  const __m256d elastic = _mm256_mul_pd(c.minus_kn, un);  // F_el > 0
  out.normal_damping = _mm256_mul_pd(c.minus_eta_n, vn);
  const __m256d fn = _mm256_add_pd(elastic, out.normal_damping);  // along n, not clamped
  if constexpr (kFrictional) {
    // t_ij = (-n_y, n_x); the contact point of i moves with v_i - (d_i/2) w_i t_ij.
    const __m256d tx = _mm256_xor_pd(out.ny, sign);
    const __m256d ty = out.nx;
    const __m256d vt = _mm256_sub_pd(
        _mm256_add_pd(_mm256_mul_pd(dvx, tx), _mm256_mul_pd(dvy, ty)),
        _mm256_mul_pd(half, _mm256_add_pd(_mm256_mul_pd(di, wi), _mm256_mul_pd(dj, wj))));
    out.arm_i = _mm256_mul_pd(half, di);
    out.arm_j = _mm256_mul_pd(half, dj);
    // Coulomb cap mu F_el on the trial force; the spring is frozen while sliding.
    const __m256d trial =
        _mm256_xor_pd(_mm256_add_pd(_mm256_mul_pd(c.kt, ut), _mm256_mul_pd(c.eta_t, vt)), sign);
    const __m256d critical = _mm256_mul_pd(c.mu, elastic);
    // |trial| < critical (false for a NaN, as in the scalar test).
    const __m256d stick = _mm256_cmp_pd(_mm256_andnot_pd(sign, trial), critical, _CMP_LT_OQ);
    const __m256d positive = _mm256_cmp_pd(trial, zero, _CMP_GE_OQ);
    const __m256d capped = _mm256_blendv_pd(_mm256_xor_pd(critical, sign), critical, positive);
    const __m256d ft = _mm256_blendv_pd(capped, trial, stick);
    out.tangential_dissipative = _mm256_blendv_pd(ft, _mm256_mul_pd(c.minus_eta_t, vt), stick);
    out.sliding_loss_rate = _mm256_andnot_pd(stick, _mm256_mul_pd(_mm256_xor_pd(ft, sign), vt));
    out.sliding = _mm256_andnot_pd(stick, _mm256_castsi256_pd(_mm256_set1_epi64x(-1)));
    out.history = _mm256_blendv_pd(ut, _mm256_add_pd(ut, _mm256_mul_pd(vt, dt)), stick);
    out.fx = _mm256_add_pd(_mm256_mul_pd(fn, out.nx), _mm256_mul_pd(ft, tx));
    out.fy = _mm256_add_pd(_mm256_mul_pd(fn, out.ny), _mm256_mul_pd(ft, ty));
    out.torque_i = _mm256_mul_pd(_mm256_xor_pd(out.arm_i, sign), ft);
    out.torque_j = _mm256_mul_pd(_mm256_xor_pd(out.arm_j, sign), ft);
  } else {
    out.fx = _mm256_mul_pd(fn, out.nx);
    out.fy = _mm256_mul_pd(fn, out.ny);
    out.torque_i = out.torque_j = out.arm_i = out.arm_j = zero;
    out.tangential_dissipative = out.sliding_loss_rate = out.sliding = zero;
    out.history = ut;
  }
  return out;
}

}  // namespace granrheo::engine::detail

#endif  // __x86_64__
