// The per-cycle observables that are functions of the state at a cycle's end or of the cycles
// so far (SPEC.md "Observables"), apart from the run loop so that tests can feed them
// scripted paths and MSD series.
#pragma once

#include <optional>
#include <vector>

#include "dynamics.h"
#include "granrheo/engine/simulation.h"

namespace granrheo::engine::detail {

// SPEC.md: D = (MSD(n_F) - MSD(n_I)) / (4 (n_F - n_I)) with n_I = 10, n_F = 100.
inline constexpr int kDiffusionFirstCycle = 10;
inline constexpr int kDiffusionLastCycle = 100;

struct CycleDisplacements {
  double loop_area = 0.0;  // sum_i |A_i| / N, in d0^2
  double dr = 0.0;         // sum_i |r_i(end) - r_i(start)| / N
  double dr_robust = 0.0;  // median_i |dr_i - m|, m the componentwise median of the dr_i
};

// The median of the values (the mean of the two middle ones for an even count).
// REQUIRES: values not empty.
double median(std::vector<double> values);

// At a cycle's end, from each particle's displacement since its cycle start and its closed
// loop area (Dynamics::loop_displacement_x, _y, closed_loop_area; the cycle start is
// Dynamics::start_loop_areas()). At t = nT gamma = 0, so the sheared coordinates
// are the lab ones and dr is the lab displacement.
CycleDisplacements cycle_displacements(const Dynamics& dynamics);

// D from the MSDs of cycles n0 + n_I and n0 + n_F (cycles[c - 1] is cycle c, n0 the MSD's
// reference cycle); none while the run is shorter than n0 + n_F cycles.
std::optional<double> diffusion_coefficient(const std::vector<CycleObservables>& cycles,
                                            int msd_reference_cycle);

}  // namespace granrheo::engine::detail
