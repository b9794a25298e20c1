// The threaded step (Dynamics::set_threads) against the serial one, bit for bit, and the
// thread count's bounds.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "engine/src/dynamics.h"
#include "engine/src/preparation.h"
#include "granrheo/contract/limits.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/simulation.h"
#include "tests/engine/dynamics_support.h"

namespace granrheo::engine::detail {
namespace {

// Every total of two evaluations, the same bits.
void expect_same_totals(const ForceTotals& a, const ForceTotals& b) {
  ASSERT_EQ(a.virial_xy, b.virial_xy);
  ASSERT_EQ(a.normal_dashpot_loss, b.normal_dashpot_loss);
  ASSERT_EQ(a.tangential_dashpot_loss, b.tangential_dashpot_loss);
  ASSERT_EQ(a.sliding_loss, b.sliding_loss);
  ASSERT_EQ(a.frozen_loss, b.frozen_loss);
  ASSERT_EQ(a.normal_affine, b.normal_affine);
  ASSERT_EQ(a.tangential_affine, b.tangential_affine);
  ASSERT_EQ(a.sliding_half_step_loss, b.sliding_half_step_loss);
  ASSERT_EQ(a.sliding_spring_change, b.sliding_spring_change);
  ASSERT_EQ(a.has_diagnostics, b.has_diagnostics);
  ASSERT_EQ(a.virial_trace, b.virial_trace);
  ASSERT_EQ(a.contacts, b.contacts);
  ASSERT_EQ(a.sliding_contacts, b.sliding_contacts);
  ASSERT_EQ(a.spring_energy, b.spring_energy);
  ASSERT_EQ(a.max_overlap_ratio, b.max_overlap_ratio);
}

// The threaded step (Dynamics::set_threads) must give the serial step's bits for every thread
// count (SPEC.md "Determinism"): each particle's forces and every total are added in the serial
// loop's order whatever the split. Both laws, mu = 0, 0.5 and 10, with and without the
// channels, the scalar and the AVX2 loop (with coincident centres, which the AVX2 loop hands to
// the scalar law), diagnostics steps, Newton's term, list rebuilds, and more threads than a
// small system has rows with contacts, one part a thread and several.
TEST(Threads, StepsAreBitIdenticalForEveryThreadCount) {
  for (contract::ContactLaw law : {contract::ContactLaw::kPaper, contract::ContactLaw::kLammps}) {
    for (double mu : {0.0, 0.5, 10.0}) {
      for (bool channels : {false, true}) {
        for (bool vector_loop : {false, true}) {
          for (int n : {150, 12}) {
            SCOPED_TRACE(testing::Message()
                         << "law " << contract::to_string(law) << " mu " << mu << " channels "
                         << channels << (vector_loop ? " AVX2 loop" : " scalar loop") << " N "
                         << n);
            Dynamics serial = random_system(n, mu, law, 0.1, 9);
            for (int k = 0; k < (n > 100 ? 10 : 1); ++k) {
              const int a = serial.slot(2 * k);
              const int b = serial.slot(2 * k + 1);
              serial.set_position(b, serial.position_s(a), serial.position_y(a));
              serial.set_velocity(b, serial.velocity_x(a), serial.velocity_y(a), serial.spin_of(b));
            }
            serial.use_vector_kernel = vector_loop && vector_kernel_available();
            serial.book_dissipation = channels;
            const int64_t builds_before = serial.neighbour_builds();
            // Each thread count with one part a thread (the default at this N) and with
            // Dynamics::kMaxPartsPerThread parts, which the threads claim as they come free.
            std::vector<Dynamics> threaded;
            for (int threads : n > 100 ? std::vector<int>{2, 3} : std::vector<int>{8}) {
              for (int part_particles : {Dynamics().part_particles, 1}) {
                threaded.push_back(serial);
                threaded.back().set_threads(threads);
                threaded.back().part_particles = part_particles;
              }
            }
            const double dt = 0.02;
            for (int k = 1; k <= 200; ++k) {
              const double gamma_mid = 0.1 + 0.2 * std::sin(0.05 * (k - 0.5));
              const double gamma_end = 0.1 + 0.2 * std::sin(0.05 * k);
              const double gdot = 0.2 * 0.05 / dt * std::cos(0.05 * k);
              const double gddot =
                  k % 2 == 0 ? -0.2 * 0.05 * 0.05 / dt / dt * std::sin(0.05 * k) : 0.0;
              const bool diagnostics = k % 16 == 0;
              const ForceTotals a = serial.step(dt, gamma_mid, gamma_end, gdot, diagnostics, gddot);
              for (Dynamics& other : threaded) {
                SCOPED_TRACE(testing::Message() << other.threads() << " threads, parts of "
                                                << other.part_particles << ", step " << k);
                const ForceTotals b =
                    other.step(dt, gamma_mid, gamma_end, gdot, diagnostics, gddot);
                expect_same_totals(a, b);
                ASSERT_EQ(serial.kinetic_energy(), other.kinetic_energy());
                ASSERT_EQ(serial.kinetic_temperature(), other.kinetic_temperature());
              }
            }
            for (const Dynamics& other : threaded) expect_same_state(serial, other);
            // The run rebuilt its list (the threads' row split follows each rebuild).
            EXPECT_GT(serial.neighbour_builds(), builds_before + 1);
          }
        }
      }
    }
  }
}

// The serial step goes through its drift, rebuild test and kicks in chunks of 2048 particles;
// the threaded step through each of its parts whole. A system of two chunks and a
// remainder gives the same bits both ways (loop areas, diagnostics steps and rebuilds
// included), so neither split shows in the result.
TEST(Threads, SerialChunksAndThreadPartsGiveTheSameBits) {
  for (bool channels : {false, true}) {
    SCOPED_TRACE(testing::Message() << "channels " << channels);
    Dynamics serial = random_system(2 * 2048 + 6, 0.5, contract::ContactLaw::kPaper, 0.1, 11);
    serial.book_dissipation = channels;
    serial.set_loop_area_tracking(true);
    serial.start_loop_areas();
    const int64_t builds_before = serial.neighbour_builds();
    Dynamics threaded = serial;
    threaded.set_threads(2);
    const double dt = 0.02;
    for (int k = 1; k <= 80; ++k) {
      SCOPED_TRACE(testing::Message() << "step " << k);
      const double gamma_mid = 0.1 + 0.2 * std::sin(0.05 * (k - 0.5));
      const double gamma_end = 0.1 + 0.2 * std::sin(0.05 * k);
      const double gdot = 0.2 * 0.05 / dt * std::cos(0.05 * k);
      const bool diagnostics = k % 16 == 0;
      const ForceTotals a = serial.step(dt, gamma_mid, gamma_end, gdot, diagnostics);
      const ForceTotals b = threaded.step(dt, gamma_mid, gamma_end, gdot, diagnostics);
      expect_same_totals(a, b);
      ASSERT_EQ(serial.kinetic_energy(), threaded.kinetic_energy());
    }
    expect_same_state(serial, threaded);
    for (int slot = 0; slot < serial.size(); ++slot) {
      ASSERT_EQ(serial.closed_loop_area(slot), threaded.closed_loop_area(slot)) << slot;
    }
    EXPECT_GT(serial.neighbour_builds(), builds_before + 1);
  }
}

TEST(Threads, CountOutsideItsRangeIsRefusedByName) {
  Dynamics dynamics = random_system(20, 0.5, contract::ContactLaw::kPaper, 0.0, 3);
  for (int threads : {0, -1, contract::limits::kMaxThreads + 1}) {
    try {
      dynamics.set_threads(threads);
      FAIL() << "accepted " << threads << " threads";
    } catch (const std::invalid_argument& error) {
      EXPECT_NE(std::string(error.what()).find("threads must be in [1, 256]"), std::string::npos)
          << error.what();
    }
  }
  EXPECT_EQ(dynamics.threads(), 1);
}

// Every observable of every cycle, the same bits.
void expect_same_cycles(const JobResult& a, const JobResult& b) {
  ASSERT_EQ(a.cycles.size(), b.cycles.size());
  for (size_t k = 0; k < a.cycles.size(); ++k) {
    SCOPED_TRACE(testing::Message() << "cycle " << k + 1);
    const CycleObservables& x = a.cycles[k];
    const CycleObservables& y = b.cycles[k];
    EXPECT_EQ(x.storage_modulus, y.storage_modulus);
    EXPECT_EQ(x.loss_modulus, y.loss_modulus);
    EXPECT_EQ(x.loop_area_raw, y.loop_area_raw);
    EXPECT_EQ(x.dr, y.dr);
    EXPECT_EQ(x.dr_robust, y.dr_robust);
    EXPECT_EQ(x.msd, y.msd);
    EXPECT_EQ(x.work, y.work);
    EXPECT_EQ(x.dissipation, y.dissipation);
    EXPECT_EQ(x.dissipation_normal, y.dissipation_normal);
    EXPECT_EQ(x.dissipation_tangential, y.dissipation_tangential);
    EXPECT_EQ(x.dissipation_sliding, y.dissipation_sliding);
    EXPECT_EQ(x.dissipation_frozen, y.dissipation_frozen);
    EXPECT_EQ(x.stored_energy_change, y.stored_energy_change);
    EXPECT_EQ(x.contacts, y.contacts);
    EXPECT_EQ(x.sliding_fraction, y.sliding_fraction);
    EXPECT_EQ(x.pressure, y.pressure);
    EXPECT_EQ(x.kinetic_temperature, y.kinetic_temperature);
  }
  ASSERT_EQ(a.trajectories.size(), b.trajectories.size());
  for (size_t k = 0; k < a.trajectories.size(); ++k) {
    ASSERT_EQ(a.trajectories[k].samples.size(), b.trajectories[k].samples.size());
    for (size_t s = 0; s < a.trajectories[k].samples.size(); ++s) {
      EXPECT_EQ(a.trajectories[k].samples[s].x, b.trajectories[k].samples[s].x);
      EXPECT_EQ(a.trajectories[k].samples[s].y, b.trajectories[k].samples[s].y);
    }
  }
}

// A whole job on 1, 2 and 3 threads: every cycle's observables, the trajectories and the final
// state the same bits, with and without the dissipation channels; and a checkpoint of a
// threaded run (the thread count is not in it) resumed on another count finishes with the
// same bits.
TEST(Threads, AJobGivesTheSameBitsOnEveryThreadCountAndAcrossAResume) {
  contract::Params params;
  params.n_particles = 200;
  params.phi = 0.85;
  params.mu = 0.5;
  params.gamma0 = 0.2;
  params.omega = 0.1;
  params.cycles = 2;
  params.msd_reference_cycle = 1;
  params.trajectory_particles = {0, 5, 17};
  const Packing packing = prepare_packing(params);
  for (bool channels : {false, true}) {
    SCOPED_TRACE(testing::Message() << "channels " << channels);
    params.dissipation_channels = channels;
    ASSERT_TRUE(contract::validate(params).empty());
    Simulation serial(params, packing);
    serial.run();
    for (int threads : {2, 3}) {
      SCOPED_TRACE(testing::Message() << threads << " threads");
      Simulation threaded(params, packing);
      threaded.set_threads(threads);
      ASSERT_EQ(threaded.threads(), threads);
      threaded.run();
      expect_same_cycles(serial.result(), threaded.result());
      // The final state: every position, velocity and spin.
      const Packing a = serial.packing(), b = threaded.packing();
      EXPECT_EQ(a.x, b.x);
      EXPECT_EQ(a.y, b.y);
      EXPECT_EQ(a.vx, b.vx);
      EXPECT_EQ(a.vy, b.vy);
      EXPECT_EQ(a.spin, b.spin);
    }
    // A cycle on 2 threads, the checkpoint resumed on 3.
    Simulation first(params, packing);
    first.set_threads(2);
    int cycles = 0;
    first.set_progress_interval(64);
    first.run([&](const CycleObservables&) {
      if (++cycles == 1) first.request_stop();
    });
    std::unique_ptr<Simulation> resumed = Simulation::restore(first.checkpoint());
    EXPECT_EQ(resumed->threads(), 1);
    resumed->set_threads(3);
    resumed->run();
    expect_same_cycles(serial.result(), resumed->result());
  }
}

}  // namespace
}  // namespace granrheo::engine::detail
