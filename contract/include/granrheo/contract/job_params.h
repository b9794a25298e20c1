// Translation between the API's job messages (proto/granrheo.proto) and Params, the canonical
// form of a job that identical-job sharing hashes, and the check of a job as a message: the
// server judges a submitted sweep with validate_job(), the function a worker's job goes
// through, so that nothing the server accepts is refused later.
#pragma once

#include <string>
#include <vector>

#include "granrheo.pb.h"
#include "granrheo/contract/params.h"

namespace granrheo::contract {

// The revision of JobParams that this build reads (LeaseRequest.job_params_revision): raised
// whenever a field is added to Protocol or JobParams, so that a worker of an older build, which
// would drop the new field and run its default, is refused a lease.
inline constexpr int kJobParamsRevision = 3;

v1::ContactLaw to_proto(ContactLaw law);
v1::Equations to_proto(Equations equations);
// The API's enum values as the CLI spells them ("paper", "newton"), or the number of a value
// this build does not know.
std::string to_string(v1::ContactLaw law);
std::string to_string(v1::Equations equations);

// Reads every set field of `protocol` onto `params`; unset fields keep the values `params` has.
// Returns the fields it could not read (an enum value this build does not know), named as in
// Params ("contact_law"); those keep their values.
std::vector<FieldError> apply_protocol(const v1::Protocol& protocol, Params* params);

// The canonical protocol of `params` (all but mu, gamma0 and the seed): every field set, -0.0
// written as 0.0, and the fields that cannot change the job's result written as their defaults
// (the early stop's tolerances when it is off, the trajectory sampling when no particle is
// traced), so that equal jobs serialise equally.
v1::Protocol to_protocol(const Params& params);

// The canonical form of a protocol as a client sent it: the defaults of Params filled in.
// REQUIRES: apply_protocol() reads it without errors.
v1::Protocol canonical_protocol(const v1::Protocol& protocol);

// The whole job message: to_protocol() with mu (-0.0 as 0.0), gamma0 and the seed.
v1::JobParams to_job_params(const Params& params);

// The Params of a job message. Throws std::invalid_argument with apply_protocol()'s errors.
Params to_params(const v1::JobParams& job);

// Every field of `message`, and of the messages inside it, that this build's granrheo.proto does
// not name (a newer or foreign build's, which would otherwise be dropped unread), each named
// under `prefix` ("spec.protocol", "report.finished.trajectories[2]"); one of `message` itself is
// named `top` when `prefix` is empty ("request", "job").
void find_unknown_fields(const google::protobuf::Message& message, const std::string& prefix,
                         const std::string& top, std::vector<FieldError>* errors);

// Every problem of a job message whose packing the engine prepares (every job of the service):
// fields this build does not know (a newer client's or server's), enum values out of range,
// then validate_prepared()'s verdict, each named as in Params ("gamma0",
// "preparation.phi_step"; "job" for an unknown field of the message itself).
std::vector<FieldError> validate_job(const v1::JobParams& job);

}  // namespace granrheo::contract
