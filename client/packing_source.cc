#include "client/packing_source.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <memory>
#include <numbers>

#include "client/progress_bar.h"
#include "client/table.h"

namespace granrheo::client {

using engine::EngineError;
using engine::ErrorCode;

CommandError command_error(const std::string& context, const EngineError& error) {
  const bool bad_input =
      error.code() == ErrorCode::kInvalidParams || error.code() == ErrorCode::kBadPacking;
  return CommandError(bad_input ? kExitUsage : kExitFailed,
                      context + " (" + engine::to_string(error.code()) + "): " + error.what());
}

double packing_fraction(const engine::Packing& packing) {
  double area = 0.0;
  for (double d : packing.diameter) area += std::numbers::pi * d * d / 4.0;
  return area / (packing.box_length * packing.box_length);
}

engine::Packing read_packing(const std::string& path, const CLI::App& command,
                             contract::Params* params) {
  std::ifstream in(path);
  if (!in) {
    throw CommandError(kExitUsage, "--packing: cannot open '" + path + "'");
  }
  engine::Packing packing;
  try {
    packing = engine::read_lammps_data(in);
  } catch (const EngineError& error) {
    throw command_error("--packing " + path, error);
  }
  // The file fixes N and phi; flags that say otherwise are a mistake worth reporting.
  if (command.count("--N") > 0 && params->n_particles != packing.size()) {
    throw CommandError(kExitUsage, "--N " + std::to_string(params->n_particles) +
                                       " does not match the " + std::to_string(packing.size()) +
                                       " particles in '" + path + "'");
  }
  const double phi = packing_fraction(packing);
  if (command.count("--phi") > 0 && std::abs(params->phi - phi) > 1e-6) {
    throw CommandError(kExitUsage, "--phi " + format_readable(params->phi, 6) +
                                       " does not match the packing fraction " +
                                       format_readable(phi, 6) + " of '" + path + "'");
  }
  params->n_particles = packing.size();
  params->phi = phi;
  return packing;
}

engine::Packing prepare(const contract::Params& params, bool show_progress) {
  const contract::PreparationParams& prep = params.preparation;
  const double compression_steps =
      std::ceil((params.phi - prep.phi_initial) / prep.phi_step) * prep.steps_per_compression;
  ProgressBar compress("compress", std::max(compression_steps, 1.0), "steps", show_progress);
  // Relaxation has no known length: its bar measures the decades T_K still has to fall to the
  // target, from the temperature where relaxation started.
  std::unique_ptr<ProgressBar> relax;
  double relax_start_temperature = 0.0;
  int64_t relax_start_step = 0;
  auto on_progress = [&](const engine::PreparationProgress& progress) {
    if (!progress.relaxing) {
      compress.update(static_cast<double>(progress.steps));
      return;
    }
    if (!relax) {
      compress.complete();
      relax_start_temperature = std::max(progress.kinetic_temperature, prep.relax_temperature);
      relax_start_step = progress.steps;
      relax = std::make_unique<ProgressBar>("relax", 1.0, "", show_progress);
    }
    const double decades = std::log10(relax_start_temperature / prep.relax_temperature);
    const double done =
        decades > 0.0 && progress.kinetic_temperature > 0.0
            ? std::log10(relax_start_temperature / progress.kinetic_temperature) / decades
            : 1.0;
    relax->update(done, "T_K " + format_readable(progress.kinetic_temperature, 3) + ", " +
                            std::to_string(progress.steps - relax_start_step) + " steps");
  };
  try {
    engine::Packing packing = engine::prepare_packing(params, on_progress);
    compress.complete();
    if (relax) relax->complete();
    return packing;
  } catch (const EngineError& error) {
    throw command_error("preparation failed", error);
  }
}

}  // namespace granrheo::client
