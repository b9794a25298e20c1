// SPEC.md's phase of a job, as a function of the two numbers that decide it, so that the
// engine (JobResult), the server (the results table, which never links the engine) and the
// CLI classify a job with the same thresholds. Header-only on purpose.
#pragma once

#include <optional>

namespace granrheo::contract {

// SPEC.md "Reversible phase": dr/gamma0 in the last cycle < 0.01 d0 and D < 1e-5 (d0^2 per
// cycle, from MSD(n_I = 10) to MSD(n_F = 100) past the reference cycle).
inline constexpr double kReversibleDrOverGamma0 = 0.01;
inline constexpr double kReversibleDiffusion = 1e-5;

// kUnknown: the run is too short for D (fewer than n0 + 100 cycles), so it cannot tell a
// periodic state from a slow rearrangement, whatever dr says: a start-up transient has a large
// dr too. A table says "unknown" then, never "irreversible".
enum class Verdict { kReversible, kIrreversible, kUnknown };

inline Verdict classify_phase(double dr_over_gamma0, std::optional<double> diffusion) {
  if (!diffusion) return Verdict::kUnknown;
  return dr_over_gamma0 < kReversibleDrOverGamma0 && *diffusion < kReversibleDiffusion
             ? Verdict::kReversible
             : Verdict::kIrreversible;
}

inline const char* to_string(Verdict verdict) {
  switch (verdict) {
    case Verdict::kReversible:
      return "reversible";
    case Verdict::kIrreversible:
      return "irreversible";
    case Verdict::kUnknown:
      break;
  }
  return "unknown";
}

}  // namespace granrheo::contract
