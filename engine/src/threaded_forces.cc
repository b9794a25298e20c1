// The threaded step's force bookkeeping (Dynamics::set_threads > 1, dynamics.h): the row split
// and the per-entry buffers, the gather of the partners' sides into the particles, and the
// reduction of the totals' operands, each in the serial loop's order so that the sums are the
// serial step's bits.
#include <algorithm>

#include "dynamics.h"
#include "dynamics_loops.h"
#include "force_loop.h"

namespace granrheo::engine::detail {

void Dynamics::prepare_threaded_evaluation() {
  const int n = size();
  const int entries = static_cast<int>(partner_.size());
  size_sums();
  // The buffers, pointed at every step (a copy of the Dynamics has its own storage).
  using Member = double* __restrict EntryBuffers::*;
  static constexpr Member kMembers[] = {&EntryBuffers::fx,
                                        &EntryBuffers::fy,
                                        &EntryBuffers::torque,
                                        &EntryBuffers::damp_nx,
                                        &EntryBuffers::damp_ny,
                                        &EntryBuffers::damp_tx,
                                        &EntryBuffers::damp_ty,
                                        &EntryBuffers::damp_tw,
                                        &EntryBuffers::virial_xy,
                                        &EntryBuffers::normal_affine,
                                        &EntryBuffers::tangential_affine,
                                        &EntryBuffers::sliding_half_step_loss,
                                        &EntryBuffers::sliding_spring_change,
                                        &EntryBuffers::frozen_loss,
                                        &EntryBuffers::virial_trace,
                                        &EntryBuffers::spring_energy};
  constexpr size_t kCount = sizeof kMembers / sizeof kMembers[0];
  static_assert(kCount * sizeof(double*) == sizeof(EntryBuffers), "every buffer listed");
  entry_storage_.resize(kCount);
  for (size_t k = 0; k < kCount; ++k) {
    entry_storage_[k].resize(entries);
    buffers_.*kMembers[k] = entry_storage_[k].data();
  }
  const bool derived = static_cast<int>(owner_.size()) == entries &&
                       static_cast<int>(partner_start_.size()) == n + 1;
  if (derived && prepared_build_ == builds_ &&
      static_cast<int>(row_split_.size()) == threads_ + 1) {
    return;  // the same list as the last step's: the same split
  }
  if (!derived) set_owners();
  prepared_build_ = builds_;
  // Rows split so that each thread has about as many entries plus particles (the kicks).
  row_split_.assign(threads_ + 1, n);
  row_split_[0] = 0;
  const int64_t total = static_cast<int64_t>(entries) + n;
  int row = 0;
  for (int t = 1; t < threads_; ++t) {
    const int64_t target = total * t / threads_;
    while (row < n && static_cast<int64_t>(list_start_[row]) + row < target) ++row;
    row_split_[t] = row;
  }
}

// Particle p's sums are what the serial loop adds, in its order: from +0, the partner sides of
// the entries naming p (all in rows before p's, in entry order), then p's own row sum, which
// evaluate_rows left in the particle's arrays.
void Dynamics::gather_forces(int begin, int end) {
  const EntryBuffers& in = buffers_;
  const bool frictional = coefficients_.frictional();
  const bool channels = book_dissipation;
  for (int p = begin; p < end; ++p) {
    const int first = partner_start_[p];
    const int last = partner_start_[p + 1];
    double sum_fx = 0.0, sum_fy = 0.0, sum_torque = 0.0;
    for (int k = first; k < last; ++k) {
      sum_fx -= in.fx[k];
      sum_fy -= in.fy[k];
      if (frictional) sum_torque += in.torque[k];
    }
    fx[p] = sum_fx + fx[p];
    fy[p] = sum_fy + fy[p];
    if (frictional) torque[p] = sum_torque + torque[p];
    if (!channels) continue;
    double nx = 0.0, ny = 0.0, tx = 0.0, ty = 0.0, tw = 0.0;
    for (int k = first; k < last; ++k) {
      nx -= in.damp_nx[k];
      ny -= in.damp_ny[k];
      if (frictional) {
        tx += in.damp_tx[k];
        ty -= in.damp_ty[k];
        tw -= in.damp_tw[k];
      }
    }
    normal_damping_x[p] = nx + normal_damping_x[p];
    normal_damping_y[p] = ny + normal_damping_y[p];
    if (frictional) {
      tangential_damping_x[p] = tx + tangential_damping_x[p];
      tangential_damping_y[p] = ty + tangential_damping_y[p];
      tangential_damping_torque[p] = tw + tangential_damping_torque[p];
    }
  }
}

// The totals from the entries' operands: EntryTotals' lanes (entry e into lane e % 4, in entry
// order) and the diagnostics' sums in entry order, as the serial loop adds them.
void Dynamics::reduce_entry_totals(bool diagnostics, ForceTotals& totals) const {
  const int entries = static_cast<int>(partner_.size());
  const EntryBuffers& in = buffers_;
  EntryTotals lanes;
  const bool frictional = coefficients_.frictional();
  const bool channels = book_dissipation;
  add_lanes(in.virial_xy, entries, false, lanes.virial_xy);
  if (channels) {
    add_lanes(in.normal_affine, entries, false, lanes.normal_affine);
    if (frictional) {
      add_lanes(in.tangential_affine, entries, true, lanes.tangential_affine);
      add_lanes(in.sliding_half_step_loss, entries, false, lanes.sliding_half_step_loss);
      add_lanes(in.sliding_spring_change, entries, false, lanes.sliding_spring_change);
      add_lanes(in.frozen_loss, entries, false, lanes.frozen_loss);
    }
  }
  lanes.into(totals);
  totals.sliding_contacts = 0;  // counted per thread
  if (diagnostics) {
    for (int e = 0; e < entries; ++e) {
      totals.virial_trace += in.virial_trace[e];
      totals.spring_energy += in.spring_energy[e];
    }
  }
}

}  // namespace granrheo::engine::detail
