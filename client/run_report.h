// What `granrheo run` prints about a finished job: the parameters, one row per cycle and the
// job's summary, as an aligned text table for people, CSV rows for spreadsheets, or one JSON
// document for scripts. JSON and CSV carry full-precision numbers (shortest round-trip text),
// so two runs can be compared bit for bit; the text table rounds for reading.
#pragma once

#include <iosfwd>
#include <nlohmann/json.hpp>

#include "granrheo/contract/params.h"
#include "granrheo/engine/simulation.h"

namespace granrheo::client {

// The job as the service stores it (contract::to_job_params), every field under its API name,
// the protocol's at the top level beside mu, gamma0 and seed; enums as the CLI spells them.
nlohmann::json params_to_json(const contract::Params& params);

// The linear response's fields as `granrheo linear-response --format json` and a run's JSON
// report ("linear_response") write them.
nlohmann::json linear_response_to_json(const engine::LinearResponse& response);

// The whole job: params, build_version (common::version()), cycles[] (every CycleRow field,
// client/cycle_table.h; msd null before the reference cycle), the top-level
// storage_modulus, loss_modulus, loop_area, diffusion (null when the run is too short),
// reversible, dr_over_gamma0, early_stopped, cycles_saved, steps, wall_seconds,
// steps_per_second, particle_steps_per_second, dt_effective, trajectories[] ({particle, t[],
// x[], y[]}) and, with --linear-response, linear_response (linear_response_to_json plus
// storage_ratio = G' / G'_0).
nlohmann::json result_to_json(const contract::Params& params, const engine::JobResult& result);

// Per-cycle table and summary lines for a terminal.
void write_result_text(std::ostream& out, const contract::Params& params,
                       const engine::JobResult& result);
// One CSV row per cycle: the columns of the JSON cycle objects, then the job's provenance, as
// `granrheo cycles --format csv` writes them (client/cycle_table.h; sample empty).
void write_result_csv(std::ostream& out, const contract::Params& params,
                      const engine::JobResult& result);

}  // namespace granrheo::client
