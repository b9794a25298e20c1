// SPEC.md "Preparation": random placement at phi_initial, affine compression by phi_step with
// steps_per_compression MD steps after each, relaxation at fixed box until T_K < threshold.
#include "preparation.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>

#include "dynamics.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"
#include "random.h"

namespace granrheo::engine {
namespace detail {

std::vector<double> bidisperse_diameters(int n_particles) {
  // Half large (d0), half small (d0/1.4); an odd count gets one more large disk.
  const int large = n_particles - n_particles / 2;
  std::vector<double> diameters(n_particles, contract::limits::kSmallDiameter);
  std::fill(diameters.begin(), diameters.begin() + large, 1.0);
  return diameters;
}

double box_length_for(const std::vector<double>& diameters, double phi) {
  double area = 0.0;
  for (double d : diameters) area += std::numbers::pi * d * d / 4.0;
  return std::sqrt(area / phi);
}

void throw_if_invalid(const contract::Params& params, bool prepared) {
  const std::vector<contract::FieldError> errors =
      prepared ? contract::validate_prepared(params) : contract::validate(params);
  if (errors.empty()) return;
  std::string message;
  for (const contract::FieldError& error : errors) {
    if (!message.empty()) message += "; ";
    message += error.to_string();
  }
  throw EngineError(ErrorCode::kInvalidParams, message);
}

void check_box_size(double box_length, double max_diameter, double max_abs_gamma, int n_particles) {
  const double needed = minimum_box_length(max_diameter, max_abs_gamma);
  if (box_length < needed) {
    char buffer[200];
    std::snprintf(buffer, sizeof buffer,
                  "n_particles = %d gives a box of %.3g d0, smaller than the %.3g d0 the "
                  "neighbour list needs at this gamma0: use more particles",
                  n_particles, box_length, needed);
    throw EngineError(ErrorCode::kInvalidParams, buffer);
  }
}

}  // namespace detail

Packing prepare_packing(const contract::Params& params,
                        const std::function<void(const PreparationProgress&)>& progress) {
  detail::throw_if_invalid(params, /*prepared=*/true);
  const contract::PreparationParams& protocol = params.preparation;
  const int n = params.n_particles;
  // validate_prepared() has checked that the box fits the neighbour list.
  const std::vector<double> diameters = detail::bidisperse_diameters(n);

  const double phi_start = std::min(protocol.phi_initial, params.phi);
  Packing initial;
  initial.box_length = detail::box_length_for(diameters, phi_start);
  std::mt19937_64 generator(params.seed);
  for (int i = 0; i < n; ++i) {
    initial.x.push_back(detail::uniform_unit(generator) * initial.box_length);
    initial.y.push_back(detail::uniform_unit(generator) * initial.box_length);
  }
  initial.vx.assign(n, 0.0);
  initial.vy.assign(n, 0.0);
  initial.spin.assign(n, 0.0);
  initial.diameter = diameters;

  detail::Dynamics dynamics(initial, detail::ContactCoefficients::from(params),
                            detail::kNeighbourSkin);
  const double dt = params.dt;
  dynamics.initialize(0.0, 0.0, dt);
  PreparationProgress report;
  int64_t steps = 0;
  auto advance = [&] {
    // No diagnostics: nothing reads them here (the overlap check is off).
    dynamics.step(dt, 0.0, 0.0, 0.0, /*diagnostics=*/false);
    ++steps;
    detail::check_divergence(dynamics, steps, "preparation: dt too large", false);
  };

  // Compression: phi_k = phi_start + k phi_step, the last step landing exactly on phi.
  double phi_now = phi_start;
  for (int64_t k = 1; phi_now < params.phi; ++k) {
    double phi_next = phi_start + static_cast<double>(k) * protocol.phi_step;
    if (phi_next > params.phi) phi_next = params.phi;
    dynamics.rescale(std::sqrt(phi_now / phi_next));
    phi_now = phi_next;
    for (int m = 0; m < protocol.steps_per_compression; ++m) advance();
    if (progress && k % 100 == 0) {
      report.phi = phi_now;
      report.kinetic_temperature = dynamics.kinetic_temperature();
      report.steps = steps;
      progress(report);
    }
  }
  // The box is rescaled in floating point; fix it to the exact length of phi.
  dynamics.rescale(detail::box_length_for(diameters, params.phi) / dynamics.box_length());

  report.relaxing = true;
  report.phi = params.phi;
  for (int64_t relax_steps = 0;; ++relax_steps) {
    if (dynamics.kinetic_temperature() < protocol.relax_temperature) break;
    if (relax_steps >= protocol.relax_max_steps) {
      char buffer[200];
      std::snprintf(buffer, sizeof buffer,
                    "relaxation did not reach T_K < %g within preparation.relax_max_steps = "
                    "%lld steps (reached T_K = %.3g)",
                    protocol.relax_temperature, static_cast<long long>(protocol.relax_max_steps),
                    dynamics.kinetic_temperature());
      throw EngineError(ErrorCode::kPreparationFailed, buffer);
    }
    advance();
    if (progress && relax_steps % 10000 == 0) {
      report.kinetic_temperature = dynamics.kinetic_temperature();
      report.steps = steps;
      progress(report);
    }
  }
  return dynamics.packing(0.0);
}

}  // namespace granrheo::engine
