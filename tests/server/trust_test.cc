// What the server refuses to store so that a job's numbers are its own and final: checkpoints
// bound to their job, finished reports only with every cycle row and the summary those rows
// give, acknowledged rows never changed, per-stream report sequence numbers, leases that never
// reached a worker not counted as attempts, a lease message that always fits, and a per-worker
// lease cap.
#include <gtest/gtest.h>

#include <string>

#include "common/message_limits.h"
#include "server/job_queue.h"
#include "server/sqlite.h"
#include "tests/server/grpc_support.h"

namespace granrheo::server {
namespace {

using testing::checkpoint_report;
using testing::cycle_report;
using testing::engine_state_of;
using testing::finished_report;
using testing::heartbeat_report;
using testing::small_sweep;

class Trust : public ::testing::Test {
 protected:
  static constexpr int kLeaseSeconds = 10;
  static constexpr int kMaxUnreported = 3;
  Trust()
      : queue_(dir_.file("g.db"), QueueOptions{kLeaseSeconds, 2, kMaxUnreported},
               [this] { return now_ms_; }) {}

  void advance_seconds(double seconds) { now_ms_ += static_cast<int64_t>(seconds * 1000); }

  std::string refused(const v1::JobReport& report,
                      QueueError::Code code = QueueError::Code::kInvalidArgument) {
    return testing::refusal(queue_, report, code);
  }

  v1::SweepStatus only_sweep_status() { return queue_.list().at(0); }

  testing::ScratchDir dir_;
  int64_t now_ms_ = 1'700'000'000'000;
  JobQueue queue_;
};

void expect_contains(const std::string& text, const std::string& part) {
  EXPECT_NE(text.find(part), std::string::npos) << "\"" << text << "\" lacks \"" << part << "\"";
}

TEST_F(Trust, ACheckpointOfAnotherJobIsRefusedOnUpload) {
  queue_.submit(small_sweep({1.1, 1.2}, {0.01}, 1));
  const auto a = queue_.lease("wa");
  const auto b = queue_.lease("wb");
  ASSERT_NE(a.params_hash(), b.params_hash());
  queue_.report(cycle_report(a, 1));
  queue_.report(cycle_report(b, 1));
  // A's real checkpoint, uploaded under B's lease.
  v1::JobReport moved = checkpoint_report(a, 1, "engine state of A");
  moved.set_job_id(b.job_id());
  moved.set_lease_id(b.lease_id());
  expect_contains(refused(moved), "taken from another job");
  // Bytes that are no CheckpointState, and a CheckpointState that says another cycle.
  v1::JobReport raw = checkpoint_report(b, 1, "x");
  raw.mutable_checkpoint()->set_state("raw engine bytes");
  expect_contains(refused(raw), "not a CheckpointState");
  v1::JobReport other_cycle = checkpoint_report(b, 1, "x");
  other_cycle.mutable_checkpoint()->set_cycles_done(0);
  expect_contains(refused(other_cycle), "holds cycle 1, reported as cycle 0");
  // Nothing was stored: B's next lease starts from scratch.
  advance_seconds(kLeaseSeconds + 1);
  queue_.expire_leases();
  const auto again = queue_.lease("wc", 2);
  const auto again2 = queue_.lease("wc", 2);
  for (const auto& lease : {again, again2}) {
    ASSERT_TRUE(lease.has_job());
    EXPECT_TRUE(lease.checkpoint().empty()) << lease.params().mu();
  }
}

TEST_F(Trust, ACheckpointAheadOfTheStoredCyclesIsRefused) {
  queue_.submit(small_sweep({0.5}, {0.01}, 1, 6));
  const auto lease = queue_.lease("w");
  queue_.report(cycle_report(lease, 1));
  queue_.report(cycle_report(lease, 3));  // cycle 2 missing
  expect_contains(refused(checkpoint_report(lease, 3, "state")),
                  "3 cycles, but only 2 of them are stored");
  queue_.report(cycle_report(lease, 2));
  queue_.report(checkpoint_report(lease, 3, "state"));
}

TEST_F(Trust, FinishedIsAcceptedOnlyWithEveryCycleAndTheSummaryTheyGive) {
  const std::string sweep = queue_.submit(small_sweep({0.5}, {0.01}, 1, 3)).sweep_id;
  const auto lease = queue_.lease("w");
  expect_contains(refused(finished_report(lease, 1.0)),
                  "the job ends after cycle 3, but 0 cycle rows are stored");
  queue_.report(cycle_report(lease, 1));
  queue_.report(cycle_report(lease, 3));
  expect_contains(refused(finished_report(lease, 1.0)), "but 2 cycle rows are stored (last 3)");
  queue_.report(cycle_report(lease, 2));

  auto altered = [&](auto change) {
    v1::JobReport report = finished_report(lease, 1.0);
    change(*report.mutable_finished());
    return refused(report);
  };
  expect_contains(altered([](v1::JobSummary& s) { s.set_storage_modulus(1e300); }),
                  "storage_modulus = 1e+300 is not the last cycle's 1");
  expect_contains(altered([](v1::JobSummary& s) { s.set_loss_modulus(0.2); }), "loss_modulus");
  expect_contains(altered([](v1::JobSummary& s) { s.set_loop_area(7); }), "loop_area");
  expect_contains(altered([](v1::JobSummary& s) { s.set_dr_over_gamma0(0); }), "dr_over_gamma0");
  expect_contains(altered([](v1::JobSummary& s) { s.set_steps(-5); }),
                  "steps = -5, but its cycles took 3000");
  expect_contains(altered([](v1::JobSummary& s) { s.set_early_stopped(true); }),
                  "early_stopped is true with cycles_saved = 0");
  expect_contains(altered([](v1::JobSummary& s) {
                    s.set_early_stopped(true);
                    s.set_cycles_saved(1);
                  }),
                  "the job ends after cycle 2, but 3 cycle rows are stored");
  expect_contains(altered([](v1::JobSummary& s) { s.add_trajectories()->set_particle(0); }),
                  "1 trajectories for 0 trajectory particles");
  EXPECT_EQ(only_sweep_status().jobs_leased(), 1) << "every refusal left the job running";

  queue_.report(finished_report(lease, 1.0));
  EXPECT_EQ(queue_.status(sweep).jobs_done(), 1);
  EXPECT_EQ(queue_.results(sweep).rows(0).storage_modulus().mean(), 1.0);
}

TEST_F(Trust, AnEarlyStoppedJobFinishesWithTheCyclesItRan) {
  const std::string sweep = queue_.submit(small_sweep({0.5}, {0.01}, 1, 10)).sweep_id;
  const auto lease = queue_.lease("w");
  for (int cycle = 1; cycle <= 4; ++cycle) queue_.report(cycle_report(lease, cycle, 2.0));
  queue_.report(finished_report(lease, 2.0, 4));
  EXPECT_EQ(queue_.status(sweep).jobs_done(), 1);
}

TEST_F(Trust, AnAcknowledgedRowIsNeverOverwritten) {
  const std::string sweep = queue_.submit(small_sweep({0.5}, {0.01}, 1)).sweep_id;
  const auto lease = queue_.lease("w");
  queue_.report(cycle_report(lease, 1, 1.0));
  // The identical resend after a lost ack, and a recomputation with another wall time: acked.
  queue_.report(cycle_report(lease, 1, 1.0));
  v1::JobReport recomputed = cycle_report(lease, 1, 1.0);
  recomputed.mutable_cycle()->set_wall_seconds(42.0);
  queue_.report(recomputed);
  // Other values: refused, naming the field and both values.
  expect_contains(refused(cycle_report(lease, 1, 99.0)),
                  "cycle 1 of job " + lease.job_id() +
                      " is already stored with other values: storage_modulus (stored 1, sent 99)");
  v1::JobReport with_msd = cycle_report(lease, 1, 1.0);
  with_msd.mutable_cycle()->set_msd(0.5);
  expect_contains(refused(with_msd), "msd (present in one of them only)");
  // A row stored before dr_robust existed, resent by a newer worker with it: the same row,
  // acknowledged, and the stored one stays as it is.
  v1::JobReport with_dr_robust = cycle_report(lease, 1, 1.0);
  with_dr_robust.mutable_cycle()->set_dr_robust(2e-5);
  queue_.report(with_dr_robust);
  // A row stored with dr_robust must be resent with the same value.
  v1::JobReport second = cycle_report(lease, 2, 1.0);
  second.mutable_cycle()->set_dr_robust(3e-5);
  queue_.report(second);
  v1::JobReport other = second;
  other.mutable_cycle()->set_dr_robust(4e-5);
  expect_contains(refused(other), "dr_robust (stored 3e-05, sent 4e-05)");
  expect_contains(refused(cycle_report(lease, 2, 1.0)), "dr_robust (present in one of them only)");
  v1::CyclesRequest request;
  request.set_sweep_id(sweep);
  request.set_mu(0.5);
  request.set_gamma0(0.01);
  const auto cycles = queue_.cycles(request);
  ASSERT_EQ(cycles.cycles_size(), 2);
  EXPECT_EQ(cycles.cycles(0).storage_modulus(), 1.0);
  EXPECT_EQ(cycles.cycles(0).wall_seconds(), 0.5) << "the first acknowledged row stays";
  EXPECT_FALSE(cycles.cycles(0).has_dr_robust()) << "the first acknowledged row stays";
}

TEST_F(Trust, ALeaseThatNeverReportedIsNoAttemptUntilItKeepsHappening) {
  const std::string sweep = queue_.submit(small_sweep({0.5}, {0.01}, 1)).sweep_id;
  for (int lost = 1; lost < kMaxUnreported; ++lost) {
    const auto lease = queue_.lease("w");
    ASSERT_TRUE(lease.has_job());
    EXPECT_EQ(lease.attempt(), 1) << "lease " << lost;
    advance_seconds(kLeaseSeconds + 1);
    EXPECT_EQ(queue_.expire_leases(), 1);
    EXPECT_EQ(queue_.status(sweep).jobs_queued(), 1);
  }
  // A lease that got a report resets the count and is an attempt.
  const auto reported = queue_.lease("w");
  queue_.report(heartbeat_report(reported));
  advance_seconds(kLeaseSeconds + 1);
  queue_.expire_leases();
  for (int lost = 1; lost <= kMaxUnreported; ++lost) {
    const auto lease = queue_.lease("w");
    ASSERT_TRUE(lease.has_job()) << lost;
    EXPECT_EQ(lease.attempt(), 2);
    advance_seconds(kLeaseSeconds + 1);
    queue_.expire_leases();
  }
  const auto status = queue_.status(sweep);
  EXPECT_EQ(status.jobs_failed(), 1);
  ASSERT_EQ(status.errors_size(), 1);
  expect_contains(status.errors(0), "leased 3 times without a single report");
}

TEST_F(Trust, AStoredCheckpointTooLargeForALeaseIsDroppedNotSentForEver) {
  queue_.submit(small_sweep({0.5}, {0.01}, 1));
  int64_t job_id = 0;
  {
    const auto lease = queue_.lease("w");
    job_id = std::stoll(lease.job_id());
    queue_.report(cycle_report(lease, 1));
    v1::JobReport release;
    release.set_job_id(lease.job_id());
    release.set_lease_id(lease.lease_id());
    release.mutable_release()->set_reason("test");
    queue_.report(release);
  }
  // A checkpoint as large as the message cap, stored by an older server that did not check.
  {
    sqlite::Database other(dir_.file("g.db"));
    sqlite::Statement insert(other,
                             "INSERT INTO checkpoints (job_id, cycles_done, state, stored_unix_ms) "
                             "VALUES (?, 1, ?, 0)");
    insert.bind(1, job_id).bind_blob(2, std::string(common::kMaxMessageBytes, 'c'));
    insert.run();
  }
  const auto lease = queue_.lease("w");
  ASSERT_TRUE(lease.has_job());
  EXPECT_TRUE(lease.checkpoint().empty());
  EXPECT_LE(lease.ByteSizeLong(), static_cast<size_t>(common::kMaxMessageBytes));
  sqlite::Database other(dir_.file("g.db"));
  sqlite::Statement left(other, "SELECT count(*) FROM checkpoints");
  ASSERT_TRUE(left.step());
  EXPECT_EQ(left.column_int(0), 0) << "the unsendable checkpoint was deleted";
  // And an upload that large is refused in the first place.
  expect_contains(refused(checkpoint_report(lease, 1, std::string(common::kMaxMessageBytes, 'c'))),
                  "would not fit in the lease that hands it out again");
}

TEST_F(Trust, AWorkerHoldsAtMostAsManyLeasesAsItHasSlots) {
  queue_.submit(small_sweep({0.1, 0.2, 0.3, 0.4}, {0.01}, 1, 1));
  const auto first = queue_.lease("w", 2);
  const auto second = queue_.lease("w", 2);
  ASSERT_TRUE(first.has_job() && second.has_job());
  try {
    queue_.lease("w", 2);
    ADD_FAILURE() << "a third lease for a two-slot worker";
  } catch (const QueueError& error) {
    EXPECT_EQ(error.code(), QueueError::Code::kResourceExhausted);
    expect_contains(error.what(), "worker 'w' already holds 2 lease(s)");
  }
  EXPECT_TRUE(queue_.lease("other").has_job()) << "other workers are not held back";
  testing::report_all_cycles_and_finish(queue_, first, 1.0);
  EXPECT_TRUE(queue_.lease("w", 2).has_job()) << "a finished job frees its slot";
}

// Over the wire: report sequence numbers count 1, 2, 3 ... on each stream.
TEST(TrustOverLoopback, AReportOutOfSequenceEndsTheStream) {
  testing::ScratchDir dir;
  Server server(testing::loopback_options(dir));
  server.start();
  testing::TestClient client(server.port());
  const std::string sweep = client.submit(small_sweep({0.5}, {0.01}, 1));
  const auto lease = client.lease("w");
  auto context = testing::context_with(testing::kWorkerToken);
  auto stream = client.workers->Report(context.get());
  v1::JobReport report = cycle_report(lease, 1);
  report.set_sequence(1);
  v1::ReportAck ack;
  ASSERT_TRUE(stream->Write(report) && stream->Read(&ack));
  report = cycle_report(lease, 2);
  report.set_sequence(3);
  stream->Write(report);
  EXPECT_FALSE(stream->Read(&ack));
  const grpc::Status status = stream->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  expect_contains(status.error_message(), "report.sequence: must be 2 on this stream, got 3");
  EXPECT_EQ(client.cycles(sweep, 0.5, 0.01, 0).cycles_size(), 1) << "cycle 2 was not stored";
}

}  // namespace
}  // namespace granrheo::server
