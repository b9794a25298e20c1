// Helpers of the preparation that the simulation and the tests share.
#pragma once

#include <vector>

#include "granrheo/contract/params.h"

namespace granrheo::engine::detail {

// SPEC.md "System": the first N - N/2 disks have d0 = 1, the rest d0 / 1.4.
std::vector<double> bidisperse_diameters(int n_particles);
// L such that the disks' area over L^2 is phi.
double box_length_for(const std::vector<double>& diameters, double phi);
// Throws EngineError(kInvalidParams) with every field's message when validate() objects, or
// validate_prepared() for `prepared` (the engine makes the packing).
void throw_if_invalid(const contract::Params& params, bool prepared = false);
// Throws EngineError(kInvalidParams) when the box is too small for the neighbour list.
void check_box_size(double box_length, double max_diameter, double max_abs_gamma, int n_particles);

}  // namespace granrheo::engine::detail
