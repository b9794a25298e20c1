#include "server/job_queue.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <variant>

#include "common/message_limits.h"
#include "common/random_id.h"
#include "common/text.h"
#include "server/results.h"
#include "server/validation.h"

namespace granrheo::server {

namespace {

// The ETA divides a sweep's remaining cycles by its cycle rate over this recent window.
constexpr int64_t kRateWindowMs = 60'000;
constexpr int kErrorsShown = 5;
// Worker ids whose last contact is kept; past it the longest silent one is forgotten.
constexpr size_t kMaxWorkersKept = 10'000;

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
  job.lease_reported = false;
}

QueueError refused(const std::string& message) {
  return QueueError(QueueError::Code::kInvalidArgument, message);
}

std::string shortest(double value) { return common::shortest_round_trip(value); }

// The first field in which a resent cycle row differs from the stored one, or "" when it
// repeats it. wall_seconds is timing, not a result: a cycle recomputed after a restart from an
// earlier checkpoint has the same values and another wall time.
std::string first_difference(const v1::CycleRow& stored, const v1::CycleRow& sent) {
  const auto* descriptor = v1::CycleRow::descriptor();
  const auto* reflection = stored.GetReflection();
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const auto* field = descriptor->field(i);
    if (field->name() == "wall_seconds") continue;
    const bool present = !field->has_presence() || reflection->HasField(stored, field);
    const bool sent_present = !field->has_presence() || reflection->HasField(sent, field);
    // A row stored before a migration added this field (kAddedCycleFields) lacks it.
    if (!present && sent_present &&
        std::any_of(std::begin(kAddedCycleFields), std::end(kAddedCycleFields),
                    [&](const AddedCycleField& added) { return added.name == field->name(); })) {
      continue;
    }
    if (present && !sent_present &&
        std::find(std::begin(kChannelCycleFields), std::end(kChannelCycleFields), field->name()) !=
            std::end(kChannelCycleFields)) {
      continue;
    }
    if (present != sent_present) return field->name() + " (present in one of them only)";
    if (!present) continue;
    if (field->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE) {
      const double a = reflection->GetDouble(stored, field);
      const double b = reflection->GetDouble(sent, field);
      if (a != b) return field->name() + " (stored " + shortest(a) + ", sent " + shortest(b) + ")";
    } else if (field->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_INT64) {
      const int64_t a = reflection->GetInt64(stored, field);
      const int64_t b = reflection->GetInt64(sent, field);
      if (a != b) {
        return field->name() + " (stored " + std::to_string(a) + ", sent " + std::to_string(b) +
               ")";
      }
    } else if (reflection->GetInt32(stored, field) != reflection->GetInt32(sent, field)) {
      return field->name();
    }
  }
  return "";
}

}  // namespace

int64_t system_clock_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

JobQueue::JobQueue(const std::string& db_path, QueueOptions options, Clock clock)
    : options_(options),
      clock_(std::move(clock)),
      store_(db_path),
      commit_(store_.database(), mutex_) {}

// Every change goes through the group commit (server/group_commit.h); its watchers learn of
// it once it is committed.
template <typename Apply>
auto JobQueue::write(Apply&& apply) -> decltype(apply()) {
  auto result = commit_.run(std::forward<Apply>(apply));
  changed();
  return result;
}

SubmitOutcome JobQueue::submit(const v1::SweepSpec& spec) {
  return write([&] { return submit_locked(spec); });
}

SubmitOutcome JobQueue::submit_locked(const v1::SweepSpec& spec) {
  const int64_t now = clock_();
  SweepRow sweep;
  do {
    sweep.id = common::random_hex(8);
  } while (store_.find_sweep(sweep.id));
  sweep.name = spec.name();
  sweep.priority = spec.priority();
  sweep.created_unix_ms = now;
  sweep.spec = spec;
  store_.insert_sweep(sweep);

  SubmitOutcome outcome{sweep.id, 0, 0};
  for (const ExpandedJob& entry : expand_sweep(spec)) {
    const v1::JobParams& params = entry.params;
    const GridPoint point{entry.omega, entry.phi, entry.mu, entry.gamma0};
    const std::string hash = canonical_hash(params);
    if (auto existing = store_.find_job_by_hash(hash)) {
      ++outcome.jobs_shared;
      store_.link_sweep_job(sweep.id, existing->id, point, entry.sample);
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
      store_.link_sweep_job(sweep.id, store_.insert_job(job, params), point, entry.sample);
    }
    ++outcome.jobs;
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

SweepRow JobQueue::resolve_sweep_locked(const std::string& reference) {
  std::vector<SweepRow> candidates = store_.find_sweeps_by_reference(reference);
  for (SweepRow& sweep : candidates) {
    if (sweep.id == reference) return std::move(sweep);  // an id wins over names and prefixes
  }
  const std::string quoted = "'" + common::escape_text(reference) + "'";
  if (candidates.empty()) {
    throw QueueError(QueueError::Code::kNotFound,
                     "no sweep " + quoted + " (no sweep has that id, name or id prefix)");
  }
  if (candidates.size() == 1) return std::move(candidates.front());
  std::string listed;
  for (const SweepRow& sweep : candidates) {
    listed += (listed.empty() ? "" : ", ") + sweep.id + " (name '" +
              common::escape_text(sweep.name) + "')";
  }
  throw refused("sweep_id: " + quoted + " is ambiguous: it is the name or an id prefix of " +
                std::to_string(candidates.size()) + " sweeps: " + listed +
                "; give the full id or a longer prefix");
}

v1::SweepStatus JobQueue::status(const std::string& sweep_id) {
  std::lock_guard lock(mutex_);
  const SweepRow sweep = resolve_sweep_locked(sweep_id);
  return status_locked(sweep, clock_());
}

v1::SweepStatus JobQueue::status_with_workers(const std::string& sweep_id) {
  std::lock_guard lock(mutex_);
  const SweepRow sweep = resolve_sweep_locked(sweep_id);
  v1::SweepStatus status = status_locked(sweep, clock_());
  for (v1::WorkerInfo& worker : workers_locked(store_.leased_jobs(), &sweep.id)) {
    *status.add_workers() = std::move(worker);
  }
  return status;
}

std::vector<v1::SweepStatus> JobQueue::list() {
  std::lock_guard lock(mutex_);
  const int64_t now = clock_();
  const std::vector<LeasedJob> leased = store_.leased_jobs();
  std::vector<v1::SweepStatus> statuses;
  for (const SweepRow& sweep : store_.list_sweeps()) {
    statuses.push_back(status_locked(sweep, now));
    for (v1::WorkerInfo& worker : workers_locked(leased, &sweep.id)) {
      *statuses.back().add_workers() = std::move(worker);
    }
  }
  return statuses;
}

std::vector<v1::WorkerInfo> JobQueue::workers() {
  std::lock_guard lock(mutex_);
  return workers_locked(store_.leased_jobs(), nullptr);
}

std::vector<v1::WorkerInfo> JobQueue::workers_locked(const std::vector<LeasedJob>& leased,
                                                     const std::string* sweep_id) {
  std::map<std::string, v1::WorkerInfo> workers;
  auto worker = [&](const std::string& id) -> v1::WorkerInfo& {
    v1::WorkerInfo& info = workers[id];
    if (info.worker_id().empty()) {
      info.set_worker_id(id);
      if (auto contact = worker_contacts_.find(id); contact != worker_contacts_.end()) {
        info.set_last_contact_unix_ms(contact->second);
      }
    }
    return info;
  };
  if (!sweep_id) {
    for (const auto& [id, contact] : worker_contacts_) worker(id);
  }
  int64_t previous_job = 0;
  for (const LeasedJob& job : leased) {
    if (sweep_id ? job.sweep_id != *sweep_id : job.job_id == previous_job) continue;
    previous_job = job.job_id;
    v1::WorkerInfo& info = worker(job.owner);
    info.add_job_ids(std::to_string(job.job_id));
    // A lease or report of the job is a contact too (the only one known after a restart).
    info.set_last_contact_unix_ms(std::max(info.last_contact_unix_ms(), job.updated_unix_ms));
  }
  std::vector<v1::WorkerInfo> listed;
  for (auto& [id, info] : workers) listed.push_back(std::move(info));
  return listed;
}

void JobQueue::heard_from_locked(const std::string& worker_id, int64_t now) {
  if (worker_contacts_.size() >= kMaxWorkersKept && !worker_contacts_.count(worker_id)) {
    worker_contacts_.erase(
        std::min_element(worker_contacts_.begin(), worker_contacts_.end(),
                         [](const auto& a, const auto& b) { return a.second < b.second; }));
  }
  int64_t& contact = worker_contacts_[worker_id];
  contact = std::max(contact, now);
}

int JobQueue::cancel(const std::string& sweep_id) {
  return write([&] { return cancel_locked(sweep_id); });
}

int JobQueue::cancel_locked(const std::string& sweep_id) {
  const int64_t now = clock_();
  const SweepRow sweep = resolve_sweep_locked(sweep_id);
  if (sweep.cancelled) return 0;
  store_.set_sweep_cancelled(sweep.id);
  int cancelled = 0;
  for (SweepJob& entry : store_.sweep_jobs(sweep.id)) {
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
  const SweepRow sweep = resolve_sweep_locked(sweep_id);
  std::vector<SampleOutcome> outcomes;
  for (const SweepJob& entry : store_.sweep_jobs(sweep.id)) {
    SampleOutcome outcome{entry.mu,     entry.gamma0, entry.sample, entry.job.state,
                          std::nullopt, entry.omega,  entry.phi};
    if (entry.job.state == v1::DONE) outcome.summary = store_.result(entry.job.id);
    outcomes.push_back(std::move(outcome));
  }
  v1::ResultsResponse response;
  response.set_sweep_id(sweep.id);
  for (v1::ResultRow& row : aggregate_results(sweep.spec, outcomes)) {
    *response.add_rows() = std::move(row);
  }
  response.set_complete(status_locked(sweep, clock_()).finished());
  // The protocol as the jobs ran it (submit_locked), at the first omega and phi, which are
  // then cleared where the sweep lists several.
  v1::Protocol protocol = sweep.spec.protocol();
  protocol.set_omega(sweep_omegas(sweep.spec).front());
  protocol.set_phi(sweep_phis(sweep.spec).front());
  *response.mutable_protocol() = contract::canonical_protocol(protocol);
  if (sweep.spec.omega_size() > 1) response.mutable_protocol()->clear_omega();
  if (sweep.spec.phi_size() > 1) response.mutable_protocol()->clear_phi();
  response.set_samples(sweep.spec.samples());
  response.set_base_seed(sample_seed(sweep.spec, 0));
  return response;
}

template <typename Request>
SweepJob JobQueue::find_sweep_job_locked(const Request& request) {
  const SweepRow sweep = resolve_sweep_locked(request.sweep_id());
  const auto given = [](bool has, double value) {
    return has ? std::optional<double>(value) : std::nullopt;
  };
  const std::vector<SweepJob> entries = store_.find_sweep_jobs(
      sweep.id, request.mu(), request.gamma0(), request.sample(),
      given(request.has_omega(), request.omega()), given(request.has_phi(), request.phi()));
  const auto g = [](double value) {
    char text[32];
    std::snprintf(text, sizeof text, "%g", value);
    return std::string(text);
  };
  if (entries.empty()) {
    throw QueueError(QueueError::Code::kNotFound,
                     "sweep has no job at mu=" + g(request.mu()) + " gamma0=" +
                         g(request.gamma0()) + " sample=" + std::to_string(request.sample()) +
                         (request.has_omega() ? " omega=" + g(request.omega()) : "") +
                         (request.has_phi() ? " phi=" + g(request.phi()) : ""));
  }
  if (entries.size() > 1) {
    // Only an axis the request left out can hold several values here.
    const bool omegas_differ = std::any_of(entries.begin(), entries.end(), [&](const SweepJob& e) {
      return e.omega != entries.front().omega;
    });
    const char* field = omegas_differ ? "omega" : "phi";
    std::string values;
    for (double value : omegas_differ ? sweep_omegas(sweep.spec) : sweep_phis(sweep.spec)) {
      values += (values.empty() ? "" : ", ") + g(value);
    }
    throw refused(std::string(field) + ": is required: the sweep has " +
                  std::to_string(entries.size()) + " jobs at this mu, gamma0 and sample, one per " +
                  field + " of its " + field + " list (" + values + ")");
  }
  return entries.front();
}

v1::CyclesResponse JobQueue::cycles(const v1::CyclesRequest& request) {
  std::lock_guard lock(mutex_);
  const SweepJob entry = find_sweep_job_locked(request);
  v1::CyclesResponse response;
  response.set_job_id(std::to_string(entry.job.id));
  response.set_state(entry.job.state);
  for (v1::CycleRow& row : store_.cycles(entry.job.id)) *response.add_cycles() = std::move(row);
  *response.mutable_params() = store_.job_params(entry.job.id);
  response.set_sample(entry.sample);
  if (entry.job.state == v1::DONE) {
    if (auto summary = store_.result(entry.job.id)) {
      response.set_build_version(summary->build_version());
    }
  }
  return response;
}

v1::TrajectoriesResponse JobQueue::trajectories(const v1::TrajectoriesRequest& request) {
  std::lock_guard lock(mutex_);
  const SweepJob entry = find_sweep_job_locked(request);
  v1::TrajectoriesResponse response;
  if (auto summary = store_.result(entry.job.id)) {
    *response.mutable_trajectories() = summary->trajectories();
  }
  return response;
}

v1::ListJobsResponse JobQueue::list_jobs(const std::string& sweep_id) {
  std::lock_guard lock(mutex_);
  const SweepRow sweep = resolve_sweep_locked(sweep_id);
  v1::ListJobsResponse response;
  response.set_sweep_id(sweep.id);
  for (const ListedJob& listed : store_.list_sweep_jobs(sweep.id)) {
    const SweepJob& entry = listed.entry;
    v1::JobInfo& info = *response.add_jobs();
    info.set_job_id(std::to_string(entry.job.id));
    info.set_omega(entry.omega);
    info.set_phi(entry.phi);
    info.set_mu(entry.mu);
    info.set_gamma0(entry.gamma0);
    info.set_sample(entry.sample);
    info.set_seed(listed.seed);
    // The sweep's own view, as sweep_counts() counts it.
    info.set_state(sweep.cancelled && !terminal(entry.job.state) ? v1::CANCELLED : entry.job.state);
    info.set_attempts(entry.job.attempts);
    if (entry.job.state == v1::LEASED) info.set_worker_id(entry.job.lease_owner);
    info.set_cycles_done(entry.job.cycles_done);  // fewer than cycles_total when stopped early
    info.set_cycles_total(entry.job.cycles_total);
    info.set_updated_unix_ms(listed.updated_unix_ms);
    info.set_error(entry.job.last_error);
  }
  return response;
}

void JobQueue::expire_locked(JobRow& job, int64_t now) {
  const std::string owner = job.lease_owner;
  const bool reported = job.lease_reported;
  clear_lease(job);
  if (!reported) {
    // No report at all under this lease: the lease message may never have reached the worker
    // (it could not be sent, or the network dropped it), so it is no attempt of the job.
    job.attempts = std::max(0, job.attempts - 1);
    job.unreported_leases += 1;
    if (job.unreported_leases >= options_.max_unreported_leases) {
      job.state = v1::FAILED;
      job.last_error = "leased " + std::to_string(job.unreported_leases) +
                       " times without a single report from the workers that held it (last " +
                       owner + "): its lease may not reach them";
    } else {
      job.state = v1::QUEUED;
      job.last_error =
          "lease of " + owner + " expired before any report (not counted as an " + "attempt)";
    }
    store_.update_job(job, now);
    return;
  }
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

v1::LeaseResponse JobQueue::lease(const std::string& worker_id, int slots) {
  auto outcome = write([&] { return lease_locked(worker_id, slots); });
  if (auto* refusal = std::get_if<QueueError>(&outcome)) throw *refusal;
  return std::get<v1::LeaseResponse>(outcome);
}

std::variant<v1::LeaseResponse, QueueError> JobQueue::lease_locked(const std::string& worker_id,
                                                                   int slots) {
  v1::LeaseResponse response;
  {
    const int64_t now = clock_();
    heard_from_locked(worker_id, now);
    expire_due_locked(now);  // kept (committed) even when this worker is refused
    if (const int held = store_.leases_held(worker_id); held >= slots) {
      return QueueError(QueueError::Code::kResourceExhausted,
                        "worker '" + worker_id + "' already holds " + std::to_string(held) +
                            " lease(s), as many as the " + std::to_string(slots) +
                            " slot(s) it runs (its --jobs); one must end or expire first");
    }
    const auto next = store_.next_queued_job();
    if (!next) {
      response.set_has_job(false);
      return response;
    }
    JobRow job = *store_.find_job(*next);
    job.state = v1::LEASED;
    job.attempts += 1;
    job.lease_id = common::random_hex(16);
    job.lease_owner = worker_id;
    job.lease_expiry_unix_ms = now + int64_t{options_.lease_seconds} * 1000;
    job.lease_reported = false;
    response.set_has_job(true);
    response.set_job_id(std::to_string(job.id));
    response.set_lease_id(job.lease_id);
    response.set_params_hash(job.params_hash);
    *response.mutable_params() = store_.job_params(job.id);
    response.set_lease_expiry_unix_ms(job.lease_expiry_unix_ms);
    response.set_attempt(job.attempts);
    if (auto checkpoint = store_.checkpoint(job.id)) {
      response.set_checkpoint(std::move(checkpoint->state));
      response.set_checkpoint_cycle(checkpoint->cycles_done);
      if (response.ByteSizeLong() > static_cast<size_t>(common::kMaxMessageBytes)) {
        // Only a checkpoint stored before uploads were size-checked can get here: a lease
        // that cannot be sent would expire unseen, again and again.
        job.last_error = "its checkpoint (cycle " + std::to_string(checkpoint->cycles_done) + ", " +
                         std::to_string(response.checkpoint().size()) +
                         " bytes) does not fit in a lease message; restarted from the beginning";
        store_.delete_checkpoint(job.id);
        response.clear_checkpoint();
        response.clear_checkpoint_cycle();
      }
    }
    store_.update_job(job, now);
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
    heard_from_locked(job.lease_owner, now);  // the lease's holder, even if it expired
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
    job.lease_reported = true;
    job.unreported_leases = 0;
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
        if (auto stored = store_.cycle(job.id, report.cycle().cycle())) {
          // A resend (after a lost ack, or a recomputation after a restart) must repeat the
          // acknowledged row; it is never overwritten.
          const std::string difference = first_difference(*stored, report.cycle());
          if (!difference.empty()) {
            throw refused("report.cycle: cycle " + std::to_string(report.cycle().cycle()) +
                          " of job " + report.job_id() + " is already stored with other values: " +
                          difference + "; an acknowledged row is never changed");
          }
        } else {
          store_.insert_cycle(job.id, report.cycle(), now);
        }
        job.cycles_done = std::max(job.cycles_done, report.cycle().cycle());
        break;
      case v1::JobReport::kCheckpoint: {
        const v1::Checkpoint& checkpoint = report.checkpoint();
        if (checkpoint.cycles_done() < 0 || checkpoint.cycles_done() > job.cycles_total) {
          throw outside("report.checkpoint.cycles_done", checkpoint.cycles_done(), 0);
        }
        if (!common::fits_in_a_message(static_cast<double>(checkpoint.state().size()))) {
          throw refused("report.checkpoint.state: " + std::to_string(checkpoint.state().size()) +
                        " bytes would not fit in the lease that hands it out again (at most " +
                        std::to_string(common::kMaxMessageBytes - common::kMessageOverheadBytes) +
                        ")");
        }
        v1::CheckpointState state;
        if (!state.ParseFromString(checkpoint.state())) {
          throw refused("report.checkpoint.state: not a CheckpointState");
        }
        if (state.params_hash() != job.params_hash) {
          throw refused("report.checkpoint.state: taken from another job (its params_hash " +
                        state.params_hash().substr(0, 16) + "... is not job " + report.job_id() +
                        "'s " + job.params_hash.substr(0, 16) + "...)");
        }
        if (state.cycles_done() != checkpoint.cycles_done()) {
          throw refused("report.checkpoint.state: holds cycle " +
                        std::to_string(state.cycles_done()) + ", reported as cycle " +
                        std::to_string(checkpoint.cycles_done()));
        }
        const int stored = store_.count_cycles(job.id, 1, checkpoint.cycles_done());
        if (stored != checkpoint.cycles_done()) {
          throw refused(
              "report.checkpoint.cycles_done: " + std::to_string(checkpoint.cycles_done()) +
              " cycles, but only " + std::to_string(stored) + " of them are stored");
        }
        store_.put_checkpoint(job.id, checkpoint.cycles_done(), checkpoint.state(), now);
        break;
      }
      case v1::JobReport::kFinished:
        if (const std::string problem = check_summary_locked(job, report.finished());
            !problem.empty()) {
          throw refused("report.finished: " + problem);
        }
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

std::string JobQueue::check_summary_locked(const JobRow& job, const v1::JobSummary& summary) {
  if (summary.early_stopped() != (summary.cycles_saved() > 0)) {
    return "early_stopped is " + std::string(summary.early_stopped() ? "true" : "false") +
           " with cycles_saved = " + std::to_string(summary.cycles_saved());
  }
  const int last = job.cycles_total - summary.cycles_saved();
  if (last < 1) {
    return "cycles_saved = " + std::to_string(summary.cycles_saved()) + " leaves no cycle of " +
           std::to_string(job.cycles_total);
  }
  const std::vector<v1::CycleRow> rows = store_.cycles(job.id);
  if (static_cast<int>(rows.size()) != last || rows.back().cycle() != last) {
    return "the job ends after cycle " + std::to_string(last) + ", but " +
           std::to_string(rows.size()) + " cycle rows are stored" +
           (rows.empty() ? std::string() : " (last " + std::to_string(rows.back().cycle()) + ")");
  }
  // The summary is the last cycle's values and the cycles' step count (engine JobResult).
  const v1::CycleRow& final = rows.back();
  const v1::JobParams params = store_.job_params(job.id);
  int64_t steps = 0;
  for (const v1::CycleRow& row : rows) steps += row.steps();
  auto differs = [](const char* field, double summary_value, double cycle_value) {
    return std::string(field) + " = " + shortest(summary_value) + " is not the last cycle's " +
           shortest(cycle_value);
  };
  if (summary.storage_modulus() != final.storage_modulus()) {
    return differs("storage_modulus", summary.storage_modulus(), final.storage_modulus());
  }
  if (summary.loss_modulus() != final.loss_modulus()) {
    return differs("loss_modulus", summary.loss_modulus(), final.loss_modulus());
  }
  if (summary.loop_area() != final.loop_area()) {
    return differs("loop_area", summary.loop_area(), final.loop_area());
  }
  if (summary.dr_over_gamma0() != final.dr() / params.gamma0()) {
    return differs("dr_over_gamma0", summary.dr_over_gamma0(), final.dr() / params.gamma0());
  }
  if (summary.steps() != steps || steps <= 0) {
    return "steps = " + std::to_string(summary.steps()) + ", but its cycles took " +
           std::to_string(steps);
  }
  if (summary.trajectories_size() != params.protocol().trajectory_particles_size()) {
    return std::to_string(summary.trajectories_size()) + " trajectories for " +
           std::to_string(params.protocol().trajectory_particles_size()) + " trajectory particles";
  }
  return "";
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
