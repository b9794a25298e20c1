// Dynamics' force evaluation: the choice of loop, and the scalar loop, which evaluates every
// listed pair by contact_law.h's evaluate_contact and books its dissipation (dynamics.h).
#include "dynamics.h"
#include "force_loop.h"

namespace granrheo::engine::detail {

const ForceTotals& Dynamics::compute_forces(double gamma, double gdot, double dt,
                                            bool diagnostics) {
  if (needs_rebuild(gamma)) rebuild(gamma);
  const bool frictional = coefficients_.frictional();
  const bool paper = coefficients_.law == contract::ContactLaw::kPaper;
  if (diagnostics) {
    if (!frictional) {
      force_loop<false, contract::ContactLaw::kPaper, true>(gamma, gdot, dt);
    } else if (paper) {
      force_loop<true, contract::ContactLaw::kPaper, true>(gamma, gdot, dt);
    } else {
      force_loop<true, contract::ContactLaw::kLammps, true>(gamma, gdot, dt);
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
      force_loop<false, contract::ContactLaw::kPaper, false>(gamma, gdot, dt);
    } else if (paper) {
      force_loop<true, contract::ContactLaw::kPaper, false>(gamma, gdot, dt);
    } else {
      force_loop<true, contract::ContactLaw::kLammps, false>(gamma, gdot, dt);
    }
  }
  return totals_;
}

void Dynamics::clear_sums() {
  const int n = size();
  for (std::vector<double>* values : {&fx, &fy, &normal_damping_x, &normal_damping_y}) {
    values->assign(n, 0.0);
  }
  if (coefficients_.frictional()) {
    for (std::vector<double>* values :
         {&torque, &tangential_damping_x, &tangential_damping_y, &tangential_damping_torque}) {
      values->assign(n, 0.0);
    }
  }
}

template <bool kFrictional, contract::ContactLaw kLaw, bool kDiagnostics>
void Dynamics::force_loop(double gamma, double gdot, double dt) {
  const int n = size();
  clear_sums();
  ForceTotals totals;
  EntryTotals entry_totals;
  const ContactCoefficients c = coefficients_;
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

}  // namespace granrheo::engine::detail
