#include "worker/job_report.h"

#include <cstring>
#include <stdexcept>

#include "common/version.h"

namespace granrheo::worker {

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
  if (cycle.dissipation) row.set_dissipation(*cycle.dissipation);
  if (cycle.dissipation_normal) row.set_dissipation_normal(*cycle.dissipation_normal);
  if (cycle.dissipation_tangential) row.set_dissipation_tangential(*cycle.dissipation_tangential);
  if (cycle.dissipation_sliding) row.set_dissipation_sliding(*cycle.dissipation_sliding);
  if (cycle.dissipation_frozen) row.set_dissipation_frozen(*cycle.dissipation_frozen);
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

std::string packing_key(const contract::Params& params) {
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
