// Dynamics' divergence check (dynamics.h).
#include <cmath>
#include <cstdio>

#include "dynamics.h"
#include "granrheo/engine/errors.h"

namespace granrheo::engine::detail {

void check_divergence(const Dynamics& dynamics, int64_t step, const char* context,
                      bool check_overlap) {
  // A runaway: mean kinetic energy above 1e4 kn d0^2 per particle (speeds of ~100 d0/t0, a
  // particle crossing several diameters per step); a sheared packing stays far below.
  constexpr double kMaxKineticEnergyPerParticle = 1e4;
  constexpr double kMaxOverlapRatio = 0.5;
  const double kinetic = dynamics.kinetic_energy();
  char buffer[160];
  if (!std::isfinite(kinetic) || kinetic > kMaxKineticEnergyPerParticle * dynamics.size()) {
    std::snprintf(buffer, sizeof buffer, "%s: blew up at step %lld (kinetic energy %.3g)", context,
                  static_cast<long long>(step), kinetic);
    throw EngineError(ErrorCode::kDiverged, buffer);
  }
  const double overlap = dynamics.totals().max_overlap_ratio;
  if (check_overlap && dynamics.totals().has_diagnostics && !(overlap <= kMaxOverlapRatio)) {
    std::snprintf(buffer, sizeof buffer,
                  "%s: blew up at step %lld (overlap %.3g of a contact distance)", context,
                  static_cast<long long>(step), overlap);
    throw EngineError(ErrorCode::kDiverged, buffer);
  }
}

}  // namespace granrheo::engine::detail
