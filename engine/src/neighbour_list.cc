// Dynamics' half Verlet list (dynamics.h "Neighbours"): the rebuild test, the rebuild from a
// cell list in (s, y) with the re-sort of the particles by cell, the contact histories carried
// across rebuilds through the old list, and access to one pair's history.
#include <algorithm>
#include <cmath>
#include <string>

#include "dynamics.h"
#include "dynamics_loops.h"
#include "granrheo/engine/errors.h"

namespace granrheo::engine::detail {
namespace {

// The largest image shift an entry stores (int16_t box lengths). Coordinates are unwrapped,
// but a pair this far apart means particles have crossed the box 32767 times: a blow-up.
constexpr int kMaxImage = 32767;

// The largest squared real-space displacement since the list was built. A maximum does not
// depend on the order it is taken in, so the AVX2 clone gives exactly the baseline's value.
GRANRHEO_AVX2_CLONES double largest_displacement2_of(int n, double gamma,
                                                     const double* __restrict s,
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

// The entry of the pair of slots a and b in a half list (`starts`, `partners`: the lower slot's
// row names the higher), or -1 when the list does not hold the pair.
int listed_entry(const std::vector<int>& starts, const std::vector<int>& partners, int a, int b) {
  const int low = std::min(a, b);
  const int high = std::max(a, b);
  for (int e = starts[low]; e < starts[low + 1]; ++e) {
    if (partners[e] == high) return e;
  }
  return -1;
}

}  // namespace

double Dynamics::largest_displacement2(double gamma, int begin, int end) const {
  return largest_displacement2_of(end - begin, gamma, s.data() + begin, y.data() + begin,
                                  s_at_build_.data() + begin, y_at_build_.data() + begin);
}

bool Dynamics::rebuild_due(double gamma, double largest2) const {
  const double largest = std::sqrt(largest2);
  return 2.0 * largest + std::fabs(gamma - gamma_at_build_) * (max_diameter_ + 2.0 * largest) >=
         skin;
}

bool Dynamics::needs_rebuild(double gamma) const {
  if (force_rebuild_) return true;
  return rebuild_due(gamma, largest_displacement2(gamma, 0, size()));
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
        &inverse_inertia, &mass, &inertia, &fx, &fy, &torque, &loop_s0_, &loop_y0_, &loop_area_}) {
    permute(*values);
  }
  scratch_int_.resize(n);
  for (int k = 0; k < n; ++k) scratch_int_[k] = id[order[k]];
  id.swap(scratch_int_);
  for (int k = 0; k < n; ++k) slot_of_id_[id[k]] = k;
}

void Dynamics::rebuild(double gamma) {
  const int n = size();
  const double length = box_length_;
  // The old list, for the histories (found again through the old slots, so they survive the
  // re-sorting and the new list layout).
  const bool carry = coefficients_.frictional() && !list_start_.empty();
  old_list_start_.swap(list_start_);
  old_partner_.swap(partner_);
  old_history_.swap(history_);

  // Cells in (s, y): wide enough in s for the tilt of the real-space cutoff circle.
  const double cutoff = max_diameter_ + skin;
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

  // The list: for each i, partners j > i in the (deduplicated) 3 x 3 stencil of cells. The
  // slots are in cell order, so each cell's stencil is formed once, for all its particles,
  // and a stencil cell's slots are scanned only from i + 1 on. The wrapped coordinates are
  // formed once a particle.
  wrapped_s_.resize(n);
  wrapped_y_.resize(n);
  for (int i = 0; i < n; ++i) {
    wrapped_s_[i] = wrap(s[i], length);
    wrapped_y_[i] = wrap(y[i], length);
  }
  list_start_.assign(n + 1, 0);
  partner_.clear();
  image_s_.clear();
  image_y_.clear();
  int stencil[9];
  for (int cell = 0; cell < cell_count; ++cell) {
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
    for (int i = cell_start_[cell]; i < cell_start_[cell + 1]; ++i) {
      candidates_.clear();
      const double si = wrapped_s_[i];
      const double yi = wrapped_y_[i];
      for (int k = 0; k < stencil_size; ++k) {
        for (int j = std::max(cell_start_[stencil[k]], i + 1); j < cell_start_[stencil[k] + 1];
             ++j) {
          const double dy = nearest_image(yi - wrapped_y_[j], length);
          const double ds = nearest_image(si - wrapped_s_[j], length);
          const double dx = ds + gamma * dy;
          const double reach = 0.5 * (diameter[i] + diameter[j]) + skin;
          if (dx * dx + dy * dy >= reach * reach) continue;
          const double image_s = std::round((s[i] - s[j] - ds) / length);
          const double image_y = std::round((y[i] - y[j] - dy) / length);
          if (!(std::fabs(image_s) <= kMaxImage && std::fabs(image_y) <= kMaxImage)) {
            throw EngineError(ErrorCode::kDiverged,
                              "particles " + std::to_string(id[i]) + " and " +
                                  std::to_string(id[j]) + " are more than " +
                                  std::to_string(kMaxImage) +
                                  " box lengths apart in unwrapped coordinates: the run diverged");
          }
          candidates_.push_back(
              {j, {static_cast<int16_t>(image_s), static_cast<int16_t>(image_y)}});
        }
      }
      std::sort(candidates_.begin(), candidates_.end(),
                [](const auto& a, const auto& b) { return a.first < b.first; });
      for (const auto& candidate : candidates_) {
        partner_.push_back(candidate.first);
        image_s_.push_back(candidate.second.first);
        image_y_.push_back(candidate.second.second);
      }
      list_start_[i + 1] = static_cast<int>(partner_.size());
    }
  }

  // Each new entry's u_t from the old list: slot k was slot order_[k], and the pair's old entry
  // is in the row of its lower old slot.
  history_.assign(partner_.size(), 0.0);
  if (carry) {
    for (int i = 0; i < n; ++i) {
      for (int e = list_start_[i]; e < list_start_[i + 1]; ++e) {
        const int old = listed_entry(old_list_start_, old_partner_, order_[i], order_[partner_[e]]);
        if (old >= 0) history_[e] = old_history_[old];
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
  if (list_start_.empty()) return 0.0;
  const int e = listed_entry(list_start_, partner_, slot(id_a), slot(id_b));
  return e >= 0 ? history_[e] : 0.0;
}

bool Dynamics::set_tangential_displacement(int id_a, int id_b, double value) {
  if (list_start_.empty()) return false;
  const int e = listed_entry(list_start_, partner_, slot(id_a), slot(id_b));
  if (e >= 0) history_[e] = value;
  return e >= 0;
}

void Dynamics::set_owners() {
  owner_.resize(partner_.size());
  const int n = size();
  for (int i = 0; i < n; ++i) {
    for (int e = list_start_[i]; e < list_start_[i + 1]; ++e) owner_[e] = i;
  }
  // The entries by partner (a counting sort, stable: each partner's in entry order).
  partner_start_.assign(n + 1, 0);
  for (int j : partner_) partner_start_[j + 1] += 1;
  for (int p = 0; p < n; ++p) partner_start_[p + 1] += partner_start_[p];
  partner_order_.resize(partner_.size());
  scratch_int_.assign(partner_start_.begin(), partner_start_.end() - 1);
  for (int e = 0; e < static_cast<int>(partner_.size()); ++e) {
    partner_order_[e] = scratch_int_[partner_[e]]++;
  }
}

}  // namespace granrheo::engine::detail
