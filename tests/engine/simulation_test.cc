// Simulation end to end on small systems: the per-cycle energy balance and its order in dt,
// dt convergence of G', G'', A, checkpoint-resume bit identity (also mid-cycle), determinism,
// re-sorting invariance, the hard cases, blow-up detection, early stop and the observables'
// bookkeeping (MSD, D, trajectories, reversibility).
#include "granrheo/engine/simulation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>

#include "granrheo/contract/limits.h"
#include "granrheo/engine/errors.h"

namespace granrheo::engine {
namespace {

contract::Params small_job(double mu, double gamma0) {
  contract::Params params;
  params.n_particles = 64;
  params.mu = mu;
  params.gamma0 = gamma0;
  params.omega = 0.05;
  params.cycles = 3;
  params.dissipation_channels = true;  // the energy balance is checked channel by channel
  return params;
}

// Preparations are the slow part: one per (mu, phi) for the whole binary.
const Packing& packing_for(double mu, double phi = 0.87) {
  static std::map<std::pair<double, double>, Packing> cache;
  auto found = cache.find({mu, phi});
  if (found == cache.end()) {
    contract::Params params = small_job(mu, 0.01);
    params.phi = phi;
    found = cache.emplace(std::make_pair(mu, phi), prepare_packing(params)).first;
  }
  return found->second;
}

JobResult run(const contract::Params& params, const Packing& packing) {
  Simulation simulation(params, packing);
  EXPECT_EQ(simulation.run(), RunStatus::kFinished);
  return simulation.result();
}

double balance_residual(const CycleObservables& c) {
  return (c.work - c.dissipation.value() - c.stored_energy_change) / c.work;
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// Every deterministic field of two results, bit for bit (wall times excluded).
void expect_identical(const JobResult& a, const JobResult& b) {
  ASSERT_EQ(a.cycles.size(), b.cycles.size());
  for (size_t k = 0; k < a.cycles.size(); ++k) {
    const CycleObservables& x = a.cycles[k];
    const CycleObservables& y = b.cycles[k];
    SCOPED_TRACE(testing::Message() << "cycle " << x.cycle);
    for (auto field :
         {&CycleObservables::storage_modulus, &CycleObservables::loss_modulus,
          &CycleObservables::loop_area, &CycleObservables::loop_area_raw, &CycleObservables::dr,
          &CycleObservables::work, &CycleObservables::stored_energy_change,
          &CycleObservables::contacts, &CycleObservables::sliding_fraction,
          &CycleObservables::pressure, &CycleObservables::kinetic_temperature}) {
      EXPECT_TRUE(same_bits(x.*field, y.*field)) << x.*field << " vs " << y.*field;
    }
    for (auto field :
         {&CycleObservables::msd, &CycleObservables::dissipation,
          &CycleObservables::dissipation_normal, &CycleObservables::dissipation_tangential,
          &CycleObservables::dissipation_sliding, &CycleObservables::dissipation_frozen}) {
      EXPECT_EQ((x.*field).has_value(), (y.*field).has_value());
      if ((x.*field).has_value() && (y.*field).has_value()) {
        EXPECT_TRUE(same_bits(*(x.*field), *(y.*field)));
      }
    }
    EXPECT_EQ(x.steps, y.steps);
  }
  ASSERT_EQ(a.trajectories.size(), b.trajectories.size());
  for (size_t p = 0; p < a.trajectories.size(); ++p) {
    ASSERT_EQ(a.trajectories[p].samples.size(), b.trajectories[p].samples.size());
    for (size_t s = 0; s < a.trajectories[p].samples.size(); ++s) {
      EXPECT_TRUE(same_bits(a.trajectories[p].samples[s].x, b.trajectories[p].samples[s].x));
      EXPECT_TRUE(same_bits(a.trajectories[p].samples[s].y, b.trajectories[p].samples[s].y));
      EXPECT_TRUE(same_bits(a.trajectories[p].samples[s].t, b.trajectories[p].samples[s].t));
    }
  }
  EXPECT_EQ(a.steps, b.steps);
  EXPECT_EQ(a.reversible, b.reversible);
}

// protocol.dissipation_channels changes what a job books, not what it computes: without
// them every other observable (G', G'', A, dr, MSD, W, dE, contacts, pressure, trajectories)
// is the same bits, the channels are absent, and W - dE still gives the total dissipation.
TEST(DissipationChannels, AJobWithoutThemGivesTheSameBitsOfEveryOtherObservable) {
  for (double mu : {0.0, 0.5}) {
    SCOPED_TRACE(testing::Message() << "mu " << mu);
    contract::Params params = small_job(mu, 0.02);
    params.msd_reference_cycle = 1;
    params.trajectory_particles = {5};
    params.trajectory_samples_per_cycle = 20;
    JobResult with = run(params, packing_for(mu));
    params.dissipation_channels = false;
    const JobResult without = run(params, packing_for(mu));
    for (CycleObservables& c : with.cycles) {
      ASSERT_TRUE(c.dissipation.has_value());
      EXPECT_NEAR(*c.dissipation, c.work - c.stored_energy_change, 0.05 * std::fabs(c.work));
      c.dissipation = c.dissipation_normal = c.dissipation_tangential = c.dissipation_sliding =
          c.dissipation_frozen = std::nullopt;
    }
    for (const CycleObservables& c : without.cycles) {
      EXPECT_FALSE(c.dissipation.has_value() || c.dissipation_normal.has_value() ||
                   c.dissipation_tangential.has_value() || c.dissipation_sliding.has_value() ||
                   c.dissipation_frozen.has_value());
    }
    expect_identical(with, without);
  }
}

TEST(EnergyBalance, ClosesAtFirstOrderInDt) {
  // A sticking-dominated state (mu = 1, gamma0 = 0.01) and a sliding one (mu = 0.1,
  // gamma0 = 0.1); the last of three cycles, on one packing per mu.
  for (auto [mu, gamma0] : {std::pair{1.0, 0.01}, std::pair{0.1, 0.1}}) {
    double residual[2];
    for (int k = 0; k < 2; ++k) {
      contract::Params params = small_job(mu, gamma0);
      params.dt = k == 0 ? 0.05 : 0.025;
      const JobResult result = run(params, packing_for(mu));
      const CycleObservables& last = result.cycles.back();
      residual[k] = balance_residual(last);
      EXPECT_GT(last.work, 0.0);
      EXPECT_GT(last.dissipation_normal, 0.0);
      EXPECT_GT(last.dissipation_tangential, 0.0);
      // Contacts open in both states, each throwing its frozen kt u_t^2 / 2 away.
      EXPECT_GT(last.dissipation_frozen, 0.0);
      if (mu == 0.1) {
        // Measured: Coulomb sliding takes 0.67 of the work here, the frozen springs 1.2e-3.
        EXPECT_GT(last.dissipation_sliding, 0.5 * last.work);
        EXPECT_GT(last.dissipation_frozen, 3e-4 * last.work);
      }
    }
    std::printf("measured energy-balance residual mu %g gamma0 %g: dt 0.05 %.3g, dt 0.025 %.3g\n",
                mu, gamma0, residual[0], residual[1]);
    if (mu == 1.0) {
      // Sticking: a few 1e-3 at dt = 0.05 (SPEC.md), halving with dt (measured 6.9e-3, 3.8e-3).
      EXPECT_LT(std::fabs(residual[0]), 1e-2);
      EXPECT_GT(std::fabs(residual[0]) / std::fabs(residual[1]), 1.5);
    } else {
      // Sliding takes most of the work at this fast rate (omega 0.05): the residual is small
      // at any dt (measured 2.4e-4 at dt 0.05, 4.2e-4 at 0.025) and has no clean order.
      // SPEC.md's ~1e-5 is the quasi-static sliding state:
      // EnergyBalance.QuasiStaticSlidingStateClosesToAFewTimes1e5.
      EXPECT_LT(std::fabs(residual[0]), 1e-3);
      EXPECT_LT(std::fabs(residual[1]), 1e-3);
    }
  }
}

TEST(EnergyBalance, QuasiStaticSlidingStateClosesToAFewTimes1e5) {
  // SPEC.md: the balance closes to ~1e-5 where Coulomb sliding dominates. That holds at small
  // mu and slow shear: mu = 0.01, gamma0 = 0.1, omega = 1e-3, where sliding takes 84-89% of
  // the work. Measured per cycle (`granrheo run --mu 0.01 --gamma0 0.1 --omega 1e-3`): 5.1e-5 ..
  // 5.6e-5 on this packing (N = 64, seed 1); at most 8.7e-5 over seeds 1-3 and N = 64 .. 256;
  // 2e-6 .. 6e-6 at omega = 1e-4. At mu = 0.1 the same shear closes only to 1e-4 .. 3.4e-4
  // (sliding takes ~95% there too), which is why the fast test above cannot check it.
  contract::Params params = small_job(0.01, 0.1);
  params.omega = 1e-3;
  params.cycles = 2;
  const JobResult result = run(params, packing_for(0.01));
  for (const CycleObservables& cycle : result.cycles) {
    const double residual = balance_residual(cycle);
    std::printf("measured energy-balance residual, quasi-static sliding, cycle %d: %.3g\n",
                cycle.cycle, residual);
    EXPECT_GT(cycle.dissipation_sliding, 0.8 * cycle.work) << "sliding dominates";
    EXPECT_LT(std::fabs(residual), 1.7e-4) << "cycle " << cycle.cycle;  // ~3x the measured
  }
}

Packing reversed_in_memory(const Packing& packing) {
  Packing reversed = packing;
  for (auto* v :
       {&reversed.x, &reversed.y, &reversed.vx, &reversed.vy, &reversed.spin, &reversed.diameter}) {
    std::reverse(v->begin(), v->end());
  }
  return reversed;
}

TEST(Convergence, ModuliAndLoopAreaConvergeInDt) {
  // mu = 0.1, gamma0 = 0.04: loops are open (figure 3), so A is well defined. Each observable
  // is compared with its value at the finest dt. Two things make a textbook order-of-accuracy
  // test wrong here, both measured: (1) a packing this close to yielding is chaotic, so over
  // several cycles round-off grows past the dt differences (a change of summation order alone
  // moved G' by 3e-4 relative after three cycles), hence one cycle, and the round-off floor is
  // measured (same job, particles stored in reverse order) and must stand far below the dt
  // differences; (2) contacts open, close and start sliding at discrete steps, so below ~1e-4
  // relative the dt dependence is not smooth (measured: G' 0.1176732, 0.1176683, 0.1176651,
  // 0.1176670 for dt = 0.05 .. 0.00625) and no clean order can be read from three points. The
  // scheme's first order is tested where it is clean (EnergyBalance above, restitution in
  // contact_test). What is asserted: halving dt from 0.05 brings each observable closer to
  // the finest-dt value, and dt = 0.05 is within about three times its measured error of it
  // (measured: G' 5.3e-5, G'' 4.5e-4, A 1.3e-3).
  const Packing& packing = packing_for(0.1);
  const double steps[4] = {0.05, 0.025, 0.0125, 0.00625};
  std::array<std::array<double, 3>, 4> values;  // [dt][G', G'', A]
  auto observables = [](const JobResult& result) {
    return std::array<double, 3>{result.storage_modulus, result.loss_modulus, result.loop_area};
  };
  contract::Params params = small_job(0.1, 0.04);
  params.cycles = 1;
  for (int k = 0; k < 4; ++k) {
    params.dt = steps[k];
    values[k] = observables(run(params, packing));
  }
  const auto reordered = observables(run(params, reversed_in_memory(packing)));
  const char* names[3] = {"G'", "G''", "A"};
  const double bounds[3] = {1.6e-4, 1.4e-3, 4e-3};
  for (int q = 0; q < 3; ++q) {
    const double reference = values[3][q];
    double error[3];
    for (int k = 0; k < 3; ++k)
      error[k] = std::fabs(values[k][q] - reference) / std::fabs(reference);
    const double floor = std::fabs(reordered[q] - reference) / std::fabs(reference);
    std::printf(
        "measured %s: dt 0.05 %.9g, 0.025 %.9g, 0.0125 %.9g, 0.00625 %.9g; relative error "
        "against dt 0.00625: %.3g, %.3g, %.3g; round-off floor %.3g\n",
        names[q], values[0][q], values[1][q], values[2][q], reference, error[0], error[1], error[2],
        floor);
    ASSERT_LT(100.0 * floor, error[0]) << names[q] << ": dt differences drown in round-off";
    EXPECT_LT(error[1], error[0]) << names[q];
    EXPECT_LT(error[2], error[0]) << names[q];
    EXPECT_LT(error[0], bounds[q]) << names[q];
  }
  EXPECT_GT(values[3][0], 0.0);
}

TEST(Convergence, ModuliApproachTheQuasiStaticLimitAsOmegaFalls) {
  // SPEC.md: omega convergence toward the quasi-static limit. In a sticking-dominated state
  // (mu = 1, gamma0 = 0.01, the second of two cycles) G' settles as omega falls: its distance
  // from G' at omega = 0.005 must shrink with every halving of omega. G'' is mostly the
  // dashpots' viscous response, proportional to the rate, so it must fall with omega by more
  // than 0.75 times the ratio of the rates. Measured: G' 0.147053, 0.148576, 0.148970, 0.149031 and
  // G'' 0.0301, 0.0119, 0.00595, 0.00308 at omega 0.05, 0.02, 0.01, 0.005. docs/accuracy.md
  // measures the same limit at N = 256 down to the paper's omega = 1e-4.
  const double omegas[4] = {0.05, 0.02, 0.01, 0.005};
  double storage[4], loss[4];
  for (int k = 0; k < 4; ++k) {
    contract::Params params = small_job(1.0, 0.01);
    params.omega = omegas[k];
    params.cycles = 2;
    const JobResult result = run(params, packing_for(1.0));
    storage[k] = result.storage_modulus;
    loss[k] = result.loss_modulus;
    std::printf("measured omega %g: G' %.9g, G'' %.6g\n", omegas[k], storage[k], loss[k]);
  }
  for (int k = 1; k < 3; ++k) {
    EXPECT_LT(std::fabs(storage[k] - storage[3]), std::fabs(storage[k - 1] - storage[3])) << k;
  }
  EXPECT_LT(std::fabs(storage[2] - storage[3]), 1e-3 * storage[3]);
  for (int k = 1; k < 4; ++k) {
    EXPECT_GT(loss[k - 1] / loss[k], 0.75 * omegas[k - 1] / omegas[k]) << k;
    EXPECT_GT(loss[k], 0.0);
  }
}

class CheckpointOf : public testing::TestWithParam<contract::Equations> {};

TEST_P(CheckpointOf, ResumeMidCycleIsBitIdentical) {
  // omega = 0.05: 2513 steps per cycle, so the stop checks (every 2048 steps) land in cycle 2
  // and, after the resume, in cycle 3.
  contract::Params params = small_job(0.5, 0.04);
  params.equations = GetParam();
  params.msd_reference_cycle = 1;
  params.trajectory_particles = {0, 17};
  params.trajectory_samples_per_cycle = 50;
  const Packing& packing = packing_for(0.5);
  const JobResult uninterrupted = run(params, packing);

  Simulation first(params, packing);
  double stop_at = 0.45;  // in cycle 2 of 3
  auto stopper = [&](double fraction) {
    if (fraction > stop_at) first.request_stop();
  };
  ASSERT_EQ(first.run({}, stopper), RunStatus::kStopped);
  EXPECT_EQ(first.cycles_done(), 1);
  const std::string blob = first.checkpoint();
  std::unique_ptr<Simulation> resumed = Simulation::restore(blob);
  // Stop again late in the last cycle, checkpoint that one too.
  auto stopper_again = [&](double fraction) {
    if (fraction > 0.8) resumed->request_stop();
  };
  ASSERT_EQ(resumed->run({}, stopper_again), RunStatus::kStopped);
  std::unique_ptr<Simulation> final_run = Simulation::restore(resumed->checkpoint());
  ASSERT_EQ(final_run->run(), RunStatus::kFinished);
  expect_identical(uninterrupted, final_run->result());
}

// Params::linear_response: the job carries the G'_0 that linear_response() gives for its
// packing (the same bits), through a checkpoint too, and shears exactly as without it.
TEST(LinearResponseOption, CarriesTheExactModulusAndLeavesTheShearAlone) {
  contract::Params params = small_job(0.5, 1e-3);
  const Packing& packing = packing_for(0.5);
  const JobResult plain = run(params, packing);
  EXPECT_FALSE(plain.linear_response);
  params.linear_response = true;
  const JobResult with = run(params, packing);
  expect_identical(plain, with);
  ASSERT_TRUE(with.linear_response);
  const LinearResponse direct = linear_response(params, packing);
  EXPECT_TRUE(same_bits(with.linear_response->storage_modulus, direct.storage_modulus));
  EXPECT_TRUE(same_bits(with.linear_response->affine_modulus, direct.affine_modulus));
  EXPECT_EQ(with.linear_response->contacts, direct.contacts);
  EXPECT_EQ(with.linear_response->rattlers, direct.rattlers);
  // At gamma0 = 1e-3 and mu = 0.5 this packing is near its linear regime: G' of the last cycle
  // is within 1% of G'_0 (measured +0.30%; the rest is the rate, omega = 0.05, and the
  // amplitude, which LinearResponseAgainstMd takes to the limit).
  EXPECT_NEAR(with.storage_modulus / direct.storage_modulus, 1.0, 0.01);

  Simulation first(params, packing);
  first.run({}, [&](double fraction) {
    if (fraction > 0.5) first.request_stop();
  });
  std::unique_ptr<Simulation> resumed = Simulation::restore(first.checkpoint());
  ASSERT_EQ(resumed->run(), RunStatus::kFinished);
  ASSERT_TRUE(resumed->result().linear_response);
  EXPECT_TRUE(
      same_bits(resumed->result().linear_response->storage_modulus, direct.storage_modulus));
}

TEST(LinearResponseOption, NeedsThePapersContactLaw) {
  contract::Params params = small_job(0.5, 1e-3);
  params.linear_response = true;
  params.contact_law = contract::ContactLaw::kLammps;
  const std::vector<contract::FieldError> errors = contract::validate(params);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].field, "linear_response");
  EXPECT_NE(errors[0].message.find("paper"), std::string::npos);
}

INSTANTIATE_TEST_SUITE_P(Equations, CheckpointOf,
                         testing::Values(contract::Equations::kSllod, contract::Equations::kNewton),
                         [](const testing::TestParamInfo<contract::Equations>& info) {
                           return std::string(to_string(info.param));
                         });

TEST(Checkpoint, TakenInsideOnCycleResumesAtTheNextCycle) {
  contract::Params params = small_job(0.5, 0.02);
  params.omega = 0.1;
  const Packing& packing = packing_for(0.5);
  const JobResult uninterrupted = run(params, packing);
  Simulation simulation(params, packing);
  std::string after_first;
  simulation.run([&](const CycleObservables& c) {
    if (c.cycle == 1) after_first = simulation.checkpoint();
  });
  std::unique_ptr<Simulation> resumed = Simulation::restore(after_first);
  EXPECT_EQ(resumed->cycles_done(), 1);
  ASSERT_EQ(resumed->run(), RunStatus::kFinished);
  expect_identical(uninterrupted, resumed->result());
}

TEST(Checkpoint, CorruptBlobsAreRefused) {
  contract::Params params = small_job(0.5, 0.01);
  Simulation simulation(params, packing_for(0.5));
  const std::string blob = simulation.checkpoint();
  auto expect_refused = [](const std::string& bytes) {
    try {
      Simulation::restore(bytes);
      ADD_FAILURE() << "accepted a bad checkpoint";
    } catch (const EngineError& error) {
      EXPECT_EQ(error.code(), ErrorCode::kBadCheckpoint);
    }
  };
  std::string flipped = blob;
  flipped[blob.size() / 2] ^= 0x20;
  expect_refused(flipped);
  expect_refused(blob.substr(0, blob.size() - 8));
  expect_refused("not a checkpoint");
  std::string other_version = blob;
  other_version[8] = 99;
  expect_refused(other_version);
  EXPECT_NO_THROW(Simulation::restore(blob));
}

TEST(Determinism, SameJobSameBits) {
  contract::Params params = small_job(0.5, 0.02);
  params.omega = 0.1;
  params.cycles = 2;
  params.trajectory_particles = {3};
  const JobResult a = run_job(params);
  const JobResult b = run_job(params);
  expect_identical(a, b);
}

TEST(Resorting, ParticleOrderInMemoryChangesOnlyRoundOff) {
  contract::Params params = small_job(0.5, 0.02);
  params.omega = 0.1;
  params.cycles = 2;
  const Packing& packing = packing_for(0.5);
  const JobResult a = run(params, packing);
  const JobResult b = run(params, reversed_in_memory(packing));
  for (size_t k = 0; k < a.cycles.size(); ++k) {
    // Round-off (1e-16 relative per operation) grows through a dissipative, nearly
    // quasi-static run to well below 1e-8 relative.
    EXPECT_NEAR(a.cycles[k].storage_modulus, b.cycles[k].storage_modulus,
                1e-8 * std::fabs(a.cycles[k].storage_modulus));
    EXPECT_NEAR(a.cycles[k].loss_modulus, b.cycles[k].loss_modulus,
                1e-8 * std::fabs(a.cycles[k].storage_modulus));
    EXPECT_NEAR(a.cycles[k].loop_area, b.cycles[k].loop_area, 1e-6 * a.cycles[k].loop_area);
    EXPECT_NEAR(a.cycles[k].dissipation.value(), b.cycles[k].dissipation.value(),
                1e-8 * a.cycles[k].work);
  }
}

TEST(HardCases, FrictionlessAndVeryFrictional) {
  for (double mu : {0.0, 10.0}) {
    contract::Params params = small_job(mu, 0.01);
    params.omega = 0.1;
    params.cycles = 2;
    const JobResult result = run(params, packing_for(mu));
    const CycleObservables& last = result.cycles.back();
    EXPECT_GT(result.storage_modulus, 0.0) << mu;
    EXPECT_TRUE(std::isfinite(result.loss_modulus));
    if (mu == 0.0) {
      EXPECT_EQ(last.sliding_fraction, 0.0);
      EXPECT_EQ(last.dissipation_tangential, 0.0);
      EXPECT_EQ(last.dissipation_sliding, 0.0);
    } else {
      EXPECT_LT(last.sliding_fraction, 1e-3);
    }
    EXPECT_LT(std::fabs(balance_residual(last)), 1e-2) << mu;
  }
}

TEST(LammpsLaw, RunsAndClosesTheEnergyBalance) {
  // The cross-checking variant through a whole job: in a sticking-dominated state it differs
  // little from the paper's law (SPEC.md), and its own energy bookkeeping (spring resets
  // counted in the sliding channel) closes like the paper's.
  contract::Params params = small_job(1.0, 0.01);
  params.omega = 0.1;
  params.cycles = 2;
  const JobResult paper = run(params, packing_for(1.0));
  params.contact_law = contract::ContactLaw::kLammps;
  const JobResult lammps = run(params, packing_for(1.0));
  EXPECT_NEAR(lammps.storage_modulus, paper.storage_modulus, 0.05 * paper.storage_modulus);
  EXPECT_NE(lammps.storage_modulus, paper.storage_modulus);
  EXPECT_LT(std::fabs(balance_residual(lammps.cycles.back())), 1e-2);
}

TEST(HardCases, LargeAmplitudeYields) {
  contract::Params small = small_job(0.5, 0.01);
  contract::Params large = small_job(0.5, 0.4);
  small.omega = large.omega = 0.1;
  small.cycles = large.cycles = 2;
  const JobResult gentle = run(small, packing_for(0.5));
  const JobResult yielding = run(large, packing_for(0.5));
  // Softening and irreversibility at gamma0 = 0.4 (SPEC.md figures 1, 7).
  EXPECT_LT(yielding.storage_modulus, gentle.storage_modulus);
  EXPECT_GT(yielding.dr_over_gamma0, 0.01);
  EXPECT_FALSE(yielding.reversible);
  EXPECT_GT(yielding.cycles.back().sliding_fraction, gentle.cycles.back().sliding_fraction);
  EXPECT_LT(std::fabs(balance_residual(yielding.cycles.back())), 1e-2);
}

TEST(HardCases, NearJamming) {
  contract::Params params = small_job(0.5, 0.01);
  params.phi = 0.845;
  params.omega = 0.1;
  params.cycles = 2;
  const JobResult result = run(params, packing_for(0.5, 0.845));
  EXPECT_TRUE(std::isfinite(result.storage_modulus));
  EXPECT_TRUE(std::isfinite(result.loss_modulus));
  EXPECT_GE(result.storage_modulus, 0.0);
  // Still a contact network, and the energy balance closes as SPEC.md bounds it everywhere.
  EXPECT_GT(result.cycles.back().contacts, 0.0);
  EXPECT_LT(std::fabs(balance_residual(result.cycles.back())), 1e-2);
}

TEST(HardCases, DtPastTheStabilityLimitFailsWithANamedReason) {
  contract::Params params = small_job(0.5, 0.01);
  params.dt = 0.5;  // over contract::limits::kMaxDt, through the test hook
  Simulation simulation(params, packing_for(0.5), SkipValidationForTesting{});
  try {
    simulation.run();
    FAIL() << "a run at dt = 0.5 returned numbers";
  } catch (const EngineError& error) {
    EXPECT_EQ(error.code(), ErrorCode::kDiverged);
    EXPECT_NE(std::string(error.what()).find("dt too large: blew up at step"), std::string::npos)
        << error.what();
    std::printf("measured failure at dt 0.5: %s\n", error.what());
  }
}

TEST(HardCases, NonFiniteModuliFailTheJobInsteadOfBeingReported) {
  // gamma0 = 5e-324 (below limits::kMinGamma0, through the test hook): G' = 2 <sigma sin> /
  // gamma0 overflows to infinity in the first cycle.
  contract::Params params = small_job(0.5, 5e-324);
  Simulation simulation(params, packing_for(0.5), SkipValidationForTesting{});
  int reported = 0;
  try {
    simulation.run([&](const CycleObservables&) { ++reported; });
    FAIL() << "a run with infinite moduli returned numbers";
  } catch (const EngineError& error) {
    EXPECT_EQ(error.code(), ErrorCode::kDiverged);
    EXPECT_NE(std::string(error.what()).find("non-finite observables at cycle 1: storage_modulus"),
              std::string::npos)
        << error.what();
  }
  EXPECT_EQ(reported, 0) << "no cycle with a non-finite value reached the callback";
}

TEST(DtGuard, RefusesOverDampingStepsAndTheLargestAllowedStaysAccurate) {
  // limits.h bounds dt so that the half-step dashpots do not over-damp a small disk in one
  // step: 0.058 for the default coefficients, where explicit damping is still stable but G'
  // comes out 11-12% low at dt = 0.075 and 45-70% low at 0.1 with no blow-up to warn. So dt =
  // 0.07 must be refused, and G' at the largest allowed dt must stay within the error limits.h
  // states below it (0.7% at dt = 0.0625) of G' at dt = 0.025. Measured on this packing (mu 0.5,
  // gamma0 0.01, two cycles at omega 0.1): 2.4e-4 at dt = 0.058, 5.7% low at 0.075, G' < 0
  // at 0.15.
  contract::Params params = small_job(0.5, 0.01);
  params.omega = 0.1;
  params.cycles = 2;
  const double largest = contract::limits::max_dt(params.kn, params.eta_n, params.eta_t);
  double storage[2];
  for (int k = 0; k < 2; ++k) {
    params.dt = k == 0 ? largest : 0.025;
    storage[k] = run(params, packing_for(0.5)).storage_modulus;
  }
  const double error = std::fabs(storage[0] - storage[1]) / storage[1];
  std::printf("measured G' at the largest allowed dt %.4g: %.9g, at dt 0.025: %.9g (%.3g)\n",
              largest, storage[0], storage[1], error);
  EXPECT_LT(error, 7e-3);
  params.dt = 0.07;
  try {
    Simulation simulation(params, packing_for(0.5));
    ADD_FAILURE() << "dt = 0.07 accepted with the default coefficients";
  } catch (const EngineError& error) {
    EXPECT_EQ(error.code(), ErrorCode::kInvalidParams);
    EXPECT_NE(std::string(error.what()).find("dt: must be in [1e-05, 0.0579777]"),
              std::string::npos)
        << error.what();
  }
  const std::vector<contract::FieldError> errors = contract::validate(params);
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].field, "dt");
}

TEST(Validation, BadParamsAndPackingsAreRefused) {
  contract::Params params = small_job(0.5, 0.01);
  params.dt = 0.5;
  try {
    Simulation simulation(params, packing_for(0.5));
    FAIL();
  } catch (const EngineError& error) {
    EXPECT_EQ(error.code(), ErrorCode::kInvalidParams);
    EXPECT_NE(std::string(error.what()).find("dt: must be in"), std::string::npos);
  }
  params = small_job(0.5, 0.01);
  params.n_particles = 65;
  try {
    Simulation simulation(params, packing_for(0.5));
    FAIL();
  } catch (const EngineError& error) {
    EXPECT_EQ(error.code(), ErrorCode::kBadPacking);
  }
}

TEST(Observables, MsdTrajectoriesAndVerdict) {
  contract::Params params = small_job(1.0, 0.01);
  params.omega = 0.1;
  params.cycles = 3;
  params.msd_reference_cycle = 1;
  params.trajectory_particles = {5, 2};
  params.trajectory_samples_per_cycle = 40;
  std::vector<int> reported;
  Simulation simulation(params, packing_for(1.0));
  simulation.run([&](const CycleObservables& c) { reported.push_back(c.cycle); });
  const JobResult& result = simulation.result();
  EXPECT_EQ(reported, (std::vector<int>{1, 2, 3}));
  EXPECT_EQ(*result.cycles[0].msd, 0.0);  // the reference cycle itself
  EXPECT_GT(*result.cycles[2].msd, 0.0);
  EXPECT_FALSE(result.diffusion.has_value());  // needs n0 + 100 cycles
  // Three cycles give no D, and dr / gamma0 (0.2 in these first cycles at omega 0.1) is the
  // start-up transient's: the phase is unknown (observables_test checks the thresholds).
  EXPECT_GT(result.dr_over_gamma0, 0.01);
  EXPECT_EQ(phase_verdict(result), contract::Verdict::kUnknown);
  EXPECT_FALSE(result.reversible);
  EXPECT_DOUBLE_EQ(result.dr_over_gamma0, result.cycles.back().dr / params.gamma0);
  ASSERT_EQ(result.trajectories.size(), 2u);
  EXPECT_EQ(result.trajectories[0].particle, 5);
  const auto& samples = result.trajectories[0].samples;
  ASSERT_EQ(samples.size(), 80u);  // the last two cycles
  const double period = 2.0 * 3.141592653589793 / params.omega;
  EXPECT_NEAR(samples.front().t, period + period / 40.0, 0.06);
  EXPECT_NEAR(samples.back().t, 3.0 * period, 1e-9);
  EXPECT_EQ(result.steps, 3 * result.cycles[0].steps);
  EXPECT_NEAR(result.dt_effective * result.cycles[0].steps, period, 1e-9);
  // Nothing asked, nothing measured: no MSD before its reference cycle in another run.
  params.msd_reference_cycle = 2;
  params.trajectory_particles.clear();
  const JobResult later = run(params, packing_for(1.0));
  EXPECT_FALSE(later.cycles[0].msd.has_value());
  EXPECT_TRUE(later.trajectories.empty());
}

TEST(EarlyStop, EndsAPeriodicRunAndCountsTheSavedCycles) {
  contract::Params params = small_job(1.0, 0.01);
  params.omega = 0.1;
  params.cycles = 30;
  params.early_stop.enabled = true;
  params.early_stop.dr_tolerance = 0.5;
  params.early_stop.modulus_tolerance = 0.05;
  params.early_stop.consecutive_cycles = 2;
  const JobResult result = run(params, packing_for(1.0));
  EXPECT_TRUE(result.early_stopped);
  EXPECT_LT(static_cast<int>(result.cycles.size()), 30);
  EXPECT_EQ(result.cycles_saved, 30 - static_cast<int>(result.cycles.size()));
}

// The cycle (1-based) at which the early stop's rule (params.h EarlyStop), replayed on a run's
// own cycles, first holds `consecutive_cycles` times in a row; 0 if never. `mean_dr` replays
// the rule with the mean dr in place of dr_robust.
int replay_early_stop(const std::vector<CycleObservables>& cycles, const contract::Params& params,
                      bool mean_dr) {
  const contract::EarlyStop& stop = params.early_stop;
  int streak = 0;
  for (std::size_t i = 1; i < cycles.size(); ++i) {
    const CycleObservables& c = cycles[i];
    const CycleObservables& p = cycles[i - 1];
    const double g1 = std::fabs(c.storage_modulus);
    const bool periodic =
        (mean_dr ? c.dr : c.dr_robust) / params.gamma0 < stop.dr_tolerance &&
        std::fabs(c.storage_modulus - p.storage_modulus) < stop.modulus_tolerance * g1 &&
        std::fabs(c.loss_modulus - p.loss_modulus) < stop.modulus_tolerance * g1 &&
        std::fabs(c.loop_area - p.loop_area) < stop.area_tolerance * std::fabs(c.loop_area);
    streak = periodic ? streak + 1 : 0;
    if (streak >= stop.consecutive_cycles) return static_cast<int>(i) + 1;
  }
  return 0;
}

TEST(EarlyStop, StopsWhereTheRobustDisplacementRuleFirstHolds) {
  // A small-amplitude state whose mean dr stays above the robust one (rattlers, recoil): the
  // stop follows dr_robust and A, and a rule on the mean dr would stop elsewhere (or never).
  contract::Params params = small_job(1.0, 1e-3);
  params.omega = 0.1;
  params.cycles = 30;
  params.early_stop.modulus_tolerance = 0.02;
  params.early_stop.area_tolerance = 0.2;
  params.early_stop.consecutive_cycles = 2;
  const JobResult full = run(params, packing_for(1.0));
  std::vector<double> robust, mean;
  for (const CycleObservables& c : full.cycles) {
    robust.push_back(c.dr_robust / params.gamma0);
    mean.push_back(c.dr / params.gamma0);
  }
  std::sort(robust.begin(), robust.end());
  std::sort(mean.begin(), mean.end());
  // A tolerance between the two measures' typical values.
  params.early_stop.dr_tolerance = std::sqrt(robust[robust.size() / 2] * mean[mean.size() / 2]);
  const int expected = replay_early_stop(full.cycles, params, false);
  ASSERT_GT(expected, 0) << "the robust rule never holds: choose another state";
  ASSERT_NE(replay_early_stop(full.cycles, params, true), expected)
      << "the mean-dr rule stops at the same cycle: the test could not tell them apart";
  params.early_stop.enabled = true;
  const JobResult stopped = run(params, packing_for(1.0));
  EXPECT_TRUE(stopped.early_stopped);
  ASSERT_EQ(static_cast<int>(stopped.cycles.size()), expected);
  EXPECT_EQ(stopped.cycles_saved, 30 - expected);
  EXPECT_EQ(stopped.cycles.back().storage_modulus, full.cycles[expected - 1].storage_modulus);
  std::printf("robust early stop at cycle %d of 30 (dr_tolerance %.3g)\n", expected,
              params.early_stop.dr_tolerance);
}

TEST(Stop, RequestBeforeRunStopsAtOnceAndResumes) {
  contract::Params params = small_job(0.5, 0.01);
  params.omega = 0.2;
  params.cycles = 1;
  Simulation simulation(params, packing_for(0.5));
  simulation.request_stop();
  EXPECT_EQ(simulation.run(), RunStatus::kStopped);
  EXPECT_EQ(simulation.cycles_done(), 0);
  std::unique_ptr<Simulation> resumed = Simulation::restore(simulation.checkpoint());
  EXPECT_EQ(resumed->run(), RunStatus::kFinished);
  EXPECT_EQ(resumed->cycles_done(), 1);
}

}  // namespace
}  // namespace granrheo::engine
