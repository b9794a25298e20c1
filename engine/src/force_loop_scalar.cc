// Dynamics' force evaluation: the choice of loop, and the scalar loop, which evaluates every
// listed pair by contact_law.h's evaluate_contact and books its dissipation (dynamics.h).
#include "dynamics.h"
#include "force_loop.h"

namespace granrheo::engine::detail {

const ForceTotals& Dynamics::compute_forces(double gamma, double gdot, double dt,
                                            bool diagnostics) {
  if (needs_rebuild(gamma)) rebuild(gamma);
  if (book_dissipation) {
    evaluate_forces<true>(gamma, gdot, dt, diagnostics);
  } else {
    evaluate_forces<false>(gamma, gdot, dt, diagnostics);
  }
  return totals_;
}

template <bool kChannels>
void Dynamics::evaluate_forces(double gamma, double gdot, double dt, bool diagnostics) {
  using contract::ContactLaw;
  const bool frictional = coefficients_.frictional();
  const bool paper = coefficients_.law == ContactLaw::kPaper;
  if (diagnostics) {
    if (!frictional) {
      force_loop<false, ContactLaw::kPaper, true, kChannels>(gamma, gdot, dt);
    } else if (paper) {
      force_loop<true, ContactLaw::kPaper, true, kChannels>(gamma, gdot, dt);
    } else {
      force_loop<true, ContactLaw::kLammps, true, kChannels>(gamma, gdot, dt);
    }
    return;
  }
#if GRANRHEO_HAVE_AVX2_KERNEL
  if (use_vector_kernel && vector_kernel_available() && (!frictional || paper)) {
    if (frictional) {
      force_loop_avx2<true, kChannels>(gamma, gdot, dt);
    } else {
      force_loop_avx2<false, kChannels>(gamma, gdot, dt);
    }
    return;
  }
#endif
  if (!frictional) {
    force_loop<false, ContactLaw::kPaper, false, kChannels>(gamma, gdot, dt);
  } else if (paper) {
    force_loop<true, ContactLaw::kPaper, false, kChannels>(gamma, gdot, dt);
  } else {
    force_loop<true, ContactLaw::kLammps, false, kChannels>(gamma, gdot, dt);
  }
}

void Dynamics::clear_sums() {
  const int n = size();
  fx.assign(n, 0.0);
  fy.assign(n, 0.0);
  if (book_dissipation) {
    normal_damping_x.assign(n, 0.0);
    normal_damping_y.assign(n, 0.0);
  }
  if (coefficients_.frictional()) {
    torque.assign(n, 0.0);
    if (book_dissipation) {
      for (std::vector<double>* values :
           {&tangential_damping_x, &tangential_damping_y, &tangential_damping_torque}) {
        values->assign(n, 0.0);
      }
    }
  }
}

template <bool kFrictional, contract::ContactLaw kLaw, bool kDiagnostics, bool kChannels>
void Dynamics::force_loop(double gamma, double gdot, double dt) {
  const int n = size();
  clear_sums();
  ForceTotals totals;
  EntryTotals entry_totals;
  const ContactCoefficients c = coefficients_;
  const LoopArrays a = loop_arrays();
  for (int i = 0; i < n; ++i) {
    RowSums<kFrictional, kDiagnostics, kChannels> row;
    const int end = list_start_[i + 1];
    for (int e = list_start_[i]; e < end; ++e) {
      scalar_entry<kFrictional, kLaw, kDiagnostics, kChannels>(i, e, a, c, gamma, gdot, dt, row,
                                                               entry_totals, totals);
    }
    row.flush(i, a);
  }
  entry_totals.into(totals);
  totals.has_diagnostics = kDiagnostics;
  totals_ = totals;
}

}  // namespace granrheo::engine::detail
