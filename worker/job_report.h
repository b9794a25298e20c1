// What a job reports, in the API's messages (proto/granrheo.proto): the engine's per-cycle
// observables and its result, and the key of the packing a job can share. (The job's own
// parameters are translated by the contract library, granrheo/contract/job_params.h.)
#pragma once

#include <string>

#include "granrheo.pb.h"
#include "granrheo/contract/params.h"
#include "granrheo/engine/simulation.h"

namespace granrheo::worker {

v1::CycleRow to_cycle_row(const engine::CycleObservables& cycle);
// The job's summary: everything of JobResult but its per-cycle rows (already streamed), and
// the build that computed it (common::version()).
v1::JobSummary to_job_summary(const engine::JobResult& result);

// The parameters a prepared packing depends on (SPEC.md "Preparation": N, phi, mu, seed, the
// contact law and the preparation protocol), as a byte string: two jobs with equal keys can
// share one packing whatever their gamma0, omega or cycles.
std::string packing_key(const contract::Params& params);

}  // namespace granrheo::worker
