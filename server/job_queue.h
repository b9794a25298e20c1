// The job queue: sweeps expanded into shared jobs, leases with expiry, worker reports,
// cancellation, progress and results, all over one Store. Plain C++ with an injectable clock,
// so that every rule of the job life (SERVICE.md "Job life") is unit-tested without a network;
// the gRPC services only validate, call this, and map QueueError codes to status codes.
//
// Thread-safe: one mutex serialises every use of the store (SQLite has one writer anyway).
// Each state change is committed (fsync'd) before its call returns, so a caller may
// acknowledge what it returned; concurrent changes share one commit (group commit), so many
// streaming workers cost one fsync per batch, not one per report.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

#include "granrheo.pb.h"
#include "server/group_commit.h"
#include "server/store.h"

namespace granrheo::server {

// A refused call, with the kind of refusal the service maps to a status code.
class QueueError : public std::runtime_error {
 public:
  enum class Code { kNotFound, kFailedPrecondition, kInvalidArgument, kResourceExhausted };
  QueueError(Code code, const std::string& message) : std::runtime_error(message), code_(code) {}
  Code code() const { return code_; }

 private:
  Code code_;
};

struct QueueOptions {
  int lease_seconds = 60;  // a lease not renewed by a report within this expires
  int max_attempts = 3;    // leases (first and retries) before an expiring job fails for good
  // Leases that expire before any report under them are not attempts (the lease may never
  // have reached its worker); this many in a row fail the job all the same.
  int max_unreported_leases = 10;
};

// Milliseconds since the Unix epoch; tests pass a fake.
using Clock = std::function<int64_t()>;
int64_t system_clock_ms();

struct SubmitOutcome {
  std::string sweep_id;
  int jobs = 0;
  int jobs_shared = 0;
};

class JobQueue {
 public:
  // Opens (and migrates) the database at `db_path`.
  JobQueue(const std::string& db_path, QueueOptions options, Clock clock = system_clock_ms);
  JobQueue(const JobQueue&) = delete;
  JobQueue& operator=(const JobQueue&) = delete;

  // REQUIRES: spec passed validate_submit(). Jobs identical to existing ones are shared; a
  // shared job that had failed or been cancelled is queued again.
  SubmitOutcome submit(const v1::SweepSpec& spec);
  // Every call below that takes a sweep_id takes a sweep reference: the sweep's id, its name
  // or a prefix of its id, resolved by resolve_sweep_locked(). An unknown one throws
  // kNotFound, an ambiguous one kInvalidArgument naming the candidates.
  v1::SweepStatus status(const std::string& sweep_id);
  // status() with the workers holding the sweep's jobs (SweepStatus.workers).
  v1::SweepStatus status_with_workers(const std::string& sweep_id);
  // Every sweep's status with the workers holding its jobs.
  std::vector<v1::SweepStatus> list();
  // Every worker heard from since this queue was opened or holding a lease, by worker id.
  std::vector<v1::WorkerInfo> workers();
  // Cancels the sweep's unfinished jobs that no other live sweep holds; returns how many.
  int cancel(const std::string& sweep_id);
  v1::ResultsResponse results(const std::string& sweep_id);
  v1::CyclesResponse cycles(const v1::CyclesRequest& request);
  v1::TrajectoriesResponse trajectories(const v1::TrajectoriesRequest& request);
  // The sweep's jobs, each with its grid point, state as the sweep counts it, attempts, lease
  // holder, progress and last error; from the job rows alone, no cycle is read.
  v1::ListJobsResponse list_jobs(const std::string& sweep_id);

  // The next queued job (expired leases are requeued first), with its latest checkpoint when
  // the lease message can carry it. Throws kResourceExhausted when `worker_id` already holds
  // `slots` leases.
  v1::LeaseResponse lease(const std::string& worker_id, int slots = 1);
  // Stores one report under its lease and renews the lease. Throws kFailedPrecondition (and
  // stores nothing) when the lease is not held, kNotFound for an unknown job, and
  // kInvalidArgument for a report that contradicts what is stored: a cycle outside the job, a
  // resent cycle with other values than its acknowledged row, a checkpoint of another job or
  // ahead of the stored cycles, a summary that is not the one its cycle rows give.
  v1::ReportAck report(const v1::JobReport& report);
  // Requeues (or fails, past max_attempts) every lease expired by now; returns how many.
  int expire_leases();

  // A counter bumped by every state change, and a wait for it to move (Watch). Returns false
  // on timeout or once close() was called.
  uint64_t version() const;
  bool wait_for_change(uint64_t seen, std::chrono::milliseconds timeout);
  // Wakes every waiter for good (server shutdown).
  void close();
  bool closed() const;

  // Rows in the cycles table (the load benchmark's loss check).
  int64_t stored_cycle_count();

 private:
  // Runs `apply` (a change to the store, under mutex_) through commit_ (GroupCommit::run),
  // then tells the watchers.
  template <typename Apply>
  auto write(Apply&& apply) -> decltype(apply());
  SubmitOutcome submit_locked(const v1::SweepSpec& spec);
  int cancel_locked(const std::string& sweep_id);
  // A refused lease returns its refusal, so that the expiries done first still commit.
  std::variant<v1::LeaseResponse, QueueError> lease_locked(const std::string& worker_id, int slots);
  // Why a finished report does not match the job's stored cycles, or "" when it does.
  std::string check_summary_locked(const JobRow& job, const v1::JobSummary& summary);
  // A refusal that must still commit (an expired lease is requeued) is returned, not thrown.
  std::variant<v1::ReportAck, QueueError> report_locked(int64_t job_id,
                                                        const v1::JobReport& report);
  v1::SweepStatus status_locked(const SweepRow& sweep, int64_t now);
  // The one sweep `reference` names: the sweep with that id, else the one sweep with that
  // name or id prefix.
  SweepRow resolve_sweep_locked(const std::string& reference);
  // Requeues or fails one expired lease. REQUIRES: inside a transaction.
  void expire_locked(JobRow& job, int64_t now);
  // Expires every lease due at `now`; returns how many.
  int expire_due_locked(int64_t now);
  // The one job of the sweep a Cycles or Trajectories request names; refused (naming the
  // missing field) when the sweep has several there because it lists several omega or phi.
  template <typename Request>
  SweepJob find_sweep_job_locked(const Request& request);
  void changed();
  // Notes that worker `worker_id` called now (a lease or a report under its lease).
  void heard_from_locked(const std::string& worker_id, int64_t now);
  // The workers holding the leased jobs of `sweep_id` (of every sweep when null, with every
  // worker heard from besides).
  std::vector<v1::WorkerInfo> workers_locked(const std::vector<LeasedJob>& leased,
                                             const std::string* sweep_id);

  QueueOptions options_;
  Clock clock_;
  mutable std::mutex mutex_;  // guards store_ (and commit_'s batch state)
  Store store_;
  GroupCommit commit_;
  // Last contact per worker id (ms), under mutex_: in memory, not in the file, so that a
  // worker polling an empty queue costs no write. Bounded by kMaxWorkersKept.
  std::map<std::string, int64_t> worker_contacts_;
  mutable std::mutex change_mutex_;
  std::condition_variable change_;
  uint64_t version_ = 0;
  bool closed_ = false;
};

}  // namespace granrheo::server
