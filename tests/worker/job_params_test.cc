// The API <-> Params translation of the contract library (granrheo/contract/job_params.h) that
// every job goes through, and the worker's cycle rows, summaries and packing keys
// (worker/job_report.h).
#include "granrheo/contract/job_params.h"

#include <google/protobuf/unknown_field_set.h>
#include <gtest/gtest.h>

#include <stdexcept>
#include <utility>
#include <vector>

#include "common/version.h"
#include "worker/job_report.h"

namespace granrheo::worker {
namespace {

TEST(JobParams, EveryProtocolFieldReachesTheEngine) {
  v1::JobParams job;
  v1::Protocol& protocol = *job.mutable_protocol();
  protocol.set_n_particles(64);
  protocol.set_phi(0.85);
  protocol.set_omega(1e-2);
  protocol.set_dt(0.025);
  protocol.set_cycles(4);
  protocol.set_kn(2.0);
  protocol.set_kt(0.3);
  protocol.set_eta_n(0.5);
  protocol.set_eta_t(0.25);
  protocol.set_contact_law(v1::CONTACT_LAW_LAMMPS);
  protocol.set_equations(v1::EQUATIONS_NEWTON);
  protocol.mutable_preparation()->set_phi_initial(0.7);
  protocol.mutable_preparation()->set_phi_step(2e-4);
  protocol.mutable_preparation()->set_steps_per_compression(7);
  protocol.mutable_preparation()->set_relax_max_steps(12345);
  protocol.mutable_preparation()->set_relax_temperature(1e-9);
  protocol.set_msd_reference_cycle(2);
  protocol.add_trajectory_particles(3);
  protocol.add_trajectory_particles(5);
  protocol.set_trajectory_samples_per_cycle(50);
  protocol.mutable_early_stop()->set_enabled(true);
  protocol.mutable_early_stop()->set_dr_tolerance(1e-2);
  protocol.mutable_early_stop()->set_modulus_tolerance(1e-4);
  protocol.mutable_early_stop()->set_consecutive_cycles(2);
  protocol.set_linear_response(true);
  job.set_mu(0.3);
  job.set_gamma0(0.04);
  job.set_seed(17);

  const contract::Params params = contract::to_params(job);
  EXPECT_EQ(params.n_particles, 64);
  EXPECT_EQ(params.phi, 0.85);
  EXPECT_EQ(params.omega, 1e-2);
  EXPECT_EQ(params.dt, 0.025);
  EXPECT_EQ(params.cycles, 4);
  EXPECT_EQ(params.kn, 2.0);
  EXPECT_EQ(params.kt, 0.3);
  EXPECT_EQ(params.eta_n, 0.5);
  EXPECT_EQ(params.eta_t, 0.25);
  EXPECT_EQ(params.contact_law, contract::ContactLaw::kLammps);
  EXPECT_EQ(params.equations, contract::Equations::kNewton);
  EXPECT_EQ(params.preparation.phi_initial, 0.7);
  EXPECT_EQ(params.preparation.phi_step, 2e-4);
  EXPECT_EQ(params.preparation.steps_per_compression, 7);
  EXPECT_EQ(params.preparation.relax_max_steps, 12345);
  EXPECT_EQ(params.preparation.relax_temperature, 1e-9);
  EXPECT_EQ(params.msd_reference_cycle, 2);
  EXPECT_EQ(params.trajectory_particles, (std::vector<int>{3, 5}));
  EXPECT_EQ(params.trajectory_samples_per_cycle, 50);
  EXPECT_TRUE(params.early_stop.enabled);
  EXPECT_EQ(params.early_stop.dr_tolerance, 1e-2);
  EXPECT_EQ(params.early_stop.modulus_tolerance, 1e-4);
  EXPECT_EQ(params.early_stop.consecutive_cycles, 2);
  EXPECT_TRUE(params.linear_response);
  EXPECT_EQ(params.mu, 0.3);
  EXPECT_EQ(params.gamma0, 0.04);
  EXPECT_EQ(params.seed, 17u);
}

TEST(JobParams, UnsetFieldsKeepTheEngineDefaults) {
  v1::JobParams job;
  job.set_mu(1.0);
  job.set_gamma0(1e-3);
  job.set_seed(2);
  const contract::Params params = contract::to_params(job);
  contract::Params expected;  // the engine's defaults in every protocol field
  expected.mu = 1.0;
  expected.gamma0 = 1e-3;
  expected.seed = 2;
  EXPECT_EQ(params, expected);
}

TEST(JobParams, ToProtocolIsTheInverseOfApplyProtocol) {
  contract::Params params;
  params.n_particles = 300;
  params.phi = 0.85;
  params.omega = 2e-3;
  params.dt = 0.03;
  params.cycles = 7;
  params.kn = 2.0;
  params.kt = 0.3;
  params.eta_n = 0.5;
  params.eta_t = 0.25;
  params.contact_law = contract::ContactLaw::kLammps;
  params.equations = contract::Equations::kNewton;
  params.preparation.phi_initial = 0.7;
  params.preparation.phi_step = 2e-4;
  params.preparation.steps_per_compression = 9;
  params.preparation.relax_max_steps = 12345;
  params.preparation.relax_temperature = 3e-9;
  params.msd_reference_cycle = 2;
  params.trajectory_particles = {4, 1};
  params.trajectory_samples_per_cycle = 33;
  params.early_stop = {true, 2e-3, 3e-3, 4};
  params.linear_response = true;
  contract::Params back;
  contract::apply_protocol(contract::to_protocol(params), &back);
  // Every field (mu, gamma0 and seed are not protocol fields and stay at their defaults).
  EXPECT_EQ(back, params);
}

TEST(JobParams, AnUnknownContactLawIsRefusedByName) {
  v1::JobParams job;
  job.mutable_protocol()->set_contact_law(static_cast<v1::ContactLaw>(7));
  try {
    contract::to_params(job);
    FAIL() << "accepted contact_law \"hertz\"";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("contact_law"), std::string::npos) << error.what();
  }
}

// A worker refuses a job with fields its granrheo.proto does not name (a newer build's), named
// where they sit, rather than running the job without them.
TEST(JobParams, UnknownFieldsAreRefusedWhereTheySit) {
  v1::JobParams job = contract::to_job_params(contract::Params());
  EXPECT_TRUE(contract::validate_job(job).empty());
  job.GetReflection()->MutableUnknownFields(&job)->AddVarint(90, 1);
  job.mutable_protocol()
      ->GetReflection()
      ->MutableUnknownFields(job.mutable_protocol())
      ->AddVarint(91, 2);
  const std::vector<contract::FieldError> errors = contract::validate_job(job);
  ASSERT_EQ(errors.size(), 2u);
  EXPECT_EQ(errors[0].field, "job");
  EXPECT_EQ(errors[0].message.rfind("unknown field number 90 ", 0), 0u) << errors[0].message;
  EXPECT_EQ(errors[1].field, "protocol");
  EXPECT_EQ(errors[1].message.rfind("unknown field number 91 ", 0), 0u) << errors[1].message;
}

TEST(JobParams, CycleRowCarriesEveryObservable) {
  engine::CycleObservables cycle;
  cycle.cycle = 3;
  cycle.storage_modulus = 0.1;
  cycle.loss_modulus = 0.2;
  cycle.loop_area = 0.3;
  cycle.loop_area_raw = 0.4;
  cycle.dr = 0.5;
  cycle.work = 0.6;
  cycle.dissipation = 0.7;
  cycle.dissipation_normal = 0.8;
  cycle.dissipation_tangential = 0.9;
  cycle.dissipation_sliding = 1.0;
  cycle.dissipation_frozen = 1.1;
  cycle.stored_energy_change = 1.2;
  cycle.contacts = 1.3;
  cycle.sliding_fraction = 1.4;
  cycle.pressure = 1.5;
  cycle.kinetic_temperature = 1.6;
  cycle.steps = 1257;
  cycle.wall_seconds = 1.8;
  v1::CycleRow row = to_cycle_row(cycle);
  EXPECT_EQ(row.cycle(), 3);
  EXPECT_FALSE(row.has_msd()) << "no MSD before the reference cycle must stay absent, not 0";
  EXPECT_EQ(row.storage_modulus(), 0.1);
  EXPECT_EQ(row.loss_modulus(), 0.2);
  EXPECT_EQ(row.loop_area(), 0.3);
  EXPECT_EQ(row.loop_area_raw(), 0.4);
  EXPECT_EQ(row.dr(), 0.5);
  EXPECT_EQ(row.work(), 0.6);
  EXPECT_EQ(row.dissipation(), 0.7);
  EXPECT_EQ(row.dissipation_normal(), 0.8);
  EXPECT_EQ(row.dissipation_tangential(), 0.9);
  EXPECT_EQ(row.dissipation_sliding(), 1.0);
  EXPECT_EQ(row.dissipation_frozen(), 1.1);
  EXPECT_EQ(row.stored_energy_change(), 1.2);
  EXPECT_EQ(row.contacts(), 1.3);
  EXPECT_EQ(row.sliding_fraction(), 1.4);
  EXPECT_EQ(row.pressure(), 1.5);
  EXPECT_EQ(row.kinetic_temperature(), 1.6);
  EXPECT_EQ(row.steps(), 1257);
  EXPECT_EQ(row.wall_seconds(), 1.8);
  cycle.msd = 0.25;
  row = to_cycle_row(cycle);
  ASSERT_TRUE(row.has_msd());
  EXPECT_EQ(row.msd(), 0.25);
}

TEST(JobParams, SummaryCarriesTheResultAndTrajectories) {
  engine::JobResult result;
  result.storage_modulus = 0.01;
  result.loss_modulus = 0.002;
  result.loop_area = 0.5;
  result.dr_over_gamma0 = 1e-3;
  result.reversible = true;
  result.steps = 5000;
  result.dt_effective = 0.0499;
  result.trajectories.push_back({7, {{1.0, 2.0, 3.0}, {4.0, 5.0, 6.0}}});
  const v1::JobSummary summary = to_job_summary(result);
  EXPECT_EQ(summary.storage_modulus(), 0.01);
  EXPECT_EQ(summary.loss_modulus(), 0.002);
  EXPECT_EQ(summary.loop_area(), 0.5);
  EXPECT_FALSE(summary.has_diffusion());
  EXPECT_EQ(summary.dr_over_gamma0(), 1e-3);
  EXPECT_TRUE(summary.reversible());
  EXPECT_EQ(summary.steps(), 5000);
  EXPECT_EQ(summary.dt_effective(), 0.0499);
  ASSERT_EQ(summary.trajectories_size(), 1);
  EXPECT_EQ(summary.trajectories(0).particle(), 7);
  ASSERT_EQ(summary.trajectories(0).samples_size(), 2);
  EXPECT_EQ(summary.trajectories(0).samples(1).y(), 6.0);
  EXPECT_EQ(summary.build_version(), common::version()) << "the build that computed it";
  EXPECT_FALSE(summary.has_linear_response()) << "the job did not ask for it";
  engine::LinearResponse linear;
  linear.storage_modulus = 0.18;
  linear.affine_modulus = 0.31;
  linear.nonaffine_correction = -0.13;
  linear.contacts = 2200;
  linear.sliding_contacts = 6;
  linear.rattlers = 4;
  linear.solver_residual = 1e-15;
  linear.wall_seconds = 0.25;
  linear.relaxation.wall_seconds = 1.5;
  result.linear_response = linear;
  const v1::LinearResponseSummary out = to_job_summary(result).linear_response();
  EXPECT_EQ(out.storage_modulus(), 0.18);
  EXPECT_EQ(out.affine_modulus(), 0.31);
  EXPECT_EQ(out.nonaffine_correction(), -0.13);
  EXPECT_EQ(out.contacts(), 2200);
  EXPECT_EQ(out.sliding_contacts(), 6);
  EXPECT_EQ(out.rattlers(), 4);
  EXPECT_EQ(out.solver_residual(), 1e-15);
  EXPECT_EQ(out.wall_seconds(), 1.75) << "relaxation, assembly and solve";
}

TEST(JobParams, PackingKeyIgnoresTheShearButNotThePreparation) {
  contract::Params base;
  contract::Params other_shear = base;
  other_shear.gamma0 = 0.3;
  other_shear.omega = 1e-2;
  other_shear.cycles = 99;
  other_shear.msd_reference_cycle = 5;
  other_shear.trajectory_particles = {1, 2};
  other_shear.trajectory_samples_per_cycle = 7;
  other_shear.early_stop.enabled = true;
  other_shear.linear_response = true;
  EXPECT_EQ(packing_key(base), packing_key(other_shear));
  // Every field the preparation reads (prepare_packing: size, density, seed, the contact law
  // and its coefficients, dt, the protocol), each changed alone, must change the key: a key
  // without one of them would serve a packing prepared with another value.
  const std::vector<std::pair<const char*, void (*)(contract::Params*)>> changes = {
      {"n_particles", [](contract::Params* p) { p->n_particles = 100; }},
      {"phi", [](contract::Params* p) { p->phi = 0.86; }},
      {"seed", [](contract::Params* p) { p->seed = 2; }},
      {"mu", [](contract::Params* p) { p->mu = 0.1; }},
      {"kn", [](contract::Params* p) { p->kn = 2.0; }},
      {"kt", [](contract::Params* p) { p->kt = 0.3; }},
      {"eta_n", [](contract::Params* p) { p->eta_n = 0.5; }},
      {"eta_t", [](contract::Params* p) { p->eta_t = 0.5; }},
      {"contact_law", [](contract::Params* p) { p->contact_law = contract::ContactLaw::kLammps; }},
      {"dt", [](contract::Params* p) { p->dt = 0.025; }},
      {"phi_initial", [](contract::Params* p) { p->preparation.phi_initial = 0.7; }},
      {"phi_step", [](contract::Params* p) { p->preparation.phi_step = 2e-4; }},
      {"steps_per_compression",
       [](contract::Params* p) { p->preparation.steps_per_compression = 21; }},
      {"relax_max_steps", [](contract::Params* p) { p->preparation.relax_max_steps = 3'000'000; }},
      {"relax_temperature", [](contract::Params* p) { p->preparation.relax_temperature = 2e-8; }}};
  for (const auto& [field, change] : changes) {
    contract::Params changed = base;
    change(&changed);
    EXPECT_NE(packing_key(base), packing_key(changed)) << field;
  }
  // The preparation does not shear: the equations of the shear run share its packing.
  contract::Params newton = base;
  newton.equations = contract::Equations::kNewton;
  EXPECT_EQ(packing_key(base), packing_key(newton));
}

TEST(JobParams, SllodIsNamedAndUnknownEquationsAreRefused) {
  // The canonical form names the equations, SLLOD too.
  EXPECT_EQ(contract::to_protocol(contract::Params{}).equations(), v1::EQUATIONS_SLLOD);
  v1::JobParams job;
  job.mutable_protocol()->set_equations(static_cast<v1::Equations>(5));
  try {
    contract::to_params(job);
    FAIL() << "accepted equations \"langevin\"";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("equations"), std::string::npos) << error.what();
  }
}

}  // namespace
}  // namespace granrheo::worker
