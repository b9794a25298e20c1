// Where a local command's packing comes from, shared by `granrheo run` and `granrheo
// linear-response`: a LAMMPS data file (--packing), or the engine's preparation from the
// job's parameters with progress bars on stderr; and the engine's failures as exit codes.
#pragma once

#include <string>

#include "client/commands.h"
#include "granrheo/contract/params.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"

namespace CLI {
class App;
}

namespace granrheo::client {

// The engine's failures as exit codes: input problems are the user's to fix (2), the rest is
// a failed job (5).
CommandError command_error(const std::string& context, const engine::EngineError& error);

// Area of the disks over L^2.
double packing_fraction(const engine::Packing& packing);

// Reads the LAMMPS data file at `path`; the file fixes N and phi, so --N or --phi given on
// `command` that disagree with it are refused (kExitUsage). Sets params' n_particles and phi.
engine::Packing read_packing(const std::string& path, const CLI::App& command,
                             contract::Params* params);

// The engine's preparation of `params` (SPEC.md "Preparation"), with progress bars on stderr
// when `show_progress`. Throws CommandError.
engine::Packing prepare(const contract::Params& params, bool show_progress);

}  // namespace granrheo::client
