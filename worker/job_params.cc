#include "worker/job_params.h"

#include <cstring>
#include <stdexcept>

#include "common/version.h"

namespace granrheo::worker {

void apply_protocol(const v1::Protocol& protocol, engine::Params* params) {
  if (protocol.has_n_particles()) params->n_particles = protocol.n_particles();
  if (protocol.has_phi()) params->phi = protocol.phi();
  if (protocol.has_omega()) params->omega = protocol.omega();
  if (protocol.has_dt()) params->dt = protocol.dt();
  if (protocol.has_cycles()) params->cycles = protocol.cycles();
  if (protocol.has_kn()) params->kn = protocol.kn();
  if (protocol.has_kt()) params->kt = protocol.kt();
  if (protocol.has_eta_n()) params->eta_n = protocol.eta_n();
  if (protocol.has_eta_t()) params->eta_t = protocol.eta_t();
  if (protocol.has_contact_law() &&
      !engine::parse_contact_law(protocol.contact_law(), &params->contact_law)) {
    throw std::invalid_argument("contact_law: must be \"paper\" or \"lammps\", got \"" +
                                protocol.contact_law() + "\"");
  }
  if (protocol.has_equations() &&
      !engine::parse_equations(protocol.equations(), &params->equations)) {
    throw std::invalid_argument("equations: must be \"sllod\" or \"newton\", got \"" +
                                protocol.equations() + "\"");
  }
  if (protocol.has_preparation()) {
    const v1::Preparation& preparation = protocol.preparation();
    engine::PreparationParams& target = params->preparation;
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
}

v1::Protocol to_protocol(const engine::Params& params) {
  v1::Protocol protocol;
  protocol.set_n_particles(params.n_particles);
  protocol.set_phi(params.phi);
  protocol.set_omega(params.omega);
  protocol.set_dt(params.dt);
  protocol.set_cycles(params.cycles);
  protocol.set_kn(params.kn);
  protocol.set_kt(params.kt);
  protocol.set_eta_n(params.eta_n);
  protocol.set_eta_t(params.eta_t);
  protocol.set_contact_law(engine::to_string(params.contact_law));
  // Unset means SLLOD (see the proto): a default job keeps the hash it always had.
  if (params.equations != engine::Equations::kSllod) {
    protocol.set_equations(engine::to_string(params.equations));
  }
  v1::Preparation& preparation = *protocol.mutable_preparation();
  preparation.set_phi_initial(params.preparation.phi_initial);
  preparation.set_phi_step(params.preparation.phi_step);
  preparation.set_steps_per_compression(params.preparation.steps_per_compression);
  preparation.set_relax_max_steps(params.preparation.relax_max_steps);
  preparation.set_relax_temperature(params.preparation.relax_temperature);
  protocol.set_msd_reference_cycle(params.msd_reference_cycle);
  for (int particle : params.trajectory_particles) protocol.add_trajectory_particles(particle);
  protocol.set_trajectory_samples_per_cycle(params.trajectory_samples_per_cycle);
  v1::EarlyStop& early_stop = *protocol.mutable_early_stop();
  early_stop.set_enabled(params.early_stop.enabled);
  early_stop.set_dr_tolerance(params.early_stop.dr_tolerance);
  early_stop.set_modulus_tolerance(params.early_stop.modulus_tolerance);
  // Set only for an early stop that is on, as the canonical form has it (server/validation.cc).
  if (params.early_stop.enabled) early_stop.set_area_tolerance(params.early_stop.area_tolerance);
  early_stop.set_consecutive_cycles(params.early_stop.consecutive_cycles);
  // Unset when off, as the canonical form has it (server/validation.cc).
  if (params.linear_response) protocol.set_linear_response(true);
  return protocol;
}

engine::Params to_engine_params(const v1::JobParams& job) {
  engine::Params params;
  apply_protocol(job.protocol(), &params);
  params.mu = job.mu();
  params.gamma0 = job.gamma0();
  params.seed = job.seed();
  return params;
}

v1::CycleRow to_cycle_row(const engine::CycleObservables& cycle) {
  v1::CycleRow row;
  row.set_cycle(cycle.cycle);
  row.set_storage_modulus(cycle.storage_modulus);
  row.set_loss_modulus(cycle.loss_modulus);
  row.set_loop_area(cycle.loop_area);
  row.set_loop_area_raw(cycle.loop_area_raw);
  row.set_dr(cycle.dr);
  row.set_dr_robust(cycle.dr_robust);
  if (cycle.msd) row.set_msd(*cycle.msd);
  row.set_work(cycle.work);
  row.set_dissipation(cycle.dissipation);
  row.set_dissipation_normal(cycle.dissipation_normal);
  row.set_dissipation_tangential(cycle.dissipation_tangential);
  row.set_dissipation_sliding(cycle.dissipation_sliding);
  row.set_dissipation_frozen(cycle.dissipation_frozen);
  row.set_stored_energy_change(cycle.stored_energy_change);
  row.set_contacts(cycle.contacts);
  row.set_sliding_fraction(cycle.sliding_fraction);
  row.set_pressure(cycle.pressure);
  row.set_kinetic_temperature(cycle.kinetic_temperature);
  row.set_steps(cycle.steps);
  row.set_wall_seconds(cycle.wall_seconds);
  return row;
}

v1::JobSummary to_job_summary(const engine::JobResult& result) {
  v1::JobSummary summary;
  summary.set_storage_modulus(result.storage_modulus);
  summary.set_loss_modulus(result.loss_modulus);
  summary.set_loop_area(result.loop_area);
  if (result.diffusion) summary.set_diffusion(*result.diffusion);
  summary.set_dr_over_gamma0(result.dr_over_gamma0);
  summary.set_reversible(result.reversible);
  summary.set_early_stopped(result.early_stopped);
  summary.set_cycles_saved(result.cycles_saved);
  summary.set_steps(result.steps);
  summary.set_wall_seconds(result.wall_seconds);
  summary.set_steps_per_second(result.steps_per_second);
  summary.set_dt_effective(result.dt_effective);
  summary.set_build_version(common::version());
  for (const engine::Trajectory& trajectory : result.trajectories) {
    v1::Trajectory* out = summary.add_trajectories();
    out->set_particle(trajectory.particle);
    for (const engine::TrajectorySample& sample : trajectory.samples) {
      v1::TrajectorySample* point = out->add_samples();
      point->set_t(sample.t);
      point->set_x(sample.x);
      point->set_y(sample.y);
    }
  }
  if (result.linear_response) {
    const engine::LinearResponse& response = *result.linear_response;
    v1::LinearResponseSummary& out = *summary.mutable_linear_response();
    out.set_storage_modulus(response.storage_modulus);
    out.set_affine_modulus(response.affine_modulus);
    out.set_nonaffine_correction(response.nonaffine_correction);
    out.set_contacts(response.contacts);
    out.set_sliding_contacts(response.sliding_contacts);
    out.set_rattlers(response.rattlers);
    out.set_solver_residual(response.solver_residual);
    out.set_wall_seconds(response.wall_seconds + response.relaxation.wall_seconds);
  }
  return summary;
}

namespace {

template <typename T>
void append_bytes(std::string* key, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  key->append(bytes, sizeof(T));
}

}  // namespace

std::string packing_key(const engine::Params& params) {
  // Bit patterns, not decimal text: two doubles that print alike but differ in the last bit
  // prepare different packings.
  std::string key;
  append_bytes(&key, params.n_particles);
  append_bytes(&key, params.phi);
  append_bytes(&key, params.seed);
  append_bytes(&key, params.mu);
  append_bytes(&key, params.kn);
  append_bytes(&key, params.kt);
  append_bytes(&key, params.eta_n);
  append_bytes(&key, params.eta_t);
  append_bytes(&key, static_cast<int>(params.contact_law));
  append_bytes(&key, params.dt);
  append_bytes(&key, params.preparation.phi_initial);
  append_bytes(&key, params.preparation.phi_step);
  append_bytes(&key, params.preparation.steps_per_compression);
  append_bytes(&key, params.preparation.relax_max_steps);
  append_bytes(&key, params.preparation.relax_temperature);
  return key;
}

}  // namespace granrheo::worker
