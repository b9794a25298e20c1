// Allowed ranges of every job parameter, as constants with no code behind them, so that the
// engine, the CLI and the server (which never links the engine) refuse the same inputs with
// the same words. Header-only on purpose.
#pragma once

#include <cstdint>

namespace granrheo::engine::limits {

inline constexpr int kMinParticles = 2;
inline constexpr int kMaxParticles = 1'000'000;
// phi in (0, 0.95): above ~0.95 bidisperse disks cannot be compressed without huge overlaps.
inline constexpr double kMinPhiExclusive = 0.0;
inline constexpr double kMaxPhiExclusive = 0.95;
inline constexpr double kMaxMu = 1e3;
// 0 < gamma0 <= 1 (SERVICE.md).
inline constexpr double kMaxGamma0 = 1.0;
// 0 < omega <= 1: above that the "oscillatory shear" is faster than a contact's period.
inline constexpr double kMaxOmega = 1.0;
// dt in (0, 0.15]: the tangential dashpot of two small disks goes unstable near dt ~ 0.17
// (SPEC.md "Hard cases"); 0.15 keeps a margin. Tests may bypass this to exercise blow-up.
inline constexpr double kMaxDt = 0.15;
inline constexpr double kMinDt = 1e-5;
inline constexpr int kMaxCycles = 100'000;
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

}  // namespace granrheo::engine::limits
