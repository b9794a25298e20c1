#include "server/store.h"

#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>

#include <cstdio>
#include <map>
#include <stdexcept>

#include "granrheo/contract/job_params.h"
#include "server/validation.h"

namespace granrheo::server {

namespace {

// Migration k takes the schema from version k to k + 1; each runs in its own transaction
// with the new user_version, so a crash mid-migration leaves the previous version intact.
const char* const kMigrations[] = {
    R"sql(
CREATE TABLE sweeps (
  id              TEXT PRIMARY KEY,
  name            TEXT NOT NULL,
  priority        INTEGER NOT NULL,
  state           TEXT NOT NULL CHECK (state IN ('active', 'cancelled')),
  created_unix_ms INTEGER NOT NULL,
  spec_json       TEXT NOT NULL
);
CREATE TABLE jobs (
  id                   INTEGER PRIMARY KEY,
  params_hash          TEXT NOT NULL UNIQUE,
  params_json          TEXT NOT NULL,
  mu                   REAL NOT NULL,
  gamma0               REAL NOT NULL,
  seed                 INTEGER NOT NULL,
  cycles_total         INTEGER NOT NULL,
  priority             INTEGER NOT NULL,
  state                TEXT NOT NULL
                       CHECK (state IN ('queued', 'leased', 'done', 'failed', 'cancelled')),
  attempts             INTEGER NOT NULL DEFAULT 0,
  lease_id             TEXT,
  lease_owner          TEXT,
  lease_expiry_unix_ms INTEGER,
  cycles_done          INTEGER NOT NULL DEFAULT 0,
  last_error           TEXT,
  created_unix_ms      INTEGER NOT NULL,
  updated_unix_ms      INTEGER NOT NULL
);
CREATE INDEX jobs_by_queue_order ON jobs (state, priority DESC, id);
CREATE INDEX jobs_by_lease_expiry ON jobs (state, lease_expiry_unix_ms);
CREATE TABLE sweep_jobs (
  sweep_id TEXT NOT NULL REFERENCES sweeps (id),
  job_id   INTEGER NOT NULL REFERENCES jobs (id),
  mu       REAL NOT NULL,
  gamma0   REAL NOT NULL,
  sample   INTEGER NOT NULL,
  PRIMARY KEY (sweep_id, job_id)
) WITHOUT ROWID;
CREATE INDEX sweep_jobs_by_job ON sweep_jobs (job_id);
CREATE TABLE cycles (
  job_id                 INTEGER NOT NULL REFERENCES jobs (id),
  cycle                  INTEGER NOT NULL,
  storage_modulus        REAL NOT NULL,
  loss_modulus           REAL NOT NULL,
  loop_area              REAL NOT NULL,
  loop_area_raw          REAL NOT NULL,
  dr                     REAL NOT NULL,
  msd                    REAL,
  work                   REAL NOT NULL,
  dissipation            REAL NOT NULL,
  dissipation_normal     REAL NOT NULL,
  dissipation_tangential REAL NOT NULL,
  dissipation_sliding    REAL NOT NULL,
  dissipation_frozen     REAL NOT NULL,
  stored_energy_change   REAL NOT NULL,
  contacts               REAL NOT NULL,
  sliding_fraction       REAL NOT NULL,
  pressure               REAL NOT NULL,
  kinetic_temperature    REAL NOT NULL,
  steps                  INTEGER NOT NULL,
  wall_seconds           REAL NOT NULL,
  stored_unix_ms         INTEGER NOT NULL,
  PRIMARY KEY (job_id, cycle)
) WITHOUT ROWID;
CREATE TABLE checkpoints (
  job_id         INTEGER PRIMARY KEY REFERENCES jobs (id),
  cycles_done    INTEGER NOT NULL,
  state          BLOB NOT NULL,
  stored_unix_ms INTEGER NOT NULL
);
CREATE TABLE results (
  job_id            INTEGER PRIMARY KEY REFERENCES jobs (id),
  storage_modulus   REAL NOT NULL,
  loss_modulus      REAL NOT NULL,
  loop_area         REAL NOT NULL,
  diffusion         REAL,
  dr_over_gamma0    REAL NOT NULL,
  reversible        INTEGER NOT NULL,
  early_stopped     INTEGER NOT NULL,
  cycles_saved      INTEGER NOT NULL,
  steps             INTEGER NOT NULL,
  wall_seconds      REAL NOT NULL,
  steps_per_second  REAL NOT NULL,
  dt_effective      REAL NOT NULL,
  trajectories      BLOB NOT NULL,
  stored_unix_ms    INTEGER NOT NULL
);
)sql",
    // 2: whether the current lease has seen a report, and how many leases expired without
    // any (a lease that never reached its worker is not a failed attempt).
    R"sql(
ALTER TABLE jobs ADD COLUMN lease_reported INTEGER NOT NULL DEFAULT 0;
ALTER TABLE jobs ADD COLUMN unreported_leases INTEGER NOT NULL DEFAULT 0;
)sql",
    // 3: the robust per-cycle displacement (median of |dr_i - m|), NULL for older rows
    // (kAddedCycleFields in store.h lists it for the resent-row check).
    R"sql(
ALTER TABLE cycles ADD COLUMN dr_robust REAL;
)sql",
    // 4: omega and phi of each sweep's job (sweep axes like mu and gamma0); older rows are
    // filled from their job's parameters by fill_grid_axes() in the same transaction.
    R"sql(
ALTER TABLE sweep_jobs ADD COLUMN omega REAL;
ALTER TABLE sweep_jobs ADD COLUMN phi REAL;
)sql",
    // 5: G'_0 of the job's packing from its stiffness matrix (a serialised
    // LinearResponseSummary), NULL where the job did not ask for it.
    R"sql(
ALTER TABLE results ADD COLUMN linear_response BLOB;
)sql",
    // 6: the build of the worker that computed the result (JobSummary.build_version), ''
    // for rows stored before workers reported it.
    R"sql(
ALTER TABLE results ADD COLUMN build_version TEXT NOT NULL DEFAULT '';
)sql",
    // 7: contact_law and equations became enums of the API. No column changes: the stored
    // sweeps and jobs are rewritten in this build's spelling, each job in this build's canonical
    // form with its new hash, and the checkpoints bound to the new hashes, by
    // upgrade_stored_jobs() in the same transaction.
    R"sql(
-- rows only
)sql",
    // 8: the dissipation channels are booked only by jobs that ask for them
    // (protocol.dissipation_channels), so their five columns may be NULL: the cycles table
    // rebuilt with the same columns in the same order (SQLite cannot drop a NOT NULL).
    R"sql(
CREATE TABLE cycles_8 (
  job_id                 INTEGER NOT NULL REFERENCES jobs (id),
  cycle                  INTEGER NOT NULL,
  storage_modulus        REAL NOT NULL,
  loss_modulus           REAL NOT NULL,
  loop_area              REAL NOT NULL,
  loop_area_raw          REAL NOT NULL,
  dr                     REAL NOT NULL,
  msd                    REAL,
  work                   REAL NOT NULL,
  dissipation            REAL,
  dissipation_normal     REAL,
  dissipation_tangential REAL,
  dissipation_sliding    REAL,
  dissipation_frozen     REAL,
  stored_energy_change   REAL NOT NULL,
  contacts               REAL NOT NULL,
  sliding_fraction       REAL NOT NULL,
  pressure               REAL NOT NULL,
  kinetic_temperature    REAL NOT NULL,
  steps                  INTEGER NOT NULL,
  wall_seconds           REAL NOT NULL,
  stored_unix_ms         INTEGER NOT NULL,
  dr_robust              REAL,
  PRIMARY KEY (job_id, cycle)
) WITHOUT ROWID;
INSERT INTO cycles_8 SELECT * FROM cycles;
DROP TABLE cycles;
ALTER TABLE cycles_8 RENAME TO cycles;
)sql",
};

// The JSON of a message stored before schema 7, whose protocol spelt its contact law and
// equations as text ("paper", "newton"), in this build's enum names ("CONTACT_LAW_PAPER");
// any other JSON unchanged in meaning. Numbers survive exactly: the JSON printer writes every
// 64-bit integer as a string, and every double as the shortest text that reads back as it.
std::string upgrade_enum_spelling(const std::string& json) {
  google::protobuf::Struct tree;
  if (!google::protobuf::util::JsonStringToMessage(json, &tree).ok()) {
    throw std::runtime_error("corrupt JSON in the database");
  }
  const auto upgrade = [](google::protobuf::Struct* object, auto& self) -> void {
    for (auto& [key, value] : *object->mutable_fields()) {
      if (value.has_struct_value()) {
        self(value.mutable_struct_value(), self);
      } else if (value.kind_case() == google::protobuf::Value::kStringValue) {
        const std::string& text = value.string_value();
        if (key == "contact_law" && (text == "paper" || text == "lammps")) {
          value.set_string_value(text == "paper" ? "CONTACT_LAW_PAPER" : "CONTACT_LAW_LAMMPS");
        } else if (key == "equations" && (text == "sllod" || text == "newton")) {
          value.set_string_value(text == "sllod" ? "EQUATIONS_SLLOD" : "EQUATIONS_NEWTON");
        }
      }
    }
  };
  upgrade(&tree, upgrade);
  std::string upgraded;
  if (!google::protobuf::util::MessageToJsonString(tree, &upgraded).ok()) {
    throw std::runtime_error("cannot write upgraded JSON");
  }
  return upgraded;
}

std::string to_json(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  std::string json;
  if (!google::protobuf::util::MessageToJsonString(message, &json, options).ok()) {
    throw std::runtime_error("cannot write " + message.GetTypeName() + " as JSON");
  }
  return json;
}

void from_json(const std::string& json, google::protobuf::Message* message) {
  if (!google::protobuf::util::JsonStringToMessage(json, message).ok()) {
    throw std::runtime_error("corrupt " + message->GetTypeName() + " JSON in the database");
  }
}

// The CycleRow fields stored as columns of `cycles` (all but `cycle`, the key), in
// declaration order; the column names are the field names.
std::vector<const google::protobuf::FieldDescriptor*> cycle_value_fields() {
  std::vector<const google::protobuf::FieldDescriptor*> fields;
  const auto* descriptor = v1::CycleRow::descriptor();
  for (int i = 0; i < descriptor->field_count(); ++i) {
    if (descriptor->field(i)->name() != "cycle") fields.push_back(descriptor->field(i));
  }
  return fields;
}

const std::string& insert_cycle_sql() {
  static const std::string sql = [] {
    std::string columns, values;
    for (const auto* field : cycle_value_fields()) {
      columns += ", " + field->name();
      values += ", ?";
    }
    return "INSERT INTO cycles (job_id, cycle" + columns + ", stored_unix_ms) VALUES (?, ?" +
           values + ", ?)";
  }();
  return sql;
}

const std::string& select_cycles_sql() {
  static const std::string sql = [] {
    std::string columns;
    for (const auto* field : cycle_value_fields()) columns += ", " + field->name();
    return "SELECT cycle" + columns + " FROM cycles WHERE job_id = ?1 AND cycle >= ?2 AND " +
           "cycle <= ?3 ORDER BY cycle";
  }();
  return sql;
}

constexpr const char* kJobColumns =
    "j.id, j.params_hash, j.cycles_total, j.priority, j.state, j.attempts, "
    "j.lease_id, j.lease_owner, j.lease_expiry_unix_ms, j.cycles_done, j.last_error, "
    "j.created_unix_ms, j.lease_reported, j.unreported_leases";
// How many columns kJobColumns lists (read_job reads them; a join's own columns follow).
constexpr int kJobColumnCount = 14;

}  // namespace

const char* job_state_name(v1::JobState state) {
  switch (state) {
    case v1::QUEUED:
      return "queued";
    case v1::LEASED:
      return "leased";
    case v1::DONE:
      return "done";
    case v1::FAILED:
      return "failed";
    case v1::CANCELLED:
      return "cancelled";
    default:
      throw std::invalid_argument("job state " + std::to_string(state) + " has no name");
  }
}

v1::JobState parse_job_state(const std::string& text) {
  for (v1::JobState state : {v1::QUEUED, v1::LEASED, v1::DONE, v1::FAILED, v1::CANCELLED}) {
    if (text == job_state_name(state)) return state;
  }
  throw std::runtime_error("unknown job state '" + text + "' in the database");
}

namespace {

std::string damaged(const std::string& path, const std::string& finding) {
  return "database " + path + " is damaged (" + finding +
         "); the server does not start on it. Keep a copy of the file, then recover what is "
         "readable into a new one: `sqlite3 " +
         path + " .recover | sqlite3 " + path + ".recovered`, check it with `sqlite3 " + path +
         ".recovered 'PRAGMA integrity_check'` and start with --db " + path + ".recovered";
}

}  // namespace

Store::Store(const std::string& path) : lock_(path), db_(path) {
  // SQLite opens a file it may not write read-only without a word; every write would fail.
  if (sqlite3_db_readonly(db_.handle(), "main") == 1) {
    throw std::runtime_error("database " + path +
                             " is read-only (its permissions or its file system refuse "
                             "writes); the server must write it");
  }
  try {
    // WAL: readers never block the writer, and a commit is one append to the log. FULL
    // sync: a committed (and so acknowledged) row survives a power cut, not just a kill.
    db_.execute("PRAGMA journal_mode = WAL");
    db_.execute("PRAGMA synchronous = FULL");
    db_.execute("PRAGMA foreign_keys = ON");
    db_.execute("PRAGMA busy_timeout = 5000");
    check_integrity(path);
  } catch (const sqlite::SqliteError& error) {
    const int primary = error.code() & 0xff;
    if (primary == SQLITE_CORRUPT || primary == SQLITE_NOTADB)
      throw std::runtime_error(damaged(path, error.what()));
    throw;
  }
  migrate();
}

// quick_check reads every page and checks its structure (not that indexes match their
// tables, which integrity_check adds at many times the cost): bytes overwritten in the
// middle of the file show here instead of as rows silently missing from a query.
void Store::check_integrity(const std::string& path) {
  std::string findings;
  try {
    sqlite::Statement check(db_, "PRAGMA quick_check(3)");
    while (check.step()) {
      const std::string line = check.column_text(0);
      if (line == "ok") return;
      findings += (findings.empty() ? "" : "; ") + line;
    }
  } catch (const sqlite::SqliteError& error) {
    findings = error.what();  // a page so broken that the check itself stops on it
  }
  throw std::runtime_error(damaged(path, "PRAGMA quick_check: " + findings));
}

Store::~Store() = default;

Store::Query Store::query(const char* sql) {
  auto& statement = statements_[sql];
  if (!statement) statement = std::make_unique<sqlite::Statement>(db_, sql);
  return Query(*statement);
}

int Store::schema_version() {
  sqlite::Statement statement(db_, "PRAGMA user_version");
  statement.step();
  return statement.column_int(0);
}

void Store::migrate() {
  constexpr int kKnown = static_cast<int>(std::size(kMigrations));
  static_assert(kKnown == kSchemaVersion);
  int version = schema_version();
  if (version > kKnown) {
    throw std::runtime_error("database schema version " + std::to_string(version) +
                             " is newer than this server's (" + std::to_string(kKnown) +
                             "): use a newer granrheo-server");
  }
  for (; version < kKnown; ++version) {
    sqlite::Transaction transaction(db_);
    db_.execute(kMigrations[version]);
    if (version == 3) fill_grid_axes();
    if (version == 6) upgrade_stored_jobs();
    // PRAGMA takes no bound parameters; the value is this program's own integer.
    db_.execute("PRAGMA user_version = " + std::to_string(version + 1));
    transaction.commit();
  }
}

void Store::fill_grid_axes() {
  // The job's stored parameters are its canonical protocol, so these are the exact values it
  // ran with (parsed here, not by SQL's JSON functions, so that no digit is lost).
  sqlite::Statement rows(db_,
                         "SELECT s.sweep_id, s.job_id, j.params_json FROM sweep_jobs s "
                         "JOIN jobs j ON j.id = s.job_id");
  sqlite::Statement update(db_,
                           "UPDATE sweep_jobs SET omega = ?, phi = ? WHERE sweep_id = ? AND "
                           "job_id = ?");
  struct Link {
    std::string sweep_id;
    int64_t job_id;
    v1::JobParams params;
  };
  std::vector<Link> links;  // read in full before the first update changes the table
  while (rows.step()) {
    links.push_back({rows.column_text(0), rows.column_int64(1), {}});
    from_json(upgrade_enum_spelling(rows.column_text(2)), &links.back().params);
  }
  for (const Link& link : links) {
    update.bind(1, link.params.protocol().omega())
        .bind(2, link.params.protocol().phi())
        .bind(3, link.sweep_id)
        .bind(4, link.job_id);
    update.run();
    update.reset();
  }
}

void Store::upgrade_stored_jobs() {
  struct Row {
    int64_t id;
    std::string text;
  };
  const auto read_all = [this](const char* sql) {
    std::vector<Row> rows;  // read in full before the first update changes the table
    sqlite::Statement select(db_, sql);
    while (select.step()) rows.push_back({select.column_int64(0), select.column_text(1)});
    return rows;
  };
  sqlite::Statement update_sweep(db_, "UPDATE sweeps SET spec_json = ? WHERE rowid = ?");
  for (const Row& row : read_all("SELECT rowid, spec_json FROM sweeps")) {
    v1::SweepSpec spec;
    from_json(upgrade_enum_spelling(row.text), &spec);
    update_sweep.bind(1, to_json(spec)).bind(2, row.id);
    update_sweep.run();
    update_sweep.reset();
  }
  // Old hash -> new, for the checkpoints that name it.
  std::map<std::string, std::string> new_hashes;
  sqlite::Statement update_job(db_,
                               "UPDATE jobs SET params_json = ?, params_hash = ? WHERE id = ?");
  sqlite::Statement old_hash(db_, "SELECT params_hash FROM jobs WHERE id = ?");
  for (const Row& row : read_all("SELECT id, params_json FROM jobs")) {
    v1::JobParams stored;
    from_json(upgrade_enum_spelling(row.text), &stored);
    const v1::JobParams canonical = contract::to_job_params(contract::to_params(stored));
    const std::string hash = canonical_hash(canonical);
    old_hash.bind(1, row.id);
    old_hash.step();
    new_hashes[old_hash.column_text(0)] = hash;
    old_hash.reset();
    update_job.bind(1, to_json(canonical)).bind(2, hash).bind(3, row.id);
    update_job.run();
    update_job.reset();
  }
  sqlite::Statement update_checkpoint(db_, "UPDATE checkpoints SET state = ? WHERE job_id = ?");
  sqlite::Statement checkpoints(db_, "SELECT job_id, state FROM checkpoints");
  std::vector<std::pair<int64_t, std::string>> states;
  while (checkpoints.step()) {
    states.emplace_back(checkpoints.column_int64(0), checkpoints.column_blob(1));
  }
  for (auto& [job_id, bytes] : states) {
    v1::CheckpointState state;
    // A state that does not parse, or names no known hash, is left to the lease's own check
    // (the worker then starts the job afresh).
    if (!state.ParseFromString(bytes)) continue;
    const auto found = new_hashes.find(state.params_hash());
    if (found == new_hashes.end()) continue;
    state.set_params_hash(found->second);
    update_checkpoint.bind_blob(1, state.SerializeAsString()).bind(2, job_id);
    update_checkpoint.run();
    update_checkpoint.reset();
  }
}

void Store::insert_sweep(const SweepRow& sweep) {
  auto q = query(
      "INSERT INTO sweeps (id, name, priority, state, created_unix_ms, spec_json) "
      "VALUES (?, ?, ?, ?, ?, ?)");
  q->bind(1, sweep.id)
      .bind(2, sweep.name)
      .bind(3, sweep.priority)
      .bind(4, sweep.cancelled ? "cancelled" : "active")
      .bind(5, sweep.created_unix_ms)
      .bind(6, to_json(sweep.spec));
  q->run();
}

namespace {
SweepRow read_sweep(sqlite::Statement& row) {
  SweepRow sweep;
  sweep.id = row.column_text(0);
  sweep.name = row.column_text(1);
  sweep.priority = row.column_int(2);
  sweep.cancelled = row.column_text(3) == "cancelled";
  sweep.created_unix_ms = row.column_int64(4);
  from_json(row.column_text(5), &sweep.spec);
  return sweep;
}
}  // namespace

std::optional<SweepRow> Store::find_sweep(const std::string& id) {
  auto q = query(
      "SELECT id, name, priority, state, created_unix_ms, spec_json FROM sweeps WHERE id = ?");
  q->bind(1, id);
  if (!q->step()) return std::nullopt;
  return read_sweep(q.row());
}

std::vector<SweepRow> Store::find_sweeps_by_reference(const std::string& reference) {
  auto q = query(
      "SELECT id, name, priority, state, created_unix_ms, spec_json FROM sweeps "
      "WHERE id = ?1 OR name = ?1 OR substr(id, 1, length(?1)) = ?1 "
      "ORDER BY created_unix_ms, id");
  q->bind(1, reference);
  std::vector<SweepRow> sweeps;
  while (q->step()) sweeps.push_back(read_sweep(q.row()));
  return sweeps;
}

std::vector<SweepRow> Store::list_sweeps() {
  auto q = query(
      "SELECT id, name, priority, state, created_unix_ms, spec_json FROM sweeps "
      "ORDER BY created_unix_ms, id");
  std::vector<SweepRow> sweeps;
  while (q->step()) sweeps.push_back(read_sweep(q.row()));
  return sweeps;
}

void Store::set_sweep_cancelled(const std::string& id) {
  auto q = query("UPDATE sweeps SET state = 'cancelled' WHERE id = ?");
  q->bind(1, id);
  q->run();
}

int64_t Store::insert_job(const JobRow& job, const v1::JobParams& params) {
  auto q = query(
      "INSERT INTO jobs (params_hash, params_json, mu, gamma0, seed, cycles_total, priority, "
      "state, attempts, cycles_done, created_unix_ms, updated_unix_ms) "
      "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
  q->bind(1, job.params_hash)
      .bind(2, to_json(params))
      .bind(3, params.mu())
      .bind(4, params.gamma0())
      // SQLite integers are signed 64-bit; a seed above 2^63 is stored as its bit pattern.
      .bind(5, static_cast<int64_t>(params.seed()))
      .bind(6, job.cycles_total)
      .bind(7, job.priority)
      .bind(8, job_state_name(job.state))
      .bind(9, job.attempts)
      .bind(10, job.cycles_done)
      .bind(11, job.created_unix_ms)
      .bind(12, job.created_unix_ms);
  q->run();
  return db_.last_insert_rowid();
}

JobRow Store::read_job(sqlite::Statement& row, int c) {
  JobRow job;
  job.id = row.column_int64(c);
  job.params_hash = row.column_text(c + 1);
  job.cycles_total = row.column_int(c + 2);
  job.priority = row.column_int(c + 3);
  job.state = parse_job_state(row.column_text(c + 4));
  job.attempts = row.column_int(c + 5);
  job.lease_id = row.column_text(c + 6);
  job.lease_owner = row.column_text(c + 7);
  job.lease_expiry_unix_ms = row.column_int64(c + 8);
  job.cycles_done = row.column_int(c + 9);
  job.last_error = row.column_text(c + 10);
  job.created_unix_ms = row.column_int64(c + 11);
  job.lease_reported = row.column_int(c + 12) != 0;
  job.unreported_leases = row.column_int(c + 13);
  return job;
}

std::optional<JobRow> Store::find_job(int64_t id) {
  static const std::string sql = std::string("SELECT ") + kJobColumns + " FROM jobs j WHERE id = ?";
  auto q = query(sql.c_str());
  q->bind(1, id);
  if (!q->step()) return std::nullopt;
  return read_job(q.row(), 0);
}

v1::JobParams Store::job_params(int64_t id) {
  auto q = query("SELECT params_json FROM jobs WHERE id = ?");
  q->bind(1, id);
  if (!q->step()) throw std::runtime_error("no job " + std::to_string(id));
  v1::JobParams params;
  from_json(q->column_text(0), &params);
  return params;
}

std::optional<JobRow> Store::find_job_by_hash(const std::string& params_hash) {
  static const std::string sql =
      std::string("SELECT ") + kJobColumns + " FROM jobs j WHERE params_hash = ?";
  auto q = query(sql.c_str());
  q->bind(1, params_hash);
  if (!q->step()) return std::nullopt;
  return read_job(q.row(), 0);
}

void Store::update_job(const JobRow& job, int64_t now_unix_ms) {
  auto q = query(
      "UPDATE jobs SET priority = ?, state = ?, attempts = ?, lease_id = ?, lease_owner = ?, "
      "lease_expiry_unix_ms = ?, cycles_done = ?, last_error = ?, updated_unix_ms = ?, "
      "lease_reported = ?, unreported_leases = ? WHERE id = ?");
  q->bind(1, job.priority).bind(2, job_state_name(job.state)).bind(3, job.attempts);
  if (job.lease_id.empty()) {
    q->bind_null(4).bind_null(5).bind_null(6);
  } else {
    q->bind(4, job.lease_id).bind(5, job.lease_owner).bind(6, job.lease_expiry_unix_ms);
  }
  q->bind(7, job.cycles_done);
  if (job.last_error.empty()) {
    q->bind_null(8);
  } else {
    q->bind(8, job.last_error);
  }
  q->bind(9, now_unix_ms)
      .bind(10, job.lease_reported ? 1 : 0)
      .bind(11, job.unreported_leases)
      .bind(12, job.id);
  q->run();
}

std::optional<int64_t> Store::next_queued_job() {
  auto q = query("SELECT id FROM jobs WHERE state = 'queued' ORDER BY priority DESC, id LIMIT 1");
  if (!q->step()) return std::nullopt;
  return q->column_int64(0);
}

std::vector<int64_t> Store::expired_leases(int64_t now_unix_ms) {
  auto q = query("SELECT id FROM jobs WHERE state = 'leased' AND lease_expiry_unix_ms < ?");
  q->bind(1, now_unix_ms);
  std::vector<int64_t> ids;
  while (q->step()) ids.push_back(q->column_int64(0));
  return ids;
}

std::vector<LeasedJob> Store::leased_jobs() {
  auto q = query(
      "SELECT j.id, j.lease_owner, j.updated_unix_ms, s.sweep_id FROM jobs j "
      "JOIN sweep_jobs s ON s.job_id = j.id WHERE j.state = 'leased' ORDER BY j.id, s.sweep_id");
  std::vector<LeasedJob> jobs;
  while (q->step()) {
    jobs.push_back({q->column_int64(0), q->column_text(1), q->column_int64(2), q->column_text(3)});
  }
  return jobs;
}

int Store::leases_held(const std::string& owner) {
  auto q = query("SELECT count(*) FROM jobs WHERE state = 'leased' AND lease_owner = ?");
  q->bind(1, owner);
  q->step();
  return q->column_int(0);
}

void Store::link_sweep_job(const std::string& sweep_id, int64_t job_id, const GridPoint& point,
                           int sample) {
  auto q = query(
      "INSERT INTO sweep_jobs (sweep_id, job_id, mu, gamma0, sample, omega, phi) "
      "VALUES (?, ?, ?, ?, ?, ?, ?)");
  q->bind(1, sweep_id)
      .bind(2, job_id)
      .bind(3, point.mu)
      .bind(4, point.gamma0)
      .bind(5, sample)
      .bind(6, point.omega)
      .bind(7, point.phi);
  q->run();
}

namespace {
// A SweepJob from a row of kJobColumns followed by s.mu, s.gamma0, s.sample, s.omega, s.phi.
constexpr const char* kSweepJobColumns = ", s.mu, s.gamma0, s.sample, s.omega, s.phi";
}  // namespace

std::vector<SweepJob> Store::sweep_jobs(const std::string& sweep_id) {
  static const std::string sql = std::string("SELECT ") + kJobColumns + kSweepJobColumns +
                                 " FROM sweep_jobs s "
                                 "JOIN jobs j ON j.id = s.job_id WHERE s.sweep_id = ? "
                                 "ORDER BY j.id";
  auto q = query(sql.c_str());
  q->bind(1, sweep_id);
  std::vector<SweepJob> jobs;
  while (q->step()) jobs.push_back(read_sweep_job(q.row()));
  return jobs;
}

std::vector<ListedJob> Store::list_sweep_jobs(const std::string& sweep_id) {
  static const std::string sql = std::string("SELECT ") + kJobColumns + kSweepJobColumns +
                                 ", j.seed, j.updated_unix_ms FROM sweep_jobs s "
                                 "JOIN jobs j ON j.id = s.job_id WHERE s.sweep_id = ? "
                                 "ORDER BY j.id";
  auto q = query(sql.c_str());
  q->bind(1, sweep_id);
  std::vector<ListedJob> jobs;
  while (q->step()) {
    ListedJob job;
    job.entry = read_sweep_job(q.row());
    // Stored as its signed 64-bit bit pattern (insert_job).
    job.seed = static_cast<uint64_t>(q->column_int64(kJobColumnCount + 5));
    job.updated_unix_ms = q->column_int64(kJobColumnCount + 6);
    jobs.push_back(std::move(job));
  }
  return jobs;
}

SweepJob Store::read_sweep_job(sqlite::Statement& row) {
  SweepJob job;
  job.job = read_job(row, 0);
  job.mu = row.column_double(kJobColumnCount);
  job.gamma0 = row.column_double(kJobColumnCount + 1);
  job.sample = row.column_int(kJobColumnCount + 2);
  job.omega = row.column_double(kJobColumnCount + 3);
  job.phi = row.column_double(kJobColumnCount + 4);
  return job;
}

std::vector<StateCount> Store::sweep_counts(const std::string& sweep_id) {
  // A cancelled sweep counts its unfinished jobs as cancelled: it waits for nothing, even
  // when another sweep still runs a job they share.
  auto q = query(
      "SELECT CASE WHEN w.state = 'cancelled' AND j.state IN ('queued', 'leased') "
      "THEN 'cancelled' ELSE j.state END AS seen, count(*), sum(j.cycles_total), "
      "sum(CASE WHEN j.state = 'done' THEN j.cycles_total "
      "ELSE min(j.cycles_done, j.cycles_total) END) "
      "FROM sweep_jobs s JOIN jobs j ON j.id = s.job_id JOIN sweeps w ON w.id = s.sweep_id "
      "WHERE s.sweep_id = ? GROUP BY seen");
  q->bind(1, sweep_id);
  std::vector<StateCount> counts;
  while (q->step()) {
    counts.push_back({parse_job_state(q->column_text(0)), q->column_int(1), q->column_int64(2),
                      q->column_int64(3)});
  }
  return counts;
}

std::vector<std::string> Store::sweep_errors(const std::string& sweep_id, int limit) {
  // omega and phi are named only in a sweep whose jobs differ in them.
  auto q = query(
      "SELECT s.mu, s.gamma0, s.sample, j.last_error, s.omega, s.phi, "
      "(SELECT count(DISTINCT omega) FROM sweep_jobs WHERE sweep_id = ?1), "
      "(SELECT count(DISTINCT phi) FROM sweep_jobs WHERE sweep_id = ?1) FROM sweep_jobs s "
      "JOIN jobs j ON j.id = s.job_id WHERE s.sweep_id = ?1 AND j.state = 'failed' "
      "ORDER BY j.id LIMIT ?2");
  q->bind(1, sweep_id).bind(2, limit);
  std::vector<std::string> errors;
  while (q->step()) {
    char where[160];
    char omega[40] = "", phi[40] = "";
    if (q->column_int(6) > 1) std::snprintf(omega, sizeof omega, "omega=%g ", q->column_double(4));
    if (q->column_int(7) > 1) std::snprintf(phi, sizeof phi, "phi=%g ", q->column_double(5));
    std::snprintf(where, sizeof where, "%s%smu=%g gamma0=%g sample=%d: ", omega, phi,
                  q->column_double(0), q->column_double(1), q->column_int(2));
    errors.push_back(where + q->column_text(3));
  }
  return errors;
}

std::vector<SweepJob> Store::find_sweep_jobs(const std::string& sweep_id, double mu, double gamma0,
                                             int sample, std::optional<double> omega,
                                             std::optional<double> phi) {
  // Grid values are matched to a relative 1e-9 so that "0.1" typed again finds the 0.1
  // submitted, whatever decimal spelling either side used; an axis not given matches all.
  static const std::string sql =
      std::string("SELECT ") + kJobColumns + kSweepJobColumns +
      " FROM sweep_jobs s JOIN jobs j ON j.id = s.job_id "
      "WHERE s.sweep_id = ?1 AND s.sample = ?4 "
      "AND abs(s.mu - ?2) <= 1e-9 * abs(?2) AND abs(s.gamma0 - ?3) <= 1e-9 * abs(?3) "
      "AND (?5 IS NULL OR abs(s.omega - ?5) <= 1e-9 * abs(?5)) "
      "AND (?6 IS NULL OR abs(s.phi - ?6) <= 1e-9 * abs(?6)) ORDER BY j.id";
  auto q = query(sql.c_str());
  q->bind(1, sweep_id).bind(2, mu).bind(3, gamma0).bind(4, sample).bind(5, omega).bind(6, phi);
  std::vector<SweepJob> jobs;
  while (q->step()) jobs.push_back(read_sweep_job(q.row()));
  return jobs;
}

std::optional<int> Store::live_priority(int64_t job_id) {
  auto q = query(
      "SELECT max(w.priority) FROM sweep_jobs s JOIN sweeps w ON w.id = s.sweep_id "
      "WHERE s.job_id = ? AND w.state = 'active'");
  q->bind(1, job_id);
  if (!q->step() || q->is_null(0)) return std::nullopt;
  return q->column_int(0);
}

void Store::insert_cycle(int64_t job_id, const v1::CycleRow& row, int64_t now_unix_ms) {
  auto q = query(insert_cycle_sql().c_str());
  q->bind(1, job_id).bind(2, row.cycle());
  const auto* reflection = row.GetReflection();
  int index = 3;
  for (const auto* field : cycle_value_fields()) {
    if (field->has_presence() && !reflection->HasField(row, field)) {
      q->bind_null(index);
    } else if (field->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE) {
      q->bind(index, reflection->GetDouble(row, field));
    } else {
      q->bind(index, reflection->GetInt64(row, field));
    }
    ++index;
  }
  q->bind(index, now_unix_ms);
  q->run();
}

std::vector<v1::CycleRow> Store::cycles(int64_t job_id, int first, int last) {
  auto q = query(select_cycles_sql().c_str());
  q->bind(1, job_id).bind(2, first).bind(3, last);
  const auto fields = cycle_value_fields();
  std::vector<v1::CycleRow> rows;
  while (q->step()) {
    v1::CycleRow row;
    row.set_cycle(q->column_int(0));
    const auto* reflection = row.GetReflection();
    for (size_t i = 0; i < fields.size(); ++i) {
      const int column = static_cast<int>(i) + 1;
      if (q->is_null(column)) continue;
      if (fields[i]->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE) {
        reflection->SetDouble(&row, fields[i], q->column_double(column));
      } else {
        reflection->SetInt64(&row, fields[i], q->column_int64(column));
      }
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

std::optional<v1::CycleRow> Store::cycle(int64_t job_id, int cycle) {
  std::vector<v1::CycleRow> rows = cycles(job_id, cycle, cycle);
  if (rows.empty()) return std::nullopt;
  return std::move(rows.front());
}

int Store::count_cycles(int64_t job_id, int first, int last) {
  auto q = query("SELECT count(*) FROM cycles WHERE job_id = ? AND cycle >= ? AND cycle <= ?");
  q->bind(1, job_id).bind(2, first).bind(3, last);
  q->step();
  return q->column_int(0);
}

int64_t Store::cycle_count() {
  auto q = query("SELECT count(*) FROM cycles");
  q->step();
  return q->column_int64(0);
}

RecentCycles Store::recent_cycles(const std::string& sweep_id, int64_t since_unix_ms) {
  auto q = query(
      "SELECT count(*), min(c.stored_unix_ms) FROM sweep_jobs s "
      "JOIN cycles c ON c.job_id = s.job_id WHERE s.sweep_id = ? AND c.stored_unix_ms >= ?");
  q->bind(1, sweep_id).bind(2, since_unix_ms);
  q->step();
  return {q->column_int64(0), q->column_int64(1)};
}

void Store::put_checkpoint(int64_t job_id, int cycles_done, const std::string& state,
                           int64_t now_unix_ms) {
  auto q = query(
      "INSERT INTO checkpoints (job_id, cycles_done, state, stored_unix_ms) VALUES (?, ?, ?, ?) "
      "ON CONFLICT (job_id) DO UPDATE SET cycles_done = excluded.cycles_done, "
      "state = excluded.state, stored_unix_ms = excluded.stored_unix_ms");
  q->bind(1, job_id).bind(2, cycles_done).bind_blob(3, state).bind(4, now_unix_ms);
  q->run();
}

std::optional<StoredCheckpoint> Store::checkpoint(int64_t job_id) {
  auto q = query("SELECT cycles_done, state FROM checkpoints WHERE job_id = ?");
  q->bind(1, job_id);
  if (!q->step()) return std::nullopt;
  return StoredCheckpoint{q->column_int(0), q->column_blob(1)};
}

void Store::delete_checkpoint(int64_t job_id) {
  auto q = query("DELETE FROM checkpoints WHERE job_id = ?");
  q->bind(1, job_id);
  q->run();
}

void Store::put_result(int64_t job_id, const v1::JobSummary& summary, int64_t now_unix_ms) {
  v1::TrajectoriesResponse trajectories;
  *trajectories.mutable_trajectories() = summary.trajectories();
  auto q = query(
      "INSERT INTO results (job_id, storage_modulus, loss_modulus, loop_area, diffusion, "
      "dr_over_gamma0, reversible, early_stopped, cycles_saved, steps, wall_seconds, "
      "steps_per_second, dt_effective, trajectories, stored_unix_ms, linear_response, "
      "build_version) "
      "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) "
      "ON CONFLICT (job_id) DO NOTHING");
  q->bind(1, job_id)
      .bind(2, summary.storage_modulus())
      .bind(3, summary.loss_modulus())
      .bind(4, summary.loop_area())
      .bind(5, summary.has_diffusion() ? std::optional<double>(summary.diffusion()) : std::nullopt)
      .bind(6, summary.dr_over_gamma0())
      .bind(7, summary.reversible() ? 1 : 0)
      .bind(8, summary.early_stopped() ? 1 : 0)
      .bind(9, summary.cycles_saved())
      .bind(10, summary.steps())
      .bind(11, summary.wall_seconds())
      .bind(12, summary.steps_per_second())
      .bind(13, summary.dt_effective())
      .bind_blob(14, trajectories.SerializeAsString())
      .bind(15, now_unix_ms);
  if (summary.has_linear_response()) {
    q->bind_blob(16, summary.linear_response().SerializeAsString());
  } else {
    q->bind_null(16);
  }
  q->bind(17, summary.build_version());
  q->run();
}

std::optional<v1::JobSummary> Store::result(int64_t job_id) {
  auto q = query(
      "SELECT storage_modulus, loss_modulus, loop_area, diffusion, dr_over_gamma0, reversible, "
      "early_stopped, cycles_saved, steps, wall_seconds, steps_per_second, dt_effective, "
      "trajectories, linear_response, build_version FROM results WHERE job_id = ?");
  q->bind(1, job_id);
  if (!q->step()) return std::nullopt;
  v1::JobSummary summary;
  summary.set_storage_modulus(q->column_double(0));
  summary.set_loss_modulus(q->column_double(1));
  summary.set_loop_area(q->column_double(2));
  if (!q->is_null(3)) summary.set_diffusion(q->column_double(3));
  summary.set_dr_over_gamma0(q->column_double(4));
  summary.set_reversible(q->column_int(5) != 0);
  summary.set_early_stopped(q->column_int(6) != 0);
  summary.set_cycles_saved(q->column_int(7));
  summary.set_steps(q->column_int64(8));
  summary.set_wall_seconds(q->column_double(9));
  summary.set_steps_per_second(q->column_double(10));
  summary.set_dt_effective(q->column_double(11));
  v1::TrajectoriesResponse trajectories;
  if (!trajectories.ParseFromString(q->column_blob(12))) {
    throw std::runtime_error("corrupt trajectories of job " + std::to_string(job_id));
  }
  *summary.mutable_trajectories() = trajectories.trajectories();
  if (!q->is_null(13) && !summary.mutable_linear_response()->ParseFromString(q->column_blob(13))) {
    throw std::runtime_error("corrupt linear response of job " + std::to_string(job_id));
  }
  summary.set_build_version(q->column_text(14));
  return summary;
}

}  // namespace granrheo::server
