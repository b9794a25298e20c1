// The threaded step's force bookkeeping (Dynamics::set_threads > 1, dynamics.h): the row split
// and its shared particles (EntryBuffers), the adding of their stored sides, and the
// reduction of the totals' operands, each in the serial loop's order so that the sums are the
// serial step's bits.
#include <algorithm>

#include "dynamics.h"
#include "dynamics_loops.h"
#include "force_loop.h"

namespace granrheo::engine::detail {

void Dynamics::prepare_threaded_evaluation() {
  const int n = size();
  const int parts = parts_count();
  const int entries = static_cast<int>(partner_.size());
  size_sums();
  // The buffers, pointed at every step (a copy of the Dynamics has its own storage): the
  // partner sides and the totals' operands per entry, the row sums per slot.
  using Slot = double* __restrict*;
  Slot const per_entry[] = {&buffers_.partner.fx,
                            &buffers_.partner.fy,
                            &buffers_.partner.torque,
                            &buffers_.partner.damp_nx,
                            &buffers_.partner.damp_ny,
                            &buffers_.partner.damp_tx,
                            &buffers_.partner.damp_ty,
                            &buffers_.partner.damp_tw,
                            &buffers_.virial_xy,
                            &buffers_.normal_affine,
                            &buffers_.tangential_affine,
                            &buffers_.sliding_half_step_loss,
                            &buffers_.sliding_spring_change,
                            &buffers_.frozen_loss,
                            &buffers_.virial_trace,
                            &buffers_.spring_energy};
  Slot const per_slot[] = {&buffers_.rows.fx,      &buffers_.rows.fy,      &buffers_.rows.torque,
                           &buffers_.rows.damp_nx, &buffers_.rows.damp_ny, &buffers_.rows.damp_tx,
                           &buffers_.rows.damp_ty, &buffers_.rows.damp_tw};
  constexpr size_t kEntryCount = sizeof per_entry / sizeof per_entry[0];
  constexpr size_t kSlotCount = sizeof per_slot / sizeof per_slot[0];
  static_assert((kEntryCount + kSlotCount) * sizeof(double*) == sizeof(EntryBuffers),
                "every buffer listed");
  const bool derived = static_cast<int>(owner_.size()) == entries &&
                       static_cast<int>(partner_start_.size()) == n + 1;
  const bool same = derived && prepared_build_ == builds_ &&
                    static_cast<int>(row_split_.size()) == parts + 1 &&
                    entry_storage_.size() == kEntryCount + kSlotCount;
  entry_storage_.resize(kEntryCount + kSlotCount);
  for (size_t k = 0; k < kEntryCount + kSlotCount; ++k) {
    std::vector<double>& storage = entry_storage_[k];
    if (k < kEntryCount) {
      storage.resize(entries);
      *per_entry[k] = storage.data();
    } else {
      // A shared particle's row sums start from -0.0 (x + -0.0 is x for every x, so a row
      // without entries adds nothing); add_shared_sides sets them back after use.
      if (!same) storage.assign(n, -0.0);
      *per_slot[k - kEntryCount] = storage.data();
    }
  }
  if (same) return;  // the same list as the last step's: the same split
  if (!derived) set_owners();
  prepared_build_ = builds_;
  // Rows split so that each part has about as many entries plus particles (the kicks).
  row_split_.assign(parts + 1, n);
  row_split_[0] = 0;
  const int64_t total = static_cast<int64_t>(entries) + n;
  int row = 0;
  for (int k = 1; k < parts; ++k) {
    const int64_t target = total * k / parts;
    while (row < n && static_cast<int64_t>(list_start_[row]) + row < target) ++row;
    row_split_[k] = row;
  }
  // Each particle's first part: the lowest whose rows add into it (its own row's part,
  // or an earlier one with an entry naming it).
  std::vector<int>& first = scratch_int_;
  first.resize(n);
  for (int k = 0; k < parts; ++k) {
    for (int p = row_split_[k]; p < row_split_[k + 1]; ++p) first[p] = k;
  }
  for (int k = 0; k < parts; ++k) {
    for (int e = list_start_[row_split_[k]]; e < list_start_[row_split_[k + 1]]; ++e) {
      first[partner_[e]] = std::min(first[partner_[e]], k);
    }
  }
  // The entries from a later part than their partner's first store; a shared particle's
  // places from its first stored one on are added by add_shared_sides (a particle's places
  // are in entry order, so those of its first part come first).
  shared_place_.assign(entries, -1);
  shared_first_place_.assign(n, -1);
  for (int k = 0; k < parts; ++k) {
    for (int p = row_split_[k]; p < row_split_[k + 1]; ++p) {
      if (first[p] < k) shared_first_place_[p] = partner_start_[p + 1];
    }
  }
  for (int k = 0; k < parts; ++k) {
    for (int e = list_start_[row_split_[k]]; e < list_start_[row_split_[k + 1]]; ++e) {
      const int j = partner_[e];
      if (first[j] == k) continue;
      shared_place_[e] = partner_order_[e];
      shared_first_place_[j] = std::min(shared_first_place_[j], partner_order_[e]);
    }
  }
  shared_start_.assign(parts + 1, 0);
  shared_slots_.clear();
  for (int k = 0; k < parts; ++k) {
    for (int p = row_split_[k]; p < row_split_[k + 1]; ++p) {
      if (shared_first_place_[p] >= 0) shared_slots_.push_back(p);
    }
    shared_start_[k + 1] = static_cast<int>(shared_slots_.size());
  }
}

// A shared particle's sums are what the serial loop adds, in its order: from +0, the partner
// sides of the entries naming it (all in rows before its own, in entry order), then its own
// row sum. Its first part added the first of these directly; this adds the stored rest and
// the row sum with the serial loop's own operations (RowSums::scatter, RowSums::add_into).
template <bool kFrictional, bool kChannels>
void Dynamics::add_shared_sides_of(int part) {
  using Sums = RowSums<kFrictional, false, kChannels>;
  const SideArrays to = loop_arrays().sums;
  for (int k = shared_start_[part]; k < shared_start_[part + 1]; ++k) {
    const int p = shared_slots_[k];
    for (int q = shared_first_place_[p]; q < partner_start_[p + 1]; ++q) {
      Sums::scatter(Sums::stored(buffers_.partner, q), to, p);
    }
    Sums::take(buffers_.rows, p).add_into(to, p);
  }
}

void Dynamics::add_shared_sides(int part) {
  const bool frictional = coefficients_.frictional();
  if (book_dissipation) {
    frictional ? add_shared_sides_of<true, true>(part) : add_shared_sides_of<false, true>(part);
  } else {
    frictional ? add_shared_sides_of<true, false>(part) : add_shared_sides_of<false, false>(part);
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
  // (Two chains of dependent adds at a time where there are two: add_lanes_pair.)
  if (!channels) {
    add_lanes(in.virial_xy, entries, false, lanes.virial_xy);
  } else {
    add_lanes_pair(in.virial_xy, false, lanes.virial_xy, in.normal_affine, false,
                   lanes.normal_affine, entries);
    if (frictional) {
      add_lanes_pair(in.sliding_half_step_loss, false, lanes.sliding_half_step_loss,
                     in.tangential_affine, true, lanes.tangential_affine, entries);
      add_lanes_pair(in.sliding_spring_change, false, lanes.sliding_spring_change, in.frozen_loss,
                     false, lanes.frozen_loss, entries);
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
