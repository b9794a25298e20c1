// Translation between the API's messages (proto/granrheo.proto) and the engine's types, in one
// place so that the worker and the CLI's local range checks read a job the same way.
//
// A JobParams leased from the server has every default filled in already; fields left unset
// here keep the engine's own defaults (params.h), which are the same numbers.
#pragma once

#include <string>

#include "granrheo.pb.h"
#include "granrheo/engine/params.h"
#include "granrheo/engine/simulation.h"

namespace granrheo::worker {

// Copies every set field of `protocol` onto `params`. Throws std::invalid_argument naming the
// field when contact_law is neither "paper" nor "lammps", or equations neither "sllod" nor
// "newton".
void apply_protocol(const v1::Protocol& protocol, engine::Params* params);

// Every protocol field of `params` (all but mu, gamma0 and seed), set explicitly, except
// `equations`, which is set only when it is not SLLOD (the canonical form): the inverse of
// apply_protocol.
v1::Protocol to_protocol(const engine::Params& params);

// The engine parameters of one leased job.
engine::Params to_engine_params(const v1::JobParams& job);

v1::CycleRow to_cycle_row(const engine::CycleObservables& cycle);
// The job's summary: everything of JobResult but its per-cycle rows (already streamed), and
// the build that computed it (common::version()).
v1::JobSummary to_job_summary(const engine::JobResult& result);

// The parameters a prepared packing depends on (SPEC.md "Preparation": N, phi, mu, seed, the
// contact law and the preparation protocol), as a byte string: two jobs with equal keys can
// share one packing whatever their gamma0, omega or cycles.
std::string packing_key(const engine::Params& params);

}  // namespace granrheo::worker
