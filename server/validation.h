// Range checks of everything a client submits, against the engine's limits.h (the server
// never links the engine, so it cannot call contract::validate()), and the canonical form of a
// job's parameters that identical-job sharing hashes.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "granrheo.pb.h"
#include "granrheo/contract/job_params.h"

namespace granrheo::server {

// Caps of the service itself, beyond the engine's per-job limits.
inline constexpr int kMaxSamples = 1000;
inline constexpr int kMaxGridValues = 1000;  // entries of one axis list (mu, gamma0, omega, phi)
inline constexpr int64_t kMaxJobsPerSweep = 10'000;
inline constexpr size_t kMaxNameLength = 200;  // characters (UTF-8 code points)
// JobSummary.build_version, in characters: "0.1.0+gcb86743.dirty" is 20.
inline constexpr size_t kMaxBuildVersionLength = 100;
// A worker's slots (LeaseRequest.slots): the leases one worker id may hold at once.
inline constexpr int kMaxWorkerSlots = 1024;

// One refused field, spelt as in the API ("spec.gamma0[2]") with the allowed range.
using FieldError = contract::FieldError;

// Every problem of a submission, in field order (empty when acceptable). Unknown fields
// (a newer or foreign client's) are refused too, so nothing sent is silently ignored.
std::vector<FieldError> validate_submit(const v1::SubmitRequest& request);

// A worker's report: ids present and bounded, a body set, every number finite (a diverged
// job must report a JobFailure, never store NaN), no unknown fields.
std::vector<FieldError> validate_report(const v1::JobReport& report);

// An id of a request (`field` names it): common::id_problem's rule (1 to 128 characters of
// A-Z a-z 0-9 . _ : @ -), so that an id can go into a log line or an error as it is.
void check_id(const std::string& field, const std::string& id, std::vector<FieldError>* errors);
// A sweep reference (a sweep id, an id prefix or a sweep name): an id, or a text a name may be.
void check_sweep_reference(const std::string& field, const std::string& reference,
                           std::vector<FieldError>* errors);

// The message of an INVALID_ARGUMENT status: the first few errors, "; "-joined.
std::string describe(const std::vector<FieldError>& errors);

// The values of a sweep's omega (phi) axis: its list, or the canonical protocol's one value
// when it lists none. REQUIRES: the spec passed validation.
std::vector<double> sweep_omegas(const v1::SweepSpec& spec);
std::vector<double> sweep_phis(const v1::SweepSpec& spec);

// The seed of sample `sample` (0-based) of a sweep.
uint64_t sample_seed(const v1::SweepSpec& spec, int sample);

// The canonical parameters of the sweep's job at one grid point with one seed
// (contract::to_job_params). REQUIRES: contract::apply_protocol() reads the spec's protocol.
v1::JobParams sweep_job(const v1::SweepSpec& spec, double omega, double phi, double mu,
                        double gamma0, uint64_t seed);

// One job of a sweep: its grid point, its sample and its canonical parameters.
struct ExpandedJob {
  double omega, phi, mu, gamma0;
  int sample;
  v1::JobParams params;
};
// Every job of a sweep, in the order the server stores them: omega and phi outermost (a sweep
// that lists neither expands as it always did), then mu, gamma0, sample. REQUIRES: the spec
// passed validation.
std::vector<ExpandedJob> expand_sweep(const v1::SweepSpec& spec);

// SHA-256 (lower-case hex) of the deterministic serialisation of canonical JobParams: equal
// hashes mean identical jobs, computed once and shared across sweeps.
std::string canonical_hash(const v1::JobParams& params);

}  // namespace granrheo::server
