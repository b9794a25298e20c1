// Allowed ranges of every job parameter, as constants and the closed forms of the bounds that
// combine several (dt, cost, box), which contract::validate() applies and the CLI's cost
// estimate reuses.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <numbers>
#include <string>
#include <vector>

namespace granrheo::contract::limits {

inline constexpr int kMinParticles = 2;
inline constexpr int kMaxParticles = 1'000'000;
// Threads one job's step may use (`--threads`, Dynamics::set_threads). Not a job parameter:
// results are bit-identical for every count, so it is not in the job's hash.
inline constexpr int kMaxThreads = 256;
// Empty when `threads` is allowed, else what is wrong with it ("must be in [1, 256], got 0").
inline std::string threads_problem(int threads) {
  if (threads >= 1 && threads <= kMaxThreads) return "";
  return "must be in [1, " + std::to_string(kMaxThreads) + "], got " + std::to_string(threads);
}
// phi in (0, 0.95): above ~0.95 bidisperse disks cannot be compressed without huge overlaps.
inline constexpr double kMinPhiExclusive = 0.0;
inline constexpr double kMaxPhiExclusive = 0.95;
inline constexpr double kMaxMu = 1e3;
// kMinGamma0 <= gamma0 <= 1 (SERVICE.md). Below kMinGamma0 the imposed displacement at the
// box's edge (gamma0 L, L ~ 30 d0 at N = 1000) is within 1e-6 of the positions' round-off, so
// the moduli would be round-off; at gamma0 ~ 1e-320 they overflow to infinity.
inline constexpr double kMinGamma0 = 1e-8;
inline constexpr double kMaxGamma0 = 1.0;
// 0 < omega <= 1: above that the "oscillatory shear" is faster than a contact's period.
inline constexpr double kMaxOmega = 1.0;
// dt in [kMinDt, max_dt(kn, eta_n, eta_t)]; tests may bypass this to exercise blow-up.
inline constexpr double kMinDt = 1e-5;
// The upper end depends on the contact coefficients, through the small disk of SPEC.md's
// 50:50 mixture (d = d0 / 1.4, m = d^2, I = m d^2 / 8), where the contact time is shortest:
// - damping: the tangential dashpots of a disk's z contacts damp its spin at the rate
//   2 z eta_t / d^2 (its normal dashpots damp its motion at about z eta_n / (2 m)); the
//   half-step explicit damping of the scheme turns that decay into a step-to-step oscillation
//   once rate x dt > 1, long before it goes unstable (rate x dt = 2, SPEC.md's dt ~ 0.17).
//   Measured on the accuracy study's packing (mu 0.5, gamma0 0.01, z = 4.4): G' within 0.7%
//   of the dt -> 0 value at dt = 0.0625 (rate x dt = 1.08) and 11-12% low at dt = 0.075
//   (1.30), 45-70% low at 0.1 (docs/accuracy.md). So rate x dt <= 1 with z = 4.4, the contact
//   number of the paper's packings at phi 0.87: dt <= 0.058 for the default coefficients.
// - springs: omega_pair dt <= 0.3 with omega_pair = sqrt(kn / m_eff), m_eff = m / 2 of two
//   small disks (about 10 steps per collision; velocity Verlet is stable to 2). dt <= 0.15 at
//   kn = 1, so it binds only for stiffer springs or undamped contacts.
inline constexpr double kSmallDiameter = 1.0 / 1.4;
inline constexpr double kSpinDampingContacts = 4.4;
inline constexpr double kMaxPairFrequencyTimesDt = 0.3;
// Above this no coefficients make dt acceptable (the bound of the formula at kn = 1 with no
// damping, SPEC.md's stability margin).
inline constexpr double kMaxDt = 0.15;
// Why a dt above max_dt is refused, in the words of both the engine's and the server's message.
inline constexpr const char* kMaxDtReason =
    "above it the dashpots over-damp a small disk in one step, or its springs take under 10 "
    "steps per collision: limits.h";
// Why the linear response (G'_0 from the stiffness matrix) needs contact_law "paper", in the
// words of the engine's, the worker's and the server's messages.
inline constexpr const char* kLinearResponseLawReason =
    "the linear response models the paper's contact law only (the LAMMPS variant's sticking "
    "stiffness is not modelled)";
// The largest dt allowed with these coefficients (kMaxDt when any of them is not a finite
// number >= 0: their own checks report that).
inline double max_dt(double kn, double eta_n, double eta_t) {
  if (!(std::isfinite(kn) && std::isfinite(eta_n) && std::isfinite(eta_t) && kn >= 0.0 &&
        eta_n >= 0.0 && eta_t >= 0.0)) {
    return kMaxDt;
  }
  const double mass = kSmallDiameter * kSmallDiameter;
  double bound = kMaxDt;
  if (kn > 0.0) {
    const double spring = kMaxPairFrequencyTimesDt / std::sqrt(kn / (0.5 * mass));
    if (spring < bound) bound = spring;
  }
  const double spin_rate = 2.0 * kSpinDampingContacts * eta_t / mass;
  const double translation_rate = kSpinDampingContacts * eta_n / (2.0 * mass);
  const double rate = spin_rate > translation_rate ? spin_rate : translation_rate;
  if (rate > 0.0 && 1.0 / rate < bound) bound = 1.0 / rate;
  return bound;
}
inline constexpr int kMaxCycles = 100'000;

// What a job costs, in the engine's own step counts (doubles, so that no bound overflows), and
// the bounds that keep every accepted job finite: the engine refuses what exceeds them before
// it runs, and the server at submit, with the same words.
//
// Steps of one cycle: the engine runs ceil(T / dt) steps of T / ceil(T / dt), T = 2 pi / omega.
inline double steps_per_cycle(double omega, double dt) {
  return std::ceil(2.0 * std::numbers::pi / omega / dt);
}
// 1e10 steps per cycle: omega >= 1.3e-8 at dt = 0.05.
inline constexpr double kMaxStepsPerCycle = 1e10;
// The smallest omega whose cycle fits kMaxStepsPerCycle steps of dt.
inline double min_omega(double dt) { return 2.0 * std::numbers::pi / dt / kMaxStepsPerCycle; }
// Compression steps of the preparation: one compression per phi_step from phi_initial up to
// phi, each followed by steps_per_compression steps (a compression with none still costs a
// rescale, counted as one).
inline double compression_steps(double phi_initial, double phi, double phi_step,
                                int steps_per_compression) {
  const double compressions = phi > phi_initial ? std::ceil((phi - phi_initial) / phi_step) : 0.0;
  return compressions * static_cast<double>(steps_per_compression > 1 ? steps_per_compression : 1);
}
// 1e9 compression steps (the default protocol takes 24 000): a phi_step of 1e-300 would
// compress for ever.
inline constexpr double kMaxCompressionSteps = 1e9;
// A job's particle-steps at most: N x (compression + relaxation budget + cycles x steps).
inline double job_particle_steps(int n_particles, double compression, double relax_max_steps,
                                 int cycles, double cycle_steps) {
  return static_cast<double>(n_particles) *
         (compression + relax_max_steps + static_cast<double>(cycles) * cycle_steps);
}
// 1e15 particle-steps: about 1.5 core-years at the engine's ~2e7 particle-steps/s.
inline constexpr double kMaxJobParticleSteps = 1e15;

// A parameter that makes a job cost more than the bounds above allow: its field (as the engine
// names it; the API prefixes "protocol.") and what it must be, with the numbers.
struct CostProblem {
  const char* field;
  std::string reason;  // "must be >= ... (...)"
};
// REQUIRES: each argument already passed its own range check (the caller skips this when one
// did not, so that a bad value is reported once, under its own bound).
inline std::vector<CostProblem> cost_problems(int n_particles, double omega, double dt, int cycles,
                                              double phi_initial, double phi, double phi_step,
                                              int steps_per_compression, double relax_max_steps) {
  std::vector<CostProblem> problems;
  char text[320];
  const double cycle_steps = steps_per_cycle(omega, dt);
  if (!(cycle_steps <= kMaxStepsPerCycle)) {
    std::snprintf(text, sizeof text,
                  "must be >= %.3g at dt = %g (omega = %g gives %.3g steps per cycle; at most "
                  "%.3g)",
                  min_omega(dt), dt, omega, cycle_steps, kMaxStepsPerCycle);
    problems.push_back({"omega", text});
  }
  const double compression = compression_steps(phi_initial, phi, phi_step, steps_per_compression);
  if (!(compression <= kMaxCompressionSteps)) {
    std::snprintf(text, sizeof text,
                  "must be >= %.3g with steps_per_compression = %d (phi_step = %g compresses "
                  "from %g to %g in %.3g steps; at most %.3g)",
                  (phi - phi_initial) * (steps_per_compression > 1 ? steps_per_compression : 1) /
                      kMaxCompressionSteps,
                  steps_per_compression, phi_step, phi_initial, phi, compression,
                  kMaxCompressionSteps);
    problems.push_back({"preparation.phi_step", text});
  }
  if (problems.empty()) {
    const double total =
        job_particle_steps(n_particles, compression, relax_max_steps, cycles, cycle_steps);
    if (!(total <= kMaxJobParticleSteps)) {
      std::snprintf(text, sizeof text,
                    "must be smaller: the job would take %.3g particle-steps (n_particles x "
                    "(compression + relax_max_steps + cycles x %.3g steps per cycle)); at most "
                    "%.3g: use fewer cycles or particles, a larger omega, or a smaller "
                    "relax_max_steps",
                    total, cycle_steps, kMaxJobParticleSteps);
      problems.push_back({"cycles", text});
    }
  }
  return problems;
}
// The box a job's particles fit: the neighbour list finds each pair through one image only,
// which is right while the box is at least 2 (d_max + skin)(1 + |gamma|max) wide
// (engine/src/dynamics.h). kNeighbourSkin is the preparation's skin, the larger of the two the
// engine uses.
inline constexpr double kNeighbourSkin = 0.3;
inline double minimum_box_length(double max_diameter, double max_abs_gamma) {
  return 2.0 * (max_diameter + kNeighbourSkin) * (1.0 + max_abs_gamma);
}
// The side of the box of SPEC.md's 50:50 mixture of n_particles disks (d0 and kSmallDiameter
// d0; an odd count has one more large disk) at packing fraction phi. The areas are summed disk
// by disk in the preparation's order, so that this is the box the engine prepares, to the bit.
inline double packing_box_length(int n_particles, double phi) {
  const int large = n_particles - n_particles / 2;
  double area = 0.0;
  for (int i = 0; i < n_particles; ++i) {
    const double d = i < large ? 1.0 : kSmallDiameter;
    area += std::numbers::pi * d * d / 4.0;
  }
  return std::sqrt(area / phi);
}
// Why n_particles disks at phi are too few for shear amplitude gamma0 ("must be >= M ..."), or
// "" when they are enough. REQUIRES: each argument passed its own range check.
inline std::string box_problem(int n_particles, double phi, double gamma0) {
  const double needed = minimum_box_length(1.0, std::fabs(gamma0));
  // The closed form of the disks' area differs from the disk-by-disk sum by round-off only, so
  // a box clear of the bound by far more than that needs no O(N) sum (a sweep checks every job).
  const int large = n_particles - n_particles / 2;
  const double area =
      std::numbers::pi / 4.0 * (large + (n_particles - large) * kSmallDiameter * kSmallDiameter);
  if (std::sqrt(area / phi) >= needed * (1.0 + 1e-9)) return "";
  if (packing_box_length(n_particles, phi) >= needed) return "";
  // The fewest disks that are enough: from the area estimate, then step to the exact bound.
  const double mean_area = std::numbers::pi / 8.0 * (1.0 + kSmallDiameter * kSmallDiameter);
  int fewest =
      std::max(n_particles + 1, static_cast<int>(std::ceil(needed * needed * phi / mean_area)) - 2);
  while (packing_box_length(fewest, phi) < needed) ++fewest;
  while (fewest - 1 > n_particles && packing_box_length(fewest - 1, phi) >= needed) --fewest;
  char text[320];
  std::snprintf(text, sizeof text,
                "must be >= %d at phi = %g, gamma0 = %g: the neighbour list needs a box at least "
                "2 (d0 + %g d0)(1 + gamma0) = %.3g d0 wide, and %d disks make one of %.3g d0; "
                "got %d",
                fewest, phi, gamma0, kNeighbourSkin, needed, n_particles,
                packing_box_length(n_particles, phi), n_particles);
  return text;
}

inline constexpr double kMaxStiffness = 1e6;
inline constexpr int kMaxStepsPerCompression = 1'000'000;
inline constexpr int64_t kMaxRelaxSteps = 10'000'000'000LL;
inline constexpr int kMaxTrajectorySamplesPerCycle = 100'000;
inline constexpr int kMaxTrajectoryParticles = 1000;
// Damping coefficients eta_n, eta_t in [0, kMaxDamping].
inline constexpr double kMaxDamping = 1e6;
// Preparation: phi grows by phi_step in (0, kMaxPhiStep] per compression, and relaxation
// ends below relax_temperature in (0, kMaxRelaxTemperature].
inline constexpr double kMaxPhiStep = 0.1;
inline constexpr double kMaxRelaxTemperature = 1.0;

}  // namespace granrheo::contract::limits
