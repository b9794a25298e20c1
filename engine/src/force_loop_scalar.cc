// Dynamics' force evaluation: the choice of loop, and the scalar loop, which evaluates every
// listed pair by contact_law.h's evaluate_contact and books its dissipation (dynamics.h).
#include "dynamics.h"
#include "force_loop.h"

namespace granrheo::engine::detail {
#if GRANRHEO_HAVE_AVX2_KERNEL
namespace {

// Calls loop.operator()<kFrictional, kDiagnostics>() with the run-time choice.
template <class Loop>
void with_variant(bool frictional, bool diagnostics, Loop& loop) {
  if (frictional) {
    diagnostics ? loop.template operator()<true, true>() : loop.template operator()<true, false>();
  } else {
    diagnostics ? loop.template operator()<false, true>()
                : loop.template operator()<false, false>();
  }
}

}  // namespace
#endif

const ForceTotals& Dynamics::compute_forces(double gamma, double gdot, double dt,
                                            bool diagnostics) {
  if (needs_rebuild(gamma)) rebuild(gamma);
  evaluate(gamma, gdot, dt, diagnostics);
  return totals_;
}

void Dynamics::evaluate(double gamma, double gdot, double dt, bool diagnostics) {
  if (book_dissipation) {
    evaluate_forces<true>(gamma, gdot, dt, diagnostics);
  } else {
    evaluate_forces<false>(gamma, gdot, dt, diagnostics);
  }
}

template <bool kChannels>
void Dynamics::evaluate_forces(double gamma, double gdot, double dt, bool diagnostics) {
  using contract::ContactLaw;
  const bool frictional = coefficients_.frictional();
  const bool paper = coefficients_.law == ContactLaw::kPaper;
#if GRANRHEO_HAVE_AVX2_KERNEL
  if (use_vector_kernel && vector_kernel_available() && (!frictional || paper)) {
    clear_sums();
    const int entries = static_cast<int>(partner_.size());
    if (static_cast<int>(owner_.size()) != entries) set_owners();
    EntryTotals spilled;
    ForceTotals totals;
    auto loop = [&]<bool kFrictional, bool kDiagnostics>() {
      force_loop_avx2<kFrictional, kChannels, false, kDiagnostics>(gamma, gdot, dt, 0, entries,
                                                                   loop_arrays(), spilled, totals);
    };
    with_variant(frictional, diagnostics, loop);
    spilled.into(totals);
    totals.has_diagnostics = diagnostics;
    totals_ = totals;
    return;
  }
#endif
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
  if (!frictional) {
    force_loop<false, ContactLaw::kPaper, false, kChannels>(gamma, gdot, dt);
  } else if (paper) {
    force_loop<true, ContactLaw::kPaper, false, kChannels>(gamma, gdot, dt);
  } else {
    force_loop<true, ContactLaw::kLammps, false, kChannels>(gamma, gdot, dt);
  }
}

// One part of the threaded step's evaluation: rows [row_begin, row_end), added into
// the particles (zeroed before, by step_threaded) except for what the entry buffers take
// (EntryBuffers: the totals' operands and the shared particles' sides). The same
// choice of loop as evaluate_forces(), so that every entry is evaluated by the law the serial
// step uses.
template <bool kChannels>
void Dynamics::evaluate_rows(double gamma, double gdot, double dt, bool diagnostics, int row_begin,
                             int row_end, EntryTotals& entry_totals, ForceTotals& totals) {
  using contract::ContactLaw;
  LoopArrays a = loop_arrays();
  a.buffers = &buffers_;
  const bool frictional = coefficients_.frictional();
  const bool paper = coefficients_.law == ContactLaw::kPaper;
#if GRANRHEO_HAVE_AVX2_KERNEL
  if (use_vector_kernel && vector_kernel_available() && (!frictional || paper)) {
    const int begin = list_start_[row_begin];
    const int end = list_start_[row_end];
    auto loop = [&]<bool kFrictional, bool kDiagnostics>() {
      force_loop_avx2<kFrictional, kChannels, true, kDiagnostics>(gamma, gdot, dt, begin, end, a,
                                                                  entry_totals, totals);
    };
    with_variant(frictional, diagnostics, loop);
    return;
  }
#endif
  auto rows = [&]<bool kFrictional, ContactLaw kLaw, bool kDiagnostics>() {
    force_rows<kFrictional, kLaw, kDiagnostics, kChannels, true>(gamma, gdot, dt, row_begin,
                                                                 row_end, a, entry_totals, totals);
  };
  if (diagnostics) {
    if (!frictional) {
      rows.template operator()<false, ContactLaw::kPaper, true>();
    } else if (paper) {
      rows.template operator()<true, ContactLaw::kPaper, true>();
    } else {
      rows.template operator()<true, ContactLaw::kLammps, true>();
    }
  } else if (!frictional) {
    rows.template operator()<false, ContactLaw::kPaper, false>();
  } else if (paper) {
    rows.template operator()<true, ContactLaw::kPaper, false>();
  } else {
    rows.template operator()<true, ContactLaw::kLammps, false>();
  }
}

template void Dynamics::evaluate_rows<false>(double, double, double, bool, int, int, EntryTotals&,
                                             ForceTotals&);
template void Dynamics::evaluate_rows<true>(double, double, double, bool, int, int, EntryTotals&,
                                            ForceTotals&);

void Dynamics::clear_sums() {
  size_sums();
  clear_sums(0, size());
}

// The arrays the force loops add into, sized (empty when unused: the channels' without the
// channels, the torques at mu = 0 keep their size).
void Dynamics::size_sums() {
  const size_t n = id.size();
  for (std::vector<double>* values : {&fx, &fy, &torque}) values->resize(n);
  if (book_dissipation) {
    for (std::vector<double>* values : {&normal_damping_x, &normal_damping_y, &tangential_damping_x,
                                        &tangential_damping_y, &tangential_damping_torque}) {
      values->resize(n);
    }
  }
}

// Zeroes slots [begin, end) of the sums the next evaluation adds into (REQUIRES size_sums()).
void Dynamics::clear_sums(int begin, int end) {
  auto zero = [&](std::vector<double>& values) {
    std::fill(values.begin() + begin, values.begin() + end, 0.0);
  };
  zero(fx);
  zero(fy);
  if (book_dissipation) {
    zero(normal_damping_x);
    zero(normal_damping_y);
  }
  if (coefficients_.frictional()) {
    zero(torque);
    if (book_dissipation) {
      zero(tangential_damping_x);
      zero(tangential_damping_y);
      zero(tangential_damping_torque);
    }
  }
}

template <bool kFrictional, contract::ContactLaw kLaw, bool kDiagnostics, bool kChannels,
          bool kBuffered>
void Dynamics::force_rows(double gamma, double gdot, double dt, int row_begin, int row_end,
                          const LoopArrays& arrays, EntryTotals& entry_totals,
                          ForceTotals& totals) {
  const LoopArrays a = arrays;  // a local copy: its pointers stay in registers
  const ContactCoefficients c = coefficients_;
  for (int i = row_begin; i < row_end; ++i) {
    RowSums<kFrictional, kDiagnostics, kChannels, kBuffered> row;
    const int end = list_start_[i + 1];
    for (int e = list_start_[i]; e < end; ++e) {
      scalar_entry<kFrictional, kLaw, kDiagnostics, kChannels, kBuffered>(
          i, e, a, c, gamma, gdot, dt, row, entry_totals, totals);
    }
    row.flush(i, a);
  }
}

template <bool kFrictional, contract::ContactLaw kLaw, bool kDiagnostics, bool kChannels>
void Dynamics::force_loop(double gamma, double gdot, double dt) {
  clear_sums();
  ForceTotals totals;
  EntryTotals entry_totals;
  force_rows<kFrictional, kLaw, kDiagnostics, kChannels, false>(
      gamma, gdot, dt, 0, size(), loop_arrays(), entry_totals, totals);
  entry_totals.into(totals);
  totals.has_diagnostics = kDiagnostics;
  totals_ = totals;
}

}  // namespace granrheo::engine::detail
