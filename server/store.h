// The server's SQLite file: schema, migrations and typed rows. One Store is one connection in
// WAL mode with a busy timeout and foreign keys on, opened and migrated at start-up. The
// tables are meant to be read by people with `sqlite3` too (docs/service.md "Schema").
//
// REQUIRES: one thread at a time (JobQueue holds a mutex around every use); multi-row changes
// are wrapped by the caller in a sqlite::Transaction from transaction().
#pragma once

#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "granrheo.pb.h"
#include "server/db_lock.h"
#include "server/sqlite.h"

namespace granrheo::server {

inline constexpr int kSchemaVersion = 8;

// CycleRow fields that a migration added to the cycles table, with the schema version that
// added each: a row stored before it lacks the field, and a worker that resends that cycle
// (a job restarted from an older checkpoint) sends it. That contradicts nothing.
struct AddedCycleField {
  std::string_view name;
  int schema_version;
};
inline constexpr AddedCycleField kAddedCycleFields[] = {{"dr_robust", 3}};
// The CycleRow fields a job books only with protocol.dissipation_channels. Jobs stored before
// that option existed booked them and are the same jobs as those without it (their other
// fields are the same bits), so a resent row that lacks them contradicts nothing.
inline constexpr std::string_view kChannelCycleFields[] = {
    "dissipation", "dissipation_normal", "dissipation_tangential", "dissipation_sliding",
    "dissipation_frozen"};

// Text of a job state in the jobs table ("queued", "leased", ...) and back.
const char* job_state_name(v1::JobState state);
v1::JobState parse_job_state(const std::string& text);

struct SweepRow {
  std::string id;
  std::string name;
  int priority = 0;
  bool cancelled = false;
  int64_t created_unix_ms = 0;
  v1::SweepSpec spec;
};

// A job's queue state. Its parameters are read separately (job_params()): parsing them is
// the costly part of a read, and only a lease needs them.
struct JobRow {
  int64_t id = 0;
  std::string params_hash;
  int cycles_total = 0;
  int priority = 0;
  v1::JobState state = v1::QUEUED;
  int attempts = 0;
  std::string lease_id;  // empty: no lease
  std::string lease_owner;
  int64_t lease_expiry_unix_ms = 0;
  int cycles_done = 0;
  std::string last_error;
  int64_t created_unix_ms = 0;
  bool lease_reported = false;  // a report arrived under the current lease
  int unreported_leases = 0;    // leases that expired before any report
};

// A point of a sweep's grid: the job's protocol.omega and protocol.phi, mu and gamma0.
struct GridPoint {
  double omega = 0;
  double phi = 0;
  double mu = 0;
  double gamma0 = 0;
};

// A job as one sweep sees it: its grid point and sample index in that sweep.
struct SweepJob {
  JobRow job;
  double mu = 0;
  double gamma0 = 0;
  int sample = 0;
  double omega = 0;
  double phi = 0;
};

// A job of a sweep with what a listing of the sweep's jobs shows besides its queue state.
struct ListedJob {
  SweepJob entry;
  uint64_t seed = 0;
  int64_t updated_unix_ms = 0;  // the row's last change (jobs.updated_unix_ms)
};

// A leased job, once per sweep that holds it.
struct LeasedJob {
  int64_t job_id = 0;
  std::string owner;
  int64_t updated_unix_ms = 0;  // its last report or lease
  std::string sweep_id;
};

// A sweep's jobs in one state, as the sweep sees them.
struct StateCount {
  v1::JobState state = v1::QUEUED;
  int jobs = 0;
  int64_t cycles_total = 0;
  int64_t cycles_done = 0;  // min(cycles_done, cycles_total) summed
};

struct StoredCheckpoint {
  int cycles_done = 0;
  std::string state;
};

// Cycle rows of a set of jobs stored recently (for the ETA).
struct RecentCycles {
  int64_t count = 0;
  int64_t earliest_unix_ms = 0;
};

class Store {
 public:
  // Takes the file's DatabaseLock, opens or creates the file, checks it (PRAGMA
  // quick_check) and migrates its schema to kSchemaVersion. Throws std::runtime_error with a
  // reason a person can act on when another server holds the file, it is read-only, it is
  // damaged (saying how to recover it) or its schema is newer than this server knows;
  // sqlite::SqliteError for other SQLite failures.
  explicit Store(const std::string& path);
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  int schema_version();
  // An IMMEDIATE transaction: every change below is made inside one, committed before the
  // caller acknowledges anything.
  sqlite::Transaction transaction() { return sqlite::Transaction(db_); }
  // The connection, for callers that manage transactions themselves (JobQueue's group
  // commit).
  sqlite::Database& database() { return db_; }

  void insert_sweep(const SweepRow& sweep);
  std::optional<SweepRow> find_sweep(const std::string& id);
  // The sweeps whose id is `reference`, or whose name is, or whose id starts with it, oldest
  // first.
  std::vector<SweepRow> find_sweeps_by_reference(const std::string& reference);
  std::vector<SweepRow> list_sweeps();
  void set_sweep_cancelled(const std::string& id);

  // Inserts a new job with its canonical parameters and returns its id.
  int64_t insert_job(const JobRow& job, const v1::JobParams& params);
  v1::JobParams job_params(int64_t id);
  std::optional<JobRow> find_job(int64_t id);
  std::optional<JobRow> find_job_by_hash(const std::string& params_hash);
  // Writes every mutable column of the job (state, attempts, lease, progress, error, priority).
  void update_job(const JobRow& job, int64_t now_unix_ms);
  // The queued job to run next: highest priority, then oldest.
  std::optional<int64_t> next_queued_job();
  // Jobs leased to this worker id now.
  int leases_held(const std::string& owner);
  // Every leased job with its holder, once per sweep holding it, in job id order.
  std::vector<LeasedJob> leased_jobs();
  // Leased jobs whose lease expired before `now`.
  std::vector<int64_t> expired_leases(int64_t now_unix_ms);

  void link_sweep_job(const std::string& sweep_id, int64_t job_id, const GridPoint& point,
                      int sample);
  std::vector<SweepJob> sweep_jobs(const std::string& sweep_id);
  // The sweep's jobs in job id order with their seeds and last change, from the jobs and
  // sweep_jobs tables alone.
  std::vector<ListedJob> list_sweep_jobs(const std::string& sweep_id);
  // Jobs of the sweep counted by state, in one aggregate query.
  std::vector<StateCount> sweep_counts(const std::string& sweep_id);
  // The last errors of up to `limit` failed jobs of the sweep, each prefixed with its grid
  // point ("mu=0.1 gamma0=0.01 sample=0: ...", led by "omega=... " and "phi=... " in a sweep
  // whose jobs differ in them).
  std::vector<std::string> sweep_errors(const std::string& sweep_id, int limit);
  // Max priority over the live (not cancelled) sweeps holding the job; nullopt if none.
  std::optional<int> live_priority(int64_t job_id);
  // The sweep's jobs at (mu, gamma0, sample), and at omega and phi where given: several when
  // the sweep lists several values of an axis that was not given.
  std::vector<SweepJob> find_sweep_jobs(const std::string& sweep_id, double mu, double gamma0,
                                        int sample, std::optional<double> omega,
                                        std::optional<double> phi);

  // Stores a new row. REQUIRES: the job has no row of that cycle yet (an acknowledged row is
  // never overwritten: JobQueue compares a resend with cycle()).
  void insert_cycle(int64_t job_id, const v1::CycleRow& row, int64_t now_unix_ms);
  // The job's rows of cycles first..last (all by default), in cycle order.
  std::vector<v1::CycleRow> cycles(int64_t job_id, int first = 1,
                                   int last = std::numeric_limits<int>::max());
  std::optional<v1::CycleRow> cycle(int64_t job_id, int cycle);
  // How many of cycles first..last the job has rows of.
  int count_cycles(int64_t job_id, int first, int last);
  int64_t cycle_count();
  RecentCycles recent_cycles(const std::string& sweep_id, int64_t since_unix_ms);

  // The latest checkpoint per job (a new one replaces the old).
  void put_checkpoint(int64_t job_id, int cycles_done, const std::string& state,
                      int64_t now_unix_ms);
  std::optional<StoredCheckpoint> checkpoint(int64_t job_id);
  void delete_checkpoint(int64_t job_id);

  void put_result(int64_t job_id, const v1::JobSummary& summary, int64_t now_unix_ms);
  // The summary with its trajectories.
  std::optional<v1::JobSummary> result(int64_t job_id);

 private:
  // A cached prepared statement, reset when the Query goes out of scope so that no read
  // statement keeps a transaction open.
  class Query {
   public:
    explicit Query(sqlite::Statement& statement) : statement_(statement) {}
    ~Query() { statement_.reset(); }
    Query(const Query&) = delete;
    Query& operator=(const Query&) = delete;
    sqlite::Statement* operator->() { return &statement_; }
    sqlite::Statement& row() { return statement_; }

   private:
    sqlite::Statement& statement_;
  };
  Query query(const char* sql);
  void migrate();
  // Migration 4's data: each sweep_jobs row's omega and phi, from its job's parameters.
  void fill_grid_axes();
  void upgrade_stored_jobs();
  JobRow read_job(sqlite::Statement& row, int first_column);
  SweepJob read_sweep_job(sqlite::Statement& row);
  void check_integrity(const std::string& path);

  DatabaseLock lock_;  // before db_: no second server so much as opens the file
  sqlite::Database db_;
  std::map<const char*, std::unique_ptr<sqlite::Statement>> statements_;
};

}  // namespace granrheo::server
