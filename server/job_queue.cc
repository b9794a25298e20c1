#include "server/job_queue.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <random>
#include <variant>

#include "server/results.h"
#include "server/validation.h"

namespace granrheo::server {

namespace {

// The ETA divides a sweep's remaining cycles by its cycle rate over this recent window.
constexpr int64_t kRateWindowMs = 60'000;
constexpr int kErrorsShown = 5;

std::string random_hex(int bytes) {
  static thread_local std::random_device device;
  static constexpr char kHex[] = "0123456789abcdef";
  std::string text;
  for (int i = 0; i < bytes; i += 4) {
    uint32_t word = device();
    for (int j = 0; j < 4 && i + j < bytes; ++j, word >>= 8) {
      text += kHex[(word >> 4) & 15];
      text += kHex[word & 15];
    }
  }
  return text;
}

int64_t parse_job_id(const std::string& text) {
  int64_t id = 0;
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), id);
  if (error != std::errc() || end != text.data() + text.size() || id <= 0) {
    throw QueueError(QueueError::Code::kNotFound, "no job '" + text + "'");
  }
  return id;
}

bool terminal(v1::JobState state) {
  return state == v1::DONE || state == v1::FAILED || state == v1::CANCELLED;
}

void clear_lease(JobRow& job) {
  job.lease_id.clear();
  job.lease_owner.clear();
  job.lease_expiry_unix_ms = 0;
}

}  // namespace

int64_t system_clock_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

JobQueue::JobQueue(const std::string& db_path, QueueOptions options, Clock clock)
    : options_(options), clock_(std::move(clock)), store_(db_path) {}

// Group commit: concurrent changes share one transaction, so one fsync acknowledges many.
// The first change of a batch opens it (BEGIN IMMEDIATE) and leads: it waits, with the
// mutex released, until no other change is on its way in (or the batch is full), then
// commits and wakes the batch. Each change runs in its own savepoint, so a refused one rolls
// back alone. Nobody returns before the COMMIT that holds its change succeeded.
template <typename Apply>
auto JobQueue::write(Apply&& apply) -> decltype(apply()) {
  constexpr int kMaxBatch = 256;
  arriving_.fetch_add(1);
  std::unique_lock lock(mutex_);
  sqlite::Database& db = store_.database();
  if (!batch_open_) {
    try {
      db.execute("BEGIN IMMEDIATE");  // SQLITE_BUSY after the busy timeout, or a full disk
    } catch (...) {
      // This change never joined a batch: a leader must not wait for it.
      arriving_.fetch_sub(1);
      gathered_.notify_all();
      throw;
    }
    batch_open_ = true;
    ++batch_;
  }
  const uint64_t batch = batch_;
  std::optional<decltype(apply())> result;
  try {
    db.execute("SAVEPOINT change");
    try {
      result.emplace(apply());
      db.execute("RELEASE change");
    } catch (...) {
      db.execute("ROLLBACK TO change");
      db.execute("RELEASE change");
      throw;
    }
  } catch (...) {
    arriving_.fetch_sub(1);
    if (batch_size_ == 0 && !leader_) {
      db.execute("ROLLBACK");  // nothing else in the batch: close it
      batch_open_ = false;
    }
    gathered_.notify_all();
    throw;
  }
  arriving_.fetch_sub(1);
  ++batch_size_;
  gathered_.notify_all();
  if (!leader_) {
    leader_ = true;
    gathered_.wait(lock, [&] { return arriving_.load() == 0 || batch_size_ >= kMaxBatch; });
    std::string failure;
    try {
      db.execute("COMMIT");
    } catch (const std::exception& error) {
      failure = error.what();
      sqlite3_exec(db.handle(), "ROLLBACK", nullptr, nullptr, nullptr);
    }
    if (!failure.empty()) {
      failed_batch_ = batch;
      failed_batch_error_ = failure;
    }
    batch_open_ = false;
    batch_size_ = 0;
    leader_ = false;
    committed_batch_ = batch;
    committed_.notify_all();
  } else {
    committed_.wait(lock, [&] { return committed_batch_ >= batch; });
  }
  if (failed_batch_ == batch) {
    throw std::runtime_error("storage: the commit failed, nothing was stored: " +
                             failed_batch_error_);
  }
  lock.unlock();
  changed();
  return std::move(*result);
}

SubmitOutcome JobQueue::submit(const v1::SweepSpec& spec) {
  return write([&] { return submit_locked(spec); });
}

SubmitOutcome JobQueue::submit_locked(const v1::SweepSpec& spec) {
  const int64_t now = clock_();
  SweepRow sweep;
  do {
    sweep.id = random_hex(8);
  } while (store_.find_sweep(sweep.id));
  sweep.name = spec.name();
  sweep.priority = spec.priority();
  sweep.created_unix_ms = now;
  sweep.spec = spec;
  store_.insert_sweep(sweep);

  SubmitOutcome outcome{sweep.id, 0, 0};
  v1::JobParams params;
  *params.mutable_protocol() = canonical_protocol(spec.protocol());
  for (double mu : spec.mu()) {
    for (double gamma0 : spec.gamma0()) {
      for (int sample = 0; sample < spec.samples(); ++sample) {
        params.set_mu(mu + 0.0);  // -0.0 and 0.0 are one job
        params.set_gamma0(gamma0);
        params.set_seed(sample_seed(spec, sample));
        const std::string hash = canonical_hash(params);
        if (auto existing = store_.find_job_by_hash(hash)) {
          ++outcome.jobs_shared;
          store_.link_sweep_job(sweep.id, existing->id, mu, gamma0, sample);
          if (existing->state == v1::FAILED || existing->state == v1::CANCELLED) {
            existing->state = v1::QUEUED;
            existing->attempts = 0;
            clear_lease(*existing);
          }
          // The rank of the most urgent live sweep holding it, this one included.
          existing->priority = store_.live_priority(existing->id).value_or(spec.priority());
          store_.update_job(*existing, now);
        } else {
          JobRow job;
          job.params_hash = hash;
          job.cycles_total = params.protocol().cycles();
          job.priority = spec.priority();
          job.state = v1::QUEUED;
          job.created_unix_ms = now;
          store_.link_sweep_job(sweep.id, store_.insert_job(job, params), mu, gamma0, sample);
        }
        ++outcome.jobs;
      }
    }
  }
  return outcome;
}

v1::SweepStatus JobQueue::status_locked(const SweepRow& sweep, int64_t now) {
  v1::SweepStatus status;
  status.set_sweep_id(sweep.id);
  status.set_name(sweep.name);
  status.set_created_unix(sweep.created_unix_ms / 1000);
  status.set_priority(sweep.priority);
  *status.mutable_spec() = sweep.spec;
  int64_t remaining = 0;
  for (const StateCount& count : store_.sweep_counts(sweep.id)) {
    status.set_jobs_total(status.jobs_total() + count.jobs);
    status.set_cycles_total(status.cycles_total() + count.cycles_total);
    status.set_cycles_done(status.cycles_done() + count.cycles_done);
    switch (count.state) {
      case v1::QUEUED:
        status.set_jobs_queued(count.jobs);
        remaining += count.cycles_total - count.cycles_done;
        break;
      case v1::LEASED:
        status.set_jobs_leased(count.jobs);
        remaining += count.cycles_total - count.cycles_done;
        break;
      case v1::DONE:
        status.set_jobs_done(count.jobs);
        break;
      case v1::FAILED:
        status.set_jobs_failed(count.jobs);
        break;
      default:
        status.set_jobs_cancelled(count.jobs);
        break;
    }
  }
  for (std::string& error : store_.sweep_errors(sweep.id, kErrorsShown)) {
    status.add_errors(std::move(error));
  }
  status.set_finished(status.jobs_queued() == 0 && status.jobs_leased() == 0);
  if (remaining == 0) {
    status.set_eta_seconds(0);
  } else {
    const RecentCycles recent = store_.recent_cycles(sweep.id, now - kRateWindowMs);
    // At least a second of history, so one early cycle does not promise an absurd rate.
    const double seconds = std::max(1.0, (now - recent.earliest_unix_ms) / 1000.0);
    status.set_eta_seconds(recent.count > 0 ? remaining / (recent.count / seconds) : -1.0);
  }
  return status;
}

v1::SweepStatus JobQueue::status(const std::string& sweep_id) {
  std::lock_guard lock(mutex_);
  const auto sweep = store_.find_sweep(sweep_id);
  if (!sweep) throw QueueError(QueueError::Code::kNotFound, "no sweep '" + sweep_id + "'");
  return status_locked(*sweep, clock_());
}

std::vector<v1::SweepStatus> JobQueue::list() {
  std::lock_guard lock(mutex_);
  const int64_t now = clock_();
  std::vector<v1::SweepStatus> statuses;
  for (const SweepRow& sweep : store_.list_sweeps()) {
    statuses.push_back(status_locked(sweep, now));
  }
  return statuses;
}

int JobQueue::cancel(const std::string& sweep_id) {
  return write([&] { return cancel_locked(sweep_id); });
}

int JobQueue::cancel_locked(const std::string& sweep_id) {
  const int64_t now = clock_();
  const auto sweep = store_.find_sweep(sweep_id);
  if (!sweep) throw QueueError(QueueError::Code::kNotFound, "no sweep '" + sweep_id + "'");
  if (sweep->cancelled) return 0;
  store_.set_sweep_cancelled(sweep_id);
  int cancelled = 0;
  for (SweepJob& entry : store_.sweep_jobs(sweep_id)) {
    JobRow& job = entry.job;
    if (terminal(job.state)) continue;
    if (auto live = store_.live_priority(job.id)) {
      job.priority = *live;  // still wanted by another sweep: keep it, at that sweep's rank
    } else {
      // The lease id stays so that the holder's next report learns of the cancellation.
      job.state = v1::CANCELLED;
      ++cancelled;
    }
    store_.update_job(job, now);
  }
  return cancelled;
}

v1::ResultsResponse JobQueue::results(const std::string& sweep_id) {
  std::lock_guard lock(mutex_);
  const auto sweep = store_.find_sweep(sweep_id);
  if (!sweep) throw QueueError(QueueError::Code::kNotFound, "no sweep '" + sweep_id + "'");
  std::vector<SampleOutcome> outcomes;
  for (const SweepJob& entry : store_.sweep_jobs(sweep_id)) {
    SampleOutcome outcome{entry.mu, entry.gamma0, entry.sample, entry.job.state, std::nullopt};
    if (entry.job.state == v1::DONE) outcome.summary = store_.result(entry.job.id);
    outcomes.push_back(std::move(outcome));
  }
  v1::ResultsResponse response;
  response.set_sweep_id(sweep_id);
  for (v1::ResultRow& row : aggregate_results(sweep->spec, outcomes)) {
    *response.add_rows() = std::move(row);
  }
  response.set_complete(status_locked(*sweep, clock_()).finished());
  return response;
}

SweepJob JobQueue::find_sweep_job_locked(const std::string& sweep_id, double mu, double gamma0,
                                         int sample) {
  if (!store_.find_sweep(sweep_id)) {
    throw QueueError(QueueError::Code::kNotFound, "no sweep '" + sweep_id + "'");
  }
  auto entry = store_.find_sweep_job(sweep_id, mu, gamma0, sample);
  if (!entry) {
    char what[128];
    std::snprintf(what, sizeof what, "sweep has no job at mu=%g gamma0=%g sample=%d", mu, gamma0,
                  sample);
    throw QueueError(QueueError::Code::kNotFound, what);
  }
  return *entry;
}

v1::CyclesResponse JobQueue::cycles(const v1::CyclesRequest& request) {
  std::lock_guard lock(mutex_);
  const SweepJob entry =
      find_sweep_job_locked(request.sweep_id(), request.mu(), request.gamma0(), request.sample());
  v1::CyclesResponse response;
  response.set_job_id(std::to_string(entry.job.id));
  response.set_state(entry.job.state);
  for (v1::CycleRow& row : store_.cycles(entry.job.id)) *response.add_cycles() = std::move(row);
  return response;
}

v1::TrajectoriesResponse JobQueue::trajectories(const v1::TrajectoriesRequest& request) {
  std::lock_guard lock(mutex_);
  const SweepJob entry =
      find_sweep_job_locked(request.sweep_id(), request.mu(), request.gamma0(), request.sample());
  v1::TrajectoriesResponse response;
  if (auto summary = store_.result(entry.job.id)) {
    *response.mutable_trajectories() = summary->trajectories();
  }
  return response;
}

void JobQueue::expire_locked(JobRow& job, int64_t now) {
  const std::string owner = job.lease_owner;
  clear_lease(job);
  if (job.attempts >= options_.max_attempts) {
    job.state = v1::FAILED;
    job.last_error = "lease expired " + std::to_string(job.attempts) + " times (last holder " +
                     owner + ", no report for " + std::to_string(options_.lease_seconds) +
                     " s); max attempts " + std::to_string(options_.max_attempts);
  } else {
    job.state = v1::QUEUED;
    job.last_error =
        "lease of " + owner + " expired (attempt " + std::to_string(job.attempts) + ")";
  }
  store_.update_job(job, now);
}

int JobQueue::expire_due_locked(int64_t now) {
  int expired = 0;
  for (int64_t id : store_.expired_leases(now)) {
    auto job = store_.find_job(id);
    expire_locked(*job, now);
    ++expired;
  }
  return expired;
}

int JobQueue::expire_leases() {
  return write([&] { return expire_due_locked(clock_()); });
}

v1::LeaseResponse JobQueue::lease(const std::string& worker_id) {
  return write([&] { return lease_locked(worker_id); });
}

v1::LeaseResponse JobQueue::lease_locked(const std::string& worker_id) {
  v1::LeaseResponse response;
  {
    const int64_t now = clock_();
    expire_due_locked(now);
    const auto next = store_.next_queued_job();
    if (!next) {
      response.set_has_job(false);
      return response;
    }
    JobRow job = *store_.find_job(*next);
    job.state = v1::LEASED;
    job.attempts += 1;
    job.lease_id = random_hex(16);
    job.lease_owner = worker_id;
    job.lease_expiry_unix_ms = now + int64_t{options_.lease_seconds} * 1000;
    store_.update_job(job, now);
    response.set_has_job(true);
    response.set_job_id(std::to_string(job.id));
    response.set_lease_id(job.lease_id);
    *response.mutable_params() = store_.job_params(job.id);
    response.set_lease_expiry_unix_ms(job.lease_expiry_unix_ms);
    response.set_attempt(job.attempts);
    if (auto checkpoint = store_.checkpoint(job.id)) {
      response.set_checkpoint(std::move(checkpoint->state));
      response.set_checkpoint_cycle(checkpoint->cycles_done);
    }
  }
  return response;
}

v1::ReportAck JobQueue::report(const v1::JobReport& report) {
  const int64_t job_id = parse_job_id(report.job_id());
  auto outcome = write([&] { return report_locked(job_id, report); });
  if (auto* refusal = std::get_if<QueueError>(&outcome)) throw *refusal;
  return std::get<v1::ReportAck>(outcome);
}

std::variant<v1::ReportAck, QueueError> JobQueue::report_locked(int64_t job_id,
                                                                const v1::JobReport& report) {
  v1::ReportAck ack;
  ack.set_sequence(report.sequence());
  {
    const int64_t now = clock_();
    auto found = store_.find_job(job_id);
    if (!found) throw QueueError(QueueError::Code::kNotFound, "no job '" + report.job_id() + "'");
    JobRow& job = *found;
    if (job.lease_id.empty() || job.lease_id != report.lease_id()) {
      throw QueueError(QueueError::Code::kFailedPrecondition,
                       "job " + report.job_id() + ": this lease is no longer held (job is " +
                           job_state_name(job.state) + "); the report was not stored");
    }
    if (job.state == v1::CANCELLED) {
      ack.set_cancelled(true);
      return ack;  // nothing stored: the job is no longer wanted
    }
    if (job.lease_expiry_unix_ms < now) {
      // The requeue is kept (committed), the report refused.
      expire_locked(job, now);
      return QueueError(
          QueueError::Code::kFailedPrecondition,
          "job " + report.job_id() + ": the lease expired before this report; it was not stored");
    }
    auto outside = [&](const char* field, int value, int lo) {
      return QueueError(QueueError::Code::kInvalidArgument,
                        std::string(field) + ": must be in [" + std::to_string(lo) + ", " +
                            std::to_string(job.cycles_total) + "], got " + std::to_string(value));
    };
    switch (report.body_case()) {
      case v1::JobReport::kCycle:
        if (report.cycle().cycle() < 1 || report.cycle().cycle() > job.cycles_total) {
          throw outside("report.cycle.cycle", report.cycle().cycle(), 1);
        }
        store_.upsert_cycle(job.id, report.cycle(), now);
        job.cycles_done = std::max(job.cycles_done, report.cycle().cycle());
        break;
      case v1::JobReport::kCheckpoint:
        if (report.checkpoint().cycles_done() < 0 ||
            report.checkpoint().cycles_done() > job.cycles_total) {
          throw outside("report.checkpoint.cycles_done", report.checkpoint().cycles_done(), 0);
        }
        store_.put_checkpoint(job.id, report.checkpoint().cycles_done(),
                              report.checkpoint().state(), now);
        break;
      case v1::JobReport::kFinished:
        store_.put_result(job.id, report.finished(), now);
        store_.delete_checkpoint(job.id);
        job.state = v1::DONE;
        job.last_error.clear();
        clear_lease(job);
        break;
      case v1::JobReport::kFailed:
        job.state = v1::FAILED;
        job.last_error = report.failed().reason() + ": " + report.failed().message();
        clear_lease(job);
        break;
      case v1::JobReport::kRelease:
        // Handing a lease back is not a failed attempt: the next lease is the same attempt.
        job.state = v1::QUEUED;
        job.attempts = std::max(0, job.attempts - 1);
        clear_lease(job);
        break;
      case v1::JobReport::kHeartbeat:
      case v1::JobReport::BODY_NOT_SET:
        break;
    }
    if (job.state == v1::LEASED) {
      job.lease_expiry_unix_ms = now + int64_t{options_.lease_seconds} * 1000;
      ack.set_lease_expiry_unix_ms(job.lease_expiry_unix_ms);
    }
    store_.update_job(job, now);
  }
  return ack;
}

int64_t JobQueue::stored_cycle_count() {
  std::lock_guard lock(mutex_);
  return store_.cycle_count();
}

void JobQueue::changed() {
  {
    std::lock_guard lock(change_mutex_);
    ++version_;
  }
  change_.notify_all();
}

uint64_t JobQueue::version() const {
  std::lock_guard lock(change_mutex_);
  return version_;
}

bool JobQueue::wait_for_change(uint64_t seen, std::chrono::milliseconds timeout) {
  std::unique_lock lock(change_mutex_);
  return change_.wait_for(lock, timeout, [&] { return closed_ || version_ != seen; }) && !closed_;
}

void JobQueue::close() {
  {
    std::lock_guard lock(change_mutex_);
    closed_ = true;
  }
  change_.notify_all();
}

bool JobQueue::closed() const {
  std::lock_guard lock(change_mutex_);
  return closed_;
}

}  // namespace granrheo::server
