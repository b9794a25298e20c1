#include "granrheo/contract/job_params.h"

#include <google/protobuf/unknown_field_set.h>

#include <stdexcept>

namespace granrheo::contract {
namespace {

// x + 0.0 turns -0.0 into +0.0 and leaves every other value alone.
double normal(double value) { return value + 0.0; }

}  // namespace

void find_unknown_fields(const google::protobuf::Message& message, const std::string& prefix,
                         const std::string& top, std::vector<FieldError>* errors) {
  const google::protobuf::Reflection* reflection = message.GetReflection();
  const google::protobuf::UnknownFieldSet& unknown = reflection->GetUnknownFields(message);
  for (int i = 0; i < unknown.field_count(); ++i) {
    errors->push_back({prefix.empty() ? top : prefix,
                       "unknown field number " + std::to_string(unknown.field(i).number()) +
                           " (not in this build's granrheo.proto: run the same granrheo build "
                           "in the client, the server and the workers)"});
  }
  std::vector<const google::protobuf::FieldDescriptor*> fields;
  reflection->ListFields(message, &fields);
  for (const auto* field : fields) {
    if (field->cpp_type() != google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE) continue;
    const std::string name = prefix.empty() ? field->name() : prefix + "." + field->name();
    if (field->is_repeated()) {
      for (int j = 0; j < reflection->FieldSize(message, field); ++j) {
        find_unknown_fields(reflection->GetRepeatedMessage(message, field, j),
                            name + "[" + std::to_string(j) + "]", top, errors);
      }
    } else {
      find_unknown_fields(reflection->GetMessage(message, field), name, top, errors);
    }
  }
}

v1::ContactLaw to_proto(ContactLaw law) {
  return law == ContactLaw::kLammps ? v1::CONTACT_LAW_LAMMPS : v1::CONTACT_LAW_PAPER;
}

v1::Equations to_proto(Equations equations) {
  return equations == Equations::kNewton ? v1::EQUATIONS_NEWTON : v1::EQUATIONS_SLLOD;
}

std::string to_string(v1::ContactLaw law) {
  switch (law) {
    case v1::CONTACT_LAW_PAPER:
      return to_string(ContactLaw::kPaper);
    case v1::CONTACT_LAW_LAMMPS:
      return to_string(ContactLaw::kLammps);
    default:
      return std::to_string(law);
  }
}

std::string to_string(v1::Equations equations) {
  switch (equations) {
    case v1::EQUATIONS_SLLOD:
      return to_string(Equations::kSllod);
    case v1::EQUATIONS_NEWTON:
      return to_string(Equations::kNewton);
    default:
      return std::to_string(equations);
  }
}

std::vector<FieldError> apply_protocol(const v1::Protocol& protocol, Params* params) {
  std::vector<FieldError> errors;
  if (protocol.has_n_particles()) params->n_particles = protocol.n_particles();
  if (protocol.has_phi()) params->phi = protocol.phi();
  if (protocol.has_omega()) params->omega = protocol.omega();
  if (protocol.has_dt()) params->dt = protocol.dt();
  if (protocol.has_cycles()) params->cycles = protocol.cycles();
  if (protocol.has_kn()) params->kn = protocol.kn();
  if (protocol.has_kt()) params->kt = protocol.kt();
  if (protocol.has_eta_n()) params->eta_n = protocol.eta_n();
  if (protocol.has_eta_t()) params->eta_t = protocol.eta_t();
  if (protocol.has_contact_law()) {
    switch (protocol.contact_law()) {
      case v1::CONTACT_LAW_PAPER:
        params->contact_law = ContactLaw::kPaper;
        break;
      case v1::CONTACT_LAW_LAMMPS:
        params->contact_law = ContactLaw::kLammps;
        break;
      default:
        errors.push_back({"contact_law",
                          "must be CONTACT_LAW_PAPER (\"paper\") or CONTACT_LAW_LAMMPS "
                          "(\"lammps\"), got " +
                              std::to_string(protocol.contact_law())});
    }
  }
  if (protocol.has_equations()) {
    switch (protocol.equations()) {
      case v1::EQUATIONS_SLLOD:
        params->equations = Equations::kSllod;
        break;
      case v1::EQUATIONS_NEWTON:
        params->equations = Equations::kNewton;
        break;
      default:
        errors.push_back({"equations",
                          "must be EQUATIONS_SLLOD (\"sllod\") or EQUATIONS_NEWTON (\"newton\"), "
                          "got " +
                              std::to_string(protocol.equations())});
    }
  }
  if (protocol.has_preparation()) {
    const v1::Preparation& preparation = protocol.preparation();
    PreparationParams& target = params->preparation;
    if (preparation.has_phi_initial()) target.phi_initial = preparation.phi_initial();
    if (preparation.has_phi_step()) target.phi_step = preparation.phi_step();
    if (preparation.has_steps_per_compression()) {
      target.steps_per_compression = preparation.steps_per_compression();
    }
    if (preparation.has_relax_max_steps()) target.relax_max_steps = preparation.relax_max_steps();
    if (preparation.has_relax_temperature()) {
      target.relax_temperature = preparation.relax_temperature();
    }
  }
  if (protocol.has_msd_reference_cycle()) {
    params->msd_reference_cycle = protocol.msd_reference_cycle();
  }
  params->trajectory_particles.assign(protocol.trajectory_particles().begin(),
                                      protocol.trajectory_particles().end());
  if (protocol.has_trajectory_samples_per_cycle()) {
    params->trajectory_samples_per_cycle = protocol.trajectory_samples_per_cycle();
  }
  if (protocol.has_early_stop()) {
    const v1::EarlyStop& early_stop = protocol.early_stop();
    params->early_stop.enabled = early_stop.enabled();
    if (early_stop.has_dr_tolerance()) params->early_stop.dr_tolerance = early_stop.dr_tolerance();
    if (early_stop.has_modulus_tolerance()) {
      params->early_stop.modulus_tolerance = early_stop.modulus_tolerance();
    }
    if (early_stop.has_area_tolerance()) {
      params->early_stop.area_tolerance = early_stop.area_tolerance();
    }
    if (early_stop.has_consecutive_cycles()) {
      params->early_stop.consecutive_cycles = early_stop.consecutive_cycles();
    }
  }
  if (protocol.has_linear_response()) params->linear_response = protocol.linear_response();
  if (protocol.has_dissipation_channels()) {
    params->dissipation_channels = protocol.dissipation_channels();
  }
  return errors;
}

v1::Protocol to_protocol(const Params& params) {
  const Params defaults;
  v1::Protocol protocol;
  protocol.set_n_particles(params.n_particles);
  protocol.set_phi(normal(params.phi));
  protocol.set_omega(normal(params.omega));
  protocol.set_dt(normal(params.dt));
  protocol.set_cycles(params.cycles);
  protocol.set_kn(normal(params.kn));
  protocol.set_kt(normal(params.kt));
  protocol.set_eta_n(normal(params.eta_n));
  protocol.set_eta_t(normal(params.eta_t));
  protocol.set_contact_law(to_proto(params.contact_law));
  protocol.set_equations(to_proto(params.equations));
  v1::Preparation& preparation = *protocol.mutable_preparation();
  preparation.set_phi_initial(normal(params.preparation.phi_initial));
  preparation.set_phi_step(normal(params.preparation.phi_step));
  preparation.set_steps_per_compression(params.preparation.steps_per_compression);
  preparation.set_relax_max_steps(params.preparation.relax_max_steps);
  preparation.set_relax_temperature(normal(params.preparation.relax_temperature));
  protocol.set_msd_reference_cycle(params.msd_reference_cycle);
  for (int particle : params.trajectory_particles) protocol.add_trajectory_particles(particle);
  protocol.set_trajectory_samples_per_cycle(params.trajectory_particles.empty()
                                                ? defaults.trajectory_samples_per_cycle
                                                : params.trajectory_samples_per_cycle);
  // An early stop that is off reads none of its tolerances.
  const EarlyStop& stop = params.early_stop.enabled ? params.early_stop : defaults.early_stop;
  v1::EarlyStop& early_stop = *protocol.mutable_early_stop();
  early_stop.set_enabled(params.early_stop.enabled);
  early_stop.set_dr_tolerance(normal(stop.dr_tolerance));
  early_stop.set_modulus_tolerance(normal(stop.modulus_tolerance));
  early_stop.set_area_tolerance(normal(stop.area_tolerance));
  early_stop.set_consecutive_cycles(stop.consecutive_cycles);
  protocol.set_linear_response(params.linear_response);
  // Unset when off: the jobs stored before the field existed booked the channels, and their
  // other observables are those of the same job without them, so they stay shared.
  if (params.dissipation_channels) protocol.set_dissipation_channels(true);
  return protocol;
}

v1::Protocol canonical_protocol(const v1::Protocol& protocol) {
  Params params;
  apply_protocol(protocol, &params);
  return to_protocol(params);
}

v1::JobParams to_job_params(const Params& params) {
  v1::JobParams job;
  *job.mutable_protocol() = to_protocol(params);
  job.set_mu(normal(params.mu));
  job.set_gamma0(normal(params.gamma0));
  job.set_seed(params.seed);
  return job;
}

Params to_params(const v1::JobParams& job) {
  Params params;
  const std::vector<FieldError> errors = apply_protocol(job.protocol(), &params);
  if (!errors.empty()) throw std::invalid_argument(errors.front().to_string());
  params.mu = job.mu();
  params.gamma0 = job.gamma0();
  params.seed = job.seed();
  return params;
}

std::vector<FieldError> validate_job(const v1::JobParams& job) {
  std::vector<FieldError> errors;
  find_unknown_fields(job, "", "job", &errors);
  Params params;
  for (FieldError& error : apply_protocol(job.protocol(), &params)) {
    errors.push_back(std::move(error));
  }
  if (!errors.empty()) return errors;
  params.mu = job.mu();
  params.gamma0 = job.gamma0();
  params.seed = job.seed();
  return validate_prepared(params);
}

}  // namespace granrheo::contract
