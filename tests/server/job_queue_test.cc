// The job life without a network: leases and their expiry, attempts, release, late reports,
// priorities, identical jobs shared across sweeps, cancellation, progress.
#include "server/job_queue.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <set>
#include <thread>
#include <tuple>

#include "server/sqlite.h"
#include "server/validation.h"
#include "tests/server/test_support.h"

namespace granrheo::server {
namespace {

using testing::checkpoint_report;
using testing::cycle_report;
using testing::engine_state_of;
using testing::finished_report;
using testing::heartbeat_report;
using testing::small_sweep;

// The worker's report that the leased job diverged.
v1::JobReport failure_report(const v1::LeaseResponse& lease, const std::string& message) {
  v1::JobReport report;
  report.set_job_id(lease.job_id());
  report.set_lease_id(lease.lease_id());
  report.mutable_failed()->set_reason("diverged");
  report.mutable_failed()->set_message(message);
  return report;
}

class JobQueueTest : public ::testing::Test {
 protected:
  static constexpr int kLeaseSeconds = 10;
  JobQueueTest()
      : queue_(dir_.file("g.db"), QueueOptions{kLeaseSeconds, 2}, [this] { return now_ms_; }) {}

  void advance_seconds(double seconds) { now_ms_ += static_cast<int64_t>(seconds * 1000); }

  std::string refused(const v1::JobReport& report, QueueError::Code code) {
    return testing::refusal(queue_, report, code);
  }

  testing::ScratchDir dir_;
  int64_t now_ms_ = 1'700'000'000'000;
  JobQueue queue_;
};

TEST_F(JobQueueTest, SubmitExpandsTheGridIntoQueuedJobs) {
  const auto outcome = queue_.submit(small_sweep({0.1, 1.0}, {1e-3, 1e-2, 0.04}, 2));
  EXPECT_EQ(outcome.jobs, 12);
  EXPECT_EQ(outcome.jobs_shared, 0);
  const auto status = queue_.status(outcome.sweep_id);
  EXPECT_EQ(status.jobs_total(), 12);
  EXPECT_EQ(status.jobs_queued(), 12);
  EXPECT_EQ(status.cycles_total(), 36);
  EXPECT_FALSE(status.finished());
  EXPECT_EQ(status.spec().mu_size(), 2);
}

TEST_F(JobQueueTest, LeaseCarriesCompleteParametersWithDefaultsFilled) {
  queue_.submit(small_sweep({0.5}, {0.01}, 1));
  const auto lease = queue_.lease("w1");
  ASSERT_TRUE(lease.has_job());
  EXPECT_EQ(lease.attempt(), 1);
  EXPECT_EQ(lease.params().mu(), 0.5);
  EXPECT_EQ(lease.params().seed(), 1u);
  EXPECT_TRUE(lease.params().protocol().has_phi());
  EXPECT_EQ(lease.params().protocol().phi(), 0.87);
  EXPECT_EQ(lease.params().protocol().contact_law(), v1::CONTACT_LAW_PAPER);
  EXPECT_TRUE(lease.checkpoint().empty());
  EXPECT_FALSE(queue_.lease("w2").has_job()) << "one job, already leased";
}

TEST_F(JobQueueTest, ReportsRenewTheLeaseAndFinishTheJob) {
  const auto sweep = queue_.submit(small_sweep({0.5}, {0.01}, 1)).sweep_id;
  const auto lease = queue_.lease("w1");
  advance_seconds(8);
  const auto ack = queue_.report(cycle_report(lease, 1));
  EXPECT_EQ(ack.lease_expiry_unix_ms(), now_ms_ + kLeaseSeconds * 1000);
  advance_seconds(8);  // 16 s after the lease, but 8 s after the renewal
  queue_.report(cycle_report(lease, 2));
  queue_.report(cycle_report(lease, 3));
  EXPECT_EQ(queue_.status(sweep).cycles_done(), 3);
  queue_.report(finished_report(lease, 1.0));
  const auto status = queue_.status(sweep);
  EXPECT_EQ(status.jobs_done(), 1);
  EXPECT_TRUE(status.finished());
}

TEST_F(JobQueueTest, ExpiredLeaseIsRequeuedAndItsLateReportsRefusedAndNotStored) {
  const auto sweep = queue_.submit(small_sweep({0.5}, {0.01}, 1)).sweep_id;
  const auto first = queue_.lease("w1");
  queue_.report(cycle_report(first, 1, 5.0));
  advance_seconds(kLeaseSeconds + 1);
  EXPECT_EQ(queue_.expire_leases(), 1);
  EXPECT_EQ(queue_.status(sweep).jobs_queued(), 1);
  const auto second = queue_.lease("w2");
  ASSERT_TRUE(second.has_job());
  EXPECT_EQ(second.job_id(), first.job_id());
  EXPECT_EQ(second.attempt(), 2);
  EXPECT_NE(second.lease_id(), first.lease_id());
  // The first worker comes back: refused, and its values do not overwrite anything.
  const std::string message =
      refused(cycle_report(first, 2, 99.0), QueueError::Code::kFailedPrecondition);
  EXPECT_NE(message.find("no longer held"), std::string::npos) << message;
  refused(finished_report(first, 99.0), QueueError::Code::kFailedPrecondition);
  queue_.report(cycle_report(second, 1, 5.0));
  queue_.report(cycle_report(second, 2, 6.0));
  queue_.report(cycle_report(second, 3, 7.0));
  queue_.report(finished_report(second, 7.0));
  v1::CyclesRequest request;
  request.set_sweep_id(sweep);
  request.set_mu(0.5);
  request.set_gamma0(0.01);
  const auto cycles = queue_.cycles(request);
  ASSERT_EQ(cycles.cycles_size(), 3);
  EXPECT_EQ(cycles.cycles(1).storage_modulus(), 6.0) << "the late report's 99 was not stored";
  EXPECT_EQ(queue_.results(sweep).rows(0).storage_modulus().mean(), 7.0);
}

TEST_F(JobQueueTest, AReportArrivingAfterExpiryBeforeTheSweeperIsRefused) {
  queue_.submit(small_sweep({0.5}, {0.01}, 1));
  const auto lease = queue_.lease("w1");
  advance_seconds(kLeaseSeconds + 1);
  refused(cycle_report(lease, 1), QueueError::Code::kFailedPrecondition);
  EXPECT_EQ(queue_.stored_cycle_count(), 0);
  EXPECT_TRUE(queue_.lease("w2").has_job()) << "the refused lease was requeued at once";
}

TEST_F(JobQueueTest, JobFailsAfterMaxAttemptsWithTheLastErrorKept) {
  const auto sweep = queue_.submit(small_sweep({0.5}, {0.01}, 1)).sweep_id;
  for (int attempt = 1; attempt <= 2; ++attempt) {
    // (Not "w" + to_string(): GCC 12 warns falsely on that concatenation, -Wrestrict.)
    const auto lease = queue_.lease(std::string("worker-").append(std::to_string(attempt)));
    ASSERT_TRUE(lease.has_job()) << attempt;
    EXPECT_EQ(lease.attempt(), attempt);
    queue_.report(heartbeat_report(lease));  // the worker got the lease, then died
    advance_seconds(kLeaseSeconds + 1);
    queue_.expire_leases();
  }
  EXPECT_FALSE(queue_.lease("w3").has_job());
  const auto status = queue_.status(sweep);
  EXPECT_EQ(status.jobs_failed(), 1);
  EXPECT_TRUE(status.finished());
  ASSERT_EQ(status.errors_size(), 1);
  EXPECT_NE(status.errors(0).find("lease expired 2 times"), std::string::npos) << status.errors(0);
  EXPECT_NE(status.errors(0).find("worker-2"), std::string::npos) << status.errors(0);
}

TEST_F(JobQueueTest, FailureReportFailsTheJobWithItsReason) {
  const auto sweep = queue_.submit(small_sweep({0.5}, {0.01}, 1)).sweep_id;
  const auto lease = queue_.lease("w1");
  queue_.report(failure_report(lease, "blew up at step 41230"));
  const auto status = queue_.status(sweep);
  EXPECT_EQ(status.jobs_failed(), 1);
  EXPECT_EQ(status.errors(0), "mu=0.5 gamma0=0.01 sample=0: diverged: blew up at step 41230");
  EXPECT_EQ(queue_.results(sweep).rows(0).failed_samples(), 1);
}

TEST_F(JobQueueTest, AFailedJobOfAnOmegaScanIsNamedWithItsOmega) {
  auto spec = small_sweep({0.5}, {0.01}, 1);
  spec.add_omega(1e-2);
  spec.add_omega(1e-1);
  const auto sweep = queue_.submit(spec).sweep_id;
  const auto lease = queue_.lease("w1");
  queue_.report(failure_report(lease, "at step 7"));
  const auto status = queue_.status(sweep);
  ASSERT_EQ(status.errors_size(), 1);
  EXPECT_EQ(status.errors(0),
            "omega=" + std::string(lease.params().protocol().omega() == 1e-2 ? "0.01" : "0.1") +
                " mu=0.5 gamma0=0.01 sample=0: diverged: at step 7");
}

TEST_F(JobQueueTest, ReleaseRequeuesAtOnceWithoutCountingAnAttemptAndKeepsTheCheckpoint) {
  queue_.submit(small_sweep({0.5}, {0.01}, 1));
  const auto first = queue_.lease("w1");
  queue_.report(cycle_report(first, 1));
  queue_.report(checkpoint_report(first, 1, "engine state after cycle 1"));
  v1::JobReport release;
  release.set_job_id(first.job_id());
  release.set_lease_id(first.lease_id());
  release.mutable_release()->set_reason("SIGTERM");
  queue_.report(release);
  const auto second = queue_.lease("w2");
  ASSERT_TRUE(second.has_job());
  EXPECT_EQ(second.attempt(), 1) << "a release is not a failed attempt";
  EXPECT_EQ(engine_state_of(second), "engine state after cycle 1");
  EXPECT_EQ(second.checkpoint_cycle(), 1);
  refused(cycle_report(first, 2), QueueError::Code::kFailedPrecondition);
}

TEST_F(JobQueueTest, RequeuedJobCarriesTheLatestCheckpoint) {
  queue_.submit(small_sweep({0.5}, {0.01}, 1));
  const auto first = queue_.lease("w1");
  for (int cycle = 1; cycle <= 2; ++cycle) {
    queue_.report(cycle_report(first, cycle));
    queue_.report(checkpoint_report(first, cycle, "state " + std::to_string(cycle)));
  }
  advance_seconds(kLeaseSeconds + 1);
  const auto second = queue_.lease("w2");
  EXPECT_EQ(engine_state_of(second), "state 2");
  EXPECT_EQ(second.checkpoint_cycle(), 2);
}

TEST_F(JobQueueTest, HigherPrioritySweepsRunFirstThenOlderJobs) {
  auto low = small_sweep({0.1}, {0.01}, 2);
  low.set_priority(0);
  auto high = small_sweep({0.2}, {0.01}, 1);
  high.set_priority(5);
  queue_.submit(low);
  advance_seconds(1);
  queue_.submit(high);
  EXPECT_EQ(queue_.lease("w", 3).params().mu(), 0.2);
  const auto second = queue_.lease("w", 3);
  const auto third = queue_.lease("w", 3);
  EXPECT_EQ(second.params().mu(), 0.1);
  EXPECT_EQ(second.params().seed(), 1u) << "older (first-created) job first";
  EXPECT_EQ(third.params().seed(), 2u);
}

TEST_F(JobQueueTest, IdenticalJobsAreSharedAcrossSweepsAndComputedOnce) {
  const auto first = queue_.submit(small_sweep({0.1, 0.5}, {0.01}, 1));
  // The second sweep spells the defaults out: still the same jobs.
  auto spec = small_sweep({0.5, 1.0}, {0.01}, 1);
  spec.mutable_protocol()->set_phi(0.87);
  spec.mutable_protocol()->set_contact_law(v1::CONTACT_LAW_PAPER);
  const auto second = queue_.submit(spec);
  EXPECT_EQ(second.jobs, 2);
  EXPECT_EQ(second.jobs_shared, 1);
  std::set<std::string> leased;
  while (true) {
    const auto lease = queue_.lease("w");
    if (!lease.has_job()) break;
    EXPECT_TRUE(leased.insert(lease.job_id()).second);
    testing::report_all_cycles_and_finish(queue_, lease, lease.params().mu());
  }
  EXPECT_EQ(leased.size(), 3u) << "mu = 0.5 is computed once for both sweeps";
  EXPECT_TRUE(queue_.status(first.sweep_id).finished());
  const auto results = queue_.results(second.sweep_id);
  ASSERT_EQ(results.rows_size(), 2);
  EXPECT_EQ(results.rows(0).storage_modulus().mean(), 0.5);
  EXPECT_TRUE(results.complete());
}

TEST_F(JobQueueTest, DifferentSeedsOrProtocolsAreDifferentJobs) {
  queue_.submit(small_sweep({0.5}, {0.01}, 2));
  auto spec = small_sweep({0.5}, {0.01}, 2);
  spec.set_base_seed(2);  // seeds 2, 3: shares seed 2 only
  EXPECT_EQ(queue_.submit(spec).jobs_shared, 1);
  spec.mutable_protocol()->set_omega(1e-3);
  EXPECT_EQ(queue_.submit(spec).jobs_shared, 0);
}

TEST_F(JobQueueTest, OmegaAndPhiListsExpandIntoOneJobPerGridPointWithThatProtocol) {
  auto spec = small_sweep({0.5}, {0.01}, 2);
  spec.add_omega(1e-2);
  spec.add_omega(1e-1);
  spec.add_phi(0.85);
  spec.add_phi(0.87);
  spec.add_phi(0.89);
  const auto outcome = queue_.submit(spec);
  EXPECT_EQ(outcome.jobs, 12);
  EXPECT_EQ(outcome.jobs_shared, 0);
  std::set<std::tuple<double, double, uint64_t>> seen;
  while (true) {
    const auto lease = queue_.lease("w", 100);
    if (!lease.has_job()) break;
    const v1::Protocol& protocol = lease.params().protocol();
    EXPECT_TRUE(seen.insert({protocol.omega(), protocol.phi(), lease.params().seed()}).second);
    EXPECT_EQ(protocol.n_particles(), 16) << "the rest of the protocol is the sweep's";
    queue_.report(testing::heartbeat_report(lease));
  }
  std::set<std::tuple<double, double, uint64_t>> expected;
  for (double omega : {1e-2, 1e-1}) {
    for (double phi : {0.85, 0.87, 0.89}) {
      for (uint64_t seed : {1, 2}) expected.insert({omega, phi, seed});
    }
  }
  EXPECT_EQ(seen, expected);
}

TEST_F(JobQueueTest, AOneValueAxisIsTheSameJobAsTheProtocolFieldWithAnUnchangedHash) {
  // The old way: omega and phi in the protocol (or left to their defaults).
  auto old_way = small_sweep({0.5}, {0.01}, 1);
  old_way.mutable_protocol()->set_omega(1e-2);
  queue_.submit(old_way);
  const auto lease = queue_.lease("w");
  ASSERT_TRUE(lease.has_job());
  // Its hash is the canonical protocol's, as before the axes existed.
  v1::JobParams params;
  *params.mutable_protocol() = contract::canonical_protocol(old_way.protocol());
  params.set_mu(0.5);
  params.set_gamma0(0.01);
  params.set_seed(1);
  EXPECT_EQ(lease.params_hash(), canonical_hash(params));
  // The new way: the same values as one-entry lists, or among several.
  auto new_way = small_sweep({0.5}, {0.01}, 1);
  new_way.add_omega(1e-2);
  new_way.add_phi(0.87);
  EXPECT_EQ(queue_.submit(new_way).jobs_shared, 1);
  auto scan = small_sweep({0.5}, {0.01}, 1);
  scan.add_omega(1e-1);
  scan.add_omega(1e-2);
  const auto outcome = queue_.submit(scan);
  EXPECT_EQ(outcome.jobs, 2);
  EXPECT_EQ(outcome.jobs_shared, 1) << "omega = 1e-2 at the default phi is the old job";
}

TEST_F(JobQueueTest, ResultsHaveARowPerOmegaWithGPrimeOverG0FromTheSameOmega) {
  auto spec = small_sweep({0.5}, {1e-4, 0.01}, 1);
  spec.add_omega(1e-2);
  spec.add_omega(1e-1);
  const auto sweep = queue_.submit(spec).sweep_id;
  // G' = 10 omega at gamma0 = 1e-4 and 3 omega at 0.01: G'/G'_0 = 0.3 at each omega, but
  // 3 or 0.03 if paired with the other omega's G'_0.
  while (true) {
    const auto lease = queue_.lease("w");
    if (!lease.has_job()) break;
    const double omega = lease.params().protocol().omega();
    testing::report_all_cycles_and_finish(queue_, lease,
                                          (lease.params().gamma0() == 1e-4 ? 10 : 3) * omega);
  }
  const auto results = queue_.results(sweep);
  ASSERT_EQ(results.rows_size(), 4);
  const double omegas[] = {1e-2, 1e-2, 1e-1, 1e-1};
  const double gamma0s[] = {1e-4, 0.01, 1e-4, 0.01};
  for (int i = 0; i < 4; ++i) {
    const v1::ResultRow& row = results.rows(i);
    EXPECT_EQ(row.omega(), omegas[i]) << i;
    EXPECT_EQ(row.phi(), 0.87) << i << ": the protocol's phi";
    EXPECT_EQ(row.gamma0(), gamma0s[i]) << i;
    EXPECT_EQ(row.samples(), 1) << i;
    EXPECT_DOUBLE_EQ(row.storage_modulus().mean(), (i % 2 == 0 ? 10 : 3) * omegas[i]) << i;
    ASSERT_TRUE(row.has_storage_ratio()) << i;
    EXPECT_DOUBLE_EQ(row.storage_ratio().mean(), i % 2 == 0 ? 1.0 : 0.3) << i;
  }
}

TEST_F(JobQueueTest, CyclesOfASweepWithSeveralOmegasNeedTheOmega) {
  auto spec = small_sweep({0.5}, {0.01}, 1);
  spec.add_omega(1e-2);
  spec.add_omega(1e-1);
  const auto sweep = queue_.submit(spec).sweep_id;
  std::map<double, std::string> job_of_omega;
  while (true) {
    const auto lease = queue_.lease("w", 100);
    if (!lease.has_job()) break;
    job_of_omega[lease.params().protocol().omega()] = lease.job_id();
    queue_.report(heartbeat_report(lease));
  }
  v1::CyclesRequest request;
  request.set_sweep_id(sweep);
  request.set_mu(0.5);
  request.set_gamma0(0.01);
  try {
    queue_.cycles(request);
    ADD_FAILURE() << "an ambiguous request was answered";
  } catch (const QueueError& error) {
    EXPECT_EQ(error.code(), QueueError::Code::kInvalidArgument);
    EXPECT_EQ(std::string(error.what()),
              "omega: is required: the sweep has 2 jobs at this mu, gamma0 and sample, one per "
              "omega of its omega list (0.01, 0.1)");
  }
  for (const auto& [omega, job] : job_of_omega) {
    request.set_omega(omega);
    EXPECT_EQ(queue_.cycles(request).job_id(), job) << omega;
    v1::TrajectoriesRequest trajectories;
    trajectories.set_sweep_id(sweep);
    trajectories.set_mu(0.5);
    trajectories.set_gamma0(0.01);
    trajectories.set_omega(omega);
    EXPECT_NO_THROW(queue_.trajectories(trajectories));
  }
  request.set_omega(1e-3);
  try {
    queue_.cycles(request);
    ADD_FAILURE() << "a job at an omega the sweep does not have was answered";
  } catch (const QueueError& error) {
    EXPECT_EQ(error.code(), QueueError::Code::kNotFound);
    EXPECT_NE(std::string(error.what()).find("omega=0.001"), std::string::npos) << error.what();
  }
}

TEST_F(JobQueueTest, CancelStopsUnsharedJobsAndTellsTheLeaseHolder) {
  const auto sweep = queue_.submit(small_sweep({0.1, 0.2}, {0.01}, 1)).sweep_id;
  const auto lease = queue_.lease("w1");
  EXPECT_EQ(queue_.cancel(sweep), 2);
  const auto ack = queue_.report(cycle_report(lease, 1));
  EXPECT_TRUE(ack.cancelled());
  EXPECT_EQ(queue_.stored_cycle_count(), 0) << "a cancelled job's report is not stored";
  EXPECT_FALSE(queue_.lease("w2").has_job());
  const auto status = queue_.status(sweep);
  EXPECT_EQ(status.jobs_cancelled(), 2);
  EXPECT_TRUE(status.finished());
  EXPECT_EQ(queue_.cancel(sweep), 0) << "cancelling twice changes nothing";
}

TEST_F(JobQueueTest, CancelKeepsJobsAnotherLiveSweepShares) {
  const auto first = queue_.submit(small_sweep({0.1, 0.2}, {0.01}, 1)).sweep_id;
  const auto second = queue_.submit(small_sweep({0.2}, {0.01}, 1)).sweep_id;
  EXPECT_EQ(queue_.cancel(first), 1);
  const auto lease = queue_.lease("w1");
  ASSERT_TRUE(lease.has_job());
  EXPECT_EQ(lease.params().mu(), 0.2);
  EXPECT_FALSE(queue_.lease("w2").has_job());
  EXPECT_TRUE(queue_.status(first).finished()) << "a cancelled sweep waits for nothing";
  EXPECT_FALSE(queue_.status(second).finished());
}

TEST_F(JobQueueTest, ResubmittingACancelledJobQueuesItAgain) {
  const auto first = queue_.submit(small_sweep({0.1}, {0.01}, 1)).sweep_id;
  queue_.cancel(first);
  const auto second = queue_.submit(small_sweep({0.1}, {0.01}, 1));
  EXPECT_EQ(second.jobs_shared, 1);
  EXPECT_TRUE(queue_.lease("w").has_job());
}

// ListJobs: one entry per job in job id order with its grid point, sample, seed, state,
// attempts, the lease holder (only while leased), cycles done, last change and last error.
TEST_F(JobQueueTest, ListJobsShowsEachJobsStateHolderProgressAndError) {
  const auto sweep = queue_.submit(small_sweep({0.1, 0.2}, {0.01}, 2, 3)).sweep_id;
  const int64_t submitted = now_ms_;
  const auto first = queue_.lease("w1");
  advance_seconds(2);
  queue_.report(cycle_report(first, 1));
  queue_.report(cycle_report(first, 2));
  const int64_t reported = now_ms_;
  advance_seconds(1);
  const auto second = queue_.lease("w2");
  queue_.report(failure_report(second, "diverged at cycle 1"));
  const auto third = queue_.lease("w3");
  testing::report_all_cycles_and_finish(queue_, third, 1.0);

  const v1::ListJobsResponse listed = queue_.list_jobs(sweep);
  EXPECT_EQ(listed.sweep_id(), sweep);
  ASSERT_EQ(listed.jobs_size(), 4);
  // Jobs expand mu-major, then gamma0, then sample (seeds 1, 2).
  const double mus[] = {0.1, 0.1, 0.2, 0.2};
  for (int i = 0; i < 4; ++i) {
    const v1::JobInfo& job = listed.jobs(i);
    SCOPED_TRACE(i);
    EXPECT_EQ(job.mu(), mus[i]);
    EXPECT_EQ(job.gamma0(), 0.01);
    EXPECT_EQ(job.sample(), i % 2);
    EXPECT_EQ(job.seed(), static_cast<uint64_t>(1 + i % 2));
    EXPECT_EQ(job.phi(), 0.87);
    EXPECT_EQ(job.cycles_total(), 3);
  }
  EXPECT_EQ(listed.jobs(0).job_id(), first.job_id());
  EXPECT_EQ(listed.jobs(0).state(), v1::LEASED);
  EXPECT_EQ(listed.jobs(0).worker_id(), "w1");
  EXPECT_EQ(listed.jobs(0).attempts(), 1);
  EXPECT_EQ(listed.jobs(0).cycles_done(), 2);
  EXPECT_EQ(listed.jobs(0).updated_unix_ms(), reported);
  EXPECT_EQ(listed.jobs(1).state(), v1::FAILED);
  EXPECT_EQ(listed.jobs(1).worker_id(), "") << "no lease is held after a failure";
  EXPECT_EQ(listed.jobs(1).error(), "diverged: diverged at cycle 1");
  EXPECT_EQ(listed.jobs(2).state(), v1::DONE);
  EXPECT_EQ(listed.jobs(2).cycles_done(), 3);
  EXPECT_EQ(listed.jobs(3).state(), v1::QUEUED);
  EXPECT_EQ(listed.jobs(3).attempts(), 0);
  EXPECT_EQ(listed.jobs(3).cycles_done(), 0);
  EXPECT_EQ(listed.jobs(3).updated_unix_ms(), submitted);
}

// A cancelled sweep lists its unfinished jobs as cancelled (as its status counts them), even
// a job that a sweep sharing it keeps queued.
TEST_F(JobQueueTest, ListJobsOfACancelledSweepShowsItsUnfinishedJobsCancelled) {
  const auto first = queue_.submit(small_sweep({0.1, 0.2}, {0.01}, 1)).sweep_id;
  const auto second = queue_.submit(small_sweep({0.2}, {0.01}, 1)).sweep_id;
  queue_.cancel(first);
  const v1::ListJobsResponse cancelled = queue_.list_jobs(first);
  ASSERT_EQ(cancelled.jobs_size(), 2);
  EXPECT_EQ(cancelled.jobs(0).state(), v1::CANCELLED);
  EXPECT_EQ(cancelled.jobs(1).state(), v1::CANCELLED);
  const v1::ListJobsResponse live = queue_.list_jobs(second);
  ASSERT_EQ(live.jobs_size(), 1);
  EXPECT_EQ(live.jobs(0).state(), v1::QUEUED);
  EXPECT_EQ(live.jobs(0).job_id(), cancelled.jobs(1).job_id()) << "one shared job";
}

// A sweep is named by its id, a unique prefix of it or its name in every call that takes one;
// the resolved sweep's full id comes back.
TEST_F(JobQueueTest, ASweepIsFoundByItsIdAUniqueIdPrefixOrItsName) {
  auto spec = small_sweep({0.1}, {0.01}, 1);
  spec.set_name("mu scan, run 2");
  const std::string id = queue_.submit(spec).sweep_id;
  spec.set_name("other");
  const std::string other = queue_.submit(spec).sweep_id;
  size_t common = 0;
  while (id[common] == other[common]) ++common;
  const std::string prefix = id.substr(0, common + 1);  // unique: the ids differ there
  for (const std::string& reference : {id, prefix, std::string("mu scan, run 2")}) {
    SCOPED_TRACE(reference);
    EXPECT_EQ(queue_.status(reference).sweep_id(), id);
    EXPECT_EQ(queue_.results(reference).sweep_id(), id);
    EXPECT_EQ(queue_.list_jobs(reference).sweep_id(), id);
    v1::CyclesRequest cycles;
    cycles.set_sweep_id(reference);
    cycles.set_mu(0.1);
    cycles.set_gamma0(0.01);
    EXPECT_EQ(queue_.cycles(cycles).job_id(), queue_.list_jobs(id).jobs(0).job_id());
  }
  EXPECT_EQ(queue_.cancel(prefix), 0) << "the job is shared with the other sweep";
  EXPECT_TRUE(queue_.status(id).finished()) << "cancelled through its prefix";
  EXPECT_FALSE(queue_.status(other).finished());
}

// A name two sweeps share, or a prefix of two ids, is refused listing both; a full id wins
// over a name or prefix that matches others; an unknown reference is not found.
TEST_F(JobQueueTest, AnAmbiguousSweepReferenceIsRefusedListingTheCandidates) {
  auto spec = small_sweep({0.1}, {0.01}, 1);
  spec.set_name("twin");
  const std::string first = queue_.submit(spec).sweep_id;
  const std::string second = queue_.submit(spec).sweep_id;
  auto refusal = [&](const std::string& reference) -> std::string {
    try {
      queue_.status(reference);
    } catch (const QueueError& error) {
      EXPECT_EQ(error.code(), QueueError::Code::kInvalidArgument) << error.what();
      return error.what();
    }
    ADD_FAILURE() << reference << " was resolved";
    return "";
  };
  const std::string twin = refusal("twin");
  EXPECT_NE(twin.find("'twin' is ambiguous"), std::string::npos) << twin;
  EXPECT_NE(twin.find(first + " (name 'twin')"), std::string::npos) << twin;
  EXPECT_NE(twin.find(second + " (name 'twin')"), std::string::npos) << twin;

  // Sixteen more sweeps: among 18 ids of hex digits two share a first character.
  std::map<char, std::vector<std::string>> by_first;
  by_first[first[0]].push_back(first);
  by_first[second[0]].push_back(second);
  spec.set_name("many");
  for (int i = 0; i < 16; ++i) {
    const std::string id = queue_.submit(spec).sweep_id;
    by_first[id[0]].push_back(id);
  }
  auto shared = std::find_if(by_first.begin(), by_first.end(),
                             [](const auto& entry) { return entry.second.size() >= 2; });
  ASSERT_NE(shared, by_first.end());
  const std::string prefix(1, shared->first);
  const std::string ambiguous = refusal(prefix);
  for (const std::string& id : shared->second) {
    EXPECT_NE(ambiguous.find(id), std::string::npos) << ambiguous;
  }
  EXPECT_EQ(queue_.status(shared->second[1]).sweep_id(), shared->second[1]);

  // A sweep named like another's full id: the id wins.
  spec.set_name(first);
  queue_.submit(spec);
  EXPECT_EQ(queue_.status(first).sweep_id(), first);
  try {
    queue_.status("no such sweep");
    ADD_FAILURE() << "an unknown sweep was found";
  } catch (const QueueError& error) {
    EXPECT_EQ(error.code(), QueueError::Code::kNotFound);
    EXPECT_EQ(std::string(error.what()),
              "no sweep 'no such sweep' (no sweep has that id, name or id prefix)");
  }
}

// A sweep's status names the workers holding its jobs, each with the jobs it holds and its
// last contact (lease call or report); the list of all workers also has those holding none.
TEST_F(JobQueueTest, StatusNamesTheWorkersHoldingTheSweepsJobsAndTheirLastContact) {
  const auto first = queue_.submit(small_sweep({0.1, 0.2}, {0.01}, 1)).sweep_id;
  const auto second = queue_.submit(small_sweep({0.3}, {0.01}, 1)).sweep_id;
  const int64_t start = now_ms_;
  const auto lease1 = queue_.lease("w1");
  advance_seconds(1);
  const auto lease2 = queue_.lease("w2");
  advance_seconds(1);
  const auto lease3 = queue_.lease("w3");
  advance_seconds(1);
  queue_.report(cycle_report(lease1, 1));
  advance_seconds(1);
  EXPECT_FALSE(queue_.lease("idle").has_job());

  const v1::SweepStatus status = queue_.status_with_workers(first);
  ASSERT_EQ(status.workers_size(), 2);
  EXPECT_EQ(status.workers(0).worker_id(), "w1");
  ASSERT_EQ(status.workers(0).job_ids_size(), 1);
  EXPECT_EQ(status.workers(0).job_ids(0), lease1.job_id());
  EXPECT_EQ(status.workers(0).last_contact_unix_ms(), start + 3000) << "its report";
  EXPECT_EQ(status.workers(1).worker_id(), "w2");
  EXPECT_EQ(status.workers(1).last_contact_unix_ms(), start + 1000) << "its lease";
  const v1::SweepStatus other = queue_.status_with_workers(second);
  ASSERT_EQ(other.workers_size(), 1);
  EXPECT_EQ(other.workers(0).worker_id(), "w3");
  EXPECT_EQ(other.workers(0).job_ids(0), lease3.job_id());
  EXPECT_EQ(queue_.status(first).workers_size(), 0) << "Watch's status carries none";

  std::map<std::string, int> listed;  // sweep id -> workers (both sweeps share a creation time)
  for (const v1::SweepStatus& sweep : queue_.list())
    listed[sweep.sweep_id()] = sweep.workers_size();
  EXPECT_EQ(listed, (std::map<std::string, int>{{first, 2}, {second, 1}}));
  const std::vector<v1::WorkerInfo> all = queue_.workers();
  ASSERT_EQ(all.size(), 4u);
  EXPECT_EQ(all[0].worker_id(), "idle");
  EXPECT_EQ(all[0].job_ids_size(), 0);
  EXPECT_EQ(all[0].last_contact_unix_ms(), start + 4000);
  EXPECT_EQ(all[1].worker_id(), "w1");

  // Once its jobs' leases end, the sweep has no worker, though the workers stay known.
  queue_.report(failure_report(lease1, "diverged"));
  queue_.report(failure_report(lease2, "diverged"));
  EXPECT_EQ(queue_.status_with_workers(first).workers_size(), 0);
  EXPECT_EQ(queue_.workers().size(), 4u);
  EXPECT_EQ(queue_.workers()[2].job_ids_size(), 0) << "w2 holds nothing now";
}

TEST_F(JobQueueTest, CycleOutsideTheJobIsInvalid) {
  queue_.submit(small_sweep({0.1}, {0.01}, 1, 3));
  const auto lease = queue_.lease("w");
  refused(cycle_report(lease, 4), QueueError::Code::kInvalidArgument);
  refused(cycle_report(lease, 0), QueueError::Code::kInvalidArgument);
  EXPECT_EQ(queue_.stored_cycle_count(), 0);
}

TEST_F(JobQueueTest, UnknownSweepsAndJobsAreNotFound) {
  auto expect_not_found = [](const std::function<void()>& call) {
    try {
      call();
      ADD_FAILURE() << "no QueueError";
    } catch (const QueueError& error) {
      EXPECT_EQ(error.code(), QueueError::Code::kNotFound) << error.what();
    }
  };
  expect_not_found([&] { queue_.status("nope"); });
  expect_not_found([&] { queue_.cancel("nope"); });
  expect_not_found([&] { queue_.list_jobs("nope"); });
  v1::JobReport report;
  report.set_job_id("12345");
  report.set_lease_id("x");
  refused(report, QueueError::Code::kNotFound);
  report.set_job_id("not-a-number");
  refused(report, QueueError::Code::kNotFound);
}

TEST_F(JobQueueTest, EtaComesFromTheObservedCycleRate) {
  const auto sweep = queue_.submit(small_sweep({0.1}, {0.01}, 1, 10)).sweep_id;
  EXPECT_LT(queue_.status(sweep).eta_seconds(), 0) << "no rate observed yet";
  const auto lease = queue_.lease("w");
  for (int cycle = 1; cycle <= 5; ++cycle) {
    queue_.report(cycle_report(lease, cycle));
    advance_seconds(2);
  }
  // 5 cycles over the 10 s since the first: 0.5 cycle/s, 5 cycles left -> 10 s.
  EXPECT_NEAR(queue_.status(sweep).eta_seconds(), 10.0, 1e-9);
}

TEST_F(JobQueueTest, ChangesWakeWatchers) {
  const uint64_t before = queue_.version();
  queue_.submit(small_sweep({0.1}, {0.01}, 1));
  EXPECT_TRUE(queue_.wait_for_change(before, std::chrono::milliseconds(0)));
  const uint64_t now = queue_.version();
  EXPECT_FALSE(queue_.wait_for_change(now, std::chrono::milliseconds(10)));
  queue_.close();
  EXPECT_FALSE(queue_.wait_for_change(before, std::chrono::milliseconds(10)));
}

TEST_F(JobQueueTest, ConcurrentReportsAreAllStoredAndRefusedOnesRollBackAlone) {
  constexpr int kJobs = 8;
  constexpr int kCycles = 40;
  queue_.submit(small_sweep({0.1, 0.2, 0.3, 0.4}, {0.01, 0.02}, 1, kCycles));
  std::vector<v1::LeaseResponse> leases;
  for (int i = 0; i < kJobs; ++i) leases.push_back(queue_.lease("w", kJobs));
  std::atomic<int> refusals{0};
  std::vector<std::thread> threads;
  for (int i = 0; i < kJobs; ++i) {
    threads.emplace_back([&, i] {
      for (int cycle = 1; cycle <= kCycles; ++cycle) {
        queue_.report(cycle_report(leases[i], cycle));
        // Refusals land in the same batches as the good reports around them.
        auto stale = cycle_report(leases[i], cycle);
        stale.set_lease_id("not-the-lease");
        try {
          queue_.report(stale);
        } catch (const QueueError&) {
          ++refusals;
        }
        try {
          queue_.report(cycle_report(leases[i], kCycles + 1));
        } catch (const QueueError&) {
          ++refusals;
        }
      }
    });
  }
  for (auto& thread : threads) thread.join();
  EXPECT_EQ(refusals, 2 * kJobs * kCycles);
  EXPECT_EQ(queue_.stored_cycle_count(), kJobs * kCycles);
}

TEST(JobQueueRestart, QueueStateSurvivesReopeningTheFile) {
  testing::ScratchDir dir;
  int64_t now = 1'000'000;
  std::string sweep;
  v1::LeaseResponse lease;
  {
    JobQueue queue(dir.file("g.db"), {}, [&] { return now; });
    sweep = queue.submit(small_sweep({0.1}, {0.01}, 1)).sweep_id;
    lease = queue.lease("w");
    queue.report(cycle_report(lease, 1));
  }
  JobQueue reopened(dir.file("g.db"), {}, [&] { return now; });
  reopened.report(cycle_report(lease, 2));  // the lease outlives the server process
  EXPECT_EQ(reopened.status(sweep).cycles_done(), 2);
}

TEST_F(JobQueueTest, AFailedBeginLeavesNoBatchWaiting) {
  // Another connection holds the write lock past the busy timeout (5 s): the change's BEGIN
  // IMMEDIATE fails. It never joined a batch, so the next change must commit at once instead of
  // waiting forever for it (it once stayed counted as "arriving").
  {
    sqlite::Database other(dir_.file("g.db"));
    other.execute("BEGIN IMMEDIATE");
    try {
      queue_.submit(small_sweep({0.5}, {0.01}, 1));
      ADD_FAILURE() << "submit succeeded while another connection held the write lock";
    } catch (const sqlite::SqliteError& error) {
      EXPECT_EQ(error.code() & 0xff, SQLITE_BUSY) << error.what();
    }
    other.execute("ROLLBACK");
  }
  std::atomic<bool> done{false};
  std::thread next([&] {
    queue_.submit(small_sweep({0.5}, {0.02}, 1));
    done = true;
  });
  for (int k = 0; k < 200 && !done; ++k) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  if (!done) {
    ADD_FAILURE() << "the next submit waited 10 s for a change that never joined the batch";
    std::fflush(nullptr);
    std::_Exit(1);  // the stuck writer would hang the queue's destructor
  }
  next.join();
  EXPECT_EQ(queue_.list().size(), 1u);
}

}  // namespace
}  // namespace granrheo::server
