// The SQLite store: schema migration, idempotent cycle rows, WAL, and durability across a
// reopen of the file.
#include "server/store.h"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <csignal>
#include <string>

#include "server/sqlite.h"
#include "server/validation.h"
#include "tests/server/test_support.h"

namespace granrheo::server {
namespace {

using testing::ScratchDir;

v1::JobParams sample_params() {
  v1::JobParams params;
  params.set_mu(0.5);
  params.set_gamma0(0.01);
  params.set_seed(7);
  params.mutable_protocol()->set_cycles(5);
  params.mutable_protocol()->set_omega(1.0 / 3.0);  // needs all 17 digits to round-trip
  return params;
}

JobRow sample_job(const std::string& hash) {
  JobRow job;
  job.params_hash = hash;
  job.cycles_total = 5;
  job.created_unix_ms = 1000;
  return job;
}

// What migration 6 added, and what migrations 5 and later added, undone.
constexpr const char* kDropVersion6 = "ALTER TABLE results DROP COLUMN build_version";
constexpr const char* kDropFromVersion5 =
    "ALTER TABLE results DROP COLUMN linear_response; ALTER TABLE results DROP COLUMN "
    "build_version";

// Turns a current file back into what an older server left: `sql` undoes the later
// migrations, and user_version says `version`.
void rewind_schema(const std::string& path, const std::string& sql, int version) {
  sqlite::Database db(path);
  db.execute(sql + "; PRAGMA user_version = " + std::to_string(version));
}

TEST(Store, CreatesTheSchemaAtTheCurrentVersionInWalMode) {
  ScratchDir dir;
  Store store(dir.file("g.db"));
  EXPECT_EQ(store.schema_version(), kSchemaVersion);
  sqlite::Database db(dir.file("g.db"));
  sqlite::Statement mode(db, "PRAGMA journal_mode");
  ASSERT_TRUE(mode.step());
  EXPECT_EQ(mode.column_text(0), "wal");
  for (const char* table : {"sweeps", "jobs", "sweep_jobs", "cycles", "checkpoints", "results"}) {
    sqlite::Statement exists(db,
                             "SELECT count(*) FROM sqlite_master WHERE type='table' AND name=?");
    exists.bind(1, table);
    ASSERT_TRUE(exists.step());
    EXPECT_EQ(exists.column_int(0), 1) << table;
  }
}

TEST(Store, ReopeningAMigratedFileKeepsItsRows) {
  ScratchDir dir;
  {
    Store store(dir.file("g.db"));
    store.insert_job(sample_job("h1"), sample_params());
  }
  Store reopened(dir.file("g.db"));
  EXPECT_EQ(reopened.schema_version(), kSchemaVersion);
  const auto job = reopened.find_job_by_hash("h1");
  ASSERT_TRUE(job.has_value());
  EXPECT_EQ(reopened.job_params(job->id).SerializeAsString(), sample_params().SerializeAsString())
      << "parameters round-trip through their JSON column bit for bit";
}

TEST(Store, RefusesAFileFromANewerSchema) {
  ScratchDir dir;
  {
    sqlite::Database db(dir.file("g.db"));
    db.execute("PRAGMA user_version = " + std::to_string(kSchemaVersion + 1));
  }
  try {
    Store store(dir.file("g.db"));
    FAIL() << "a newer schema was opened";
  } catch (const std::runtime_error& error) {
    EXPECT_NE(std::string(error.what()).find("newer"), std::string::npos) << error.what();
  }
}

TEST(Store, AVersion2FileGainsDrRobustAndItsOldRowsReadWithoutIt) {
  ScratchDir dir;
  int64_t job = 0;
  {
    Store store(dir.file("g.db"));
    job = store.insert_job(sample_job("h1"), sample_params());
    store.insert_cycle(job, testing::cycle_row(1, 2.0), 10);
  }
  // Version 2: no dr_robust column (nor versions 4's, 5's and 6's).
  rewind_schema(dir.file("g.db"),
                "ALTER TABLE cycles DROP COLUMN dr_robust; ALTER TABLE sweep_jobs DROP COLUMN "
                "omega; ALTER TABLE sweep_jobs DROP COLUMN phi; " +
                    std::string(kDropFromVersion5),
                2);
  Store store(dir.file("g.db"));
  EXPECT_EQ(store.schema_version(), kSchemaVersion);
  const auto old_rows = store.cycles(job);
  ASSERT_EQ(old_rows.size(), 1u);
  EXPECT_EQ(old_rows[0].storage_modulus(), 2.0);
  EXPECT_FALSE(old_rows[0].has_dr_robust()) << "a row from before the column has no value";
  v1::CycleRow row = testing::cycle_row(2, 3.0);
  row.set_dr_robust(1.25e-5);
  store.insert_cycle(job, row, 11);
  ASSERT_TRUE(store.cycle(job, 2)->has_dr_robust());
  EXPECT_EQ(store.cycle(job, 2)->dr_robust(), 1.25e-5);
}

TEST(Store, AVersion3FileGainsOmegaAndPhiOfEverySweepJobFromItsJobsParameters) {
  ScratchDir dir;
  SweepRow sweep;
  sweep.id = "s1";
  sweep.name = "old";
  sweep.spec.add_mu(0.5);
  sweep.spec.add_gamma0(0.01);
  sweep.spec.set_samples(2);
  {
    Store store(dir.file("g.db"));
    store.insert_sweep(sweep);
    v1::JobParams params = sample_params();  // omega 1/3: all 17 digits must survive
    params.mutable_protocol()->set_phi(0.85 + 1e-16);
    for (int sample = 0; sample < 2; ++sample) {
      params.set_seed(7 + sample);
      const int64_t job = store.insert_job(sample_job("h" + std::to_string(sample)), params);
      store.link_sweep_job(sweep.id, job, {0.0, 0.0, 0.5, 0.01}, sample);
    }
  }
  // Version 3: sweep_jobs without omega and phi (nor versions 5's and 6's columns).
  rewind_schema(dir.file("g.db"),
                "ALTER TABLE sweep_jobs DROP COLUMN omega; ALTER TABLE sweep_jobs DROP COLUMN "
                "phi; " +
                    std::string(kDropFromVersion5),
                3);
  Store store(dir.file("g.db"));
  EXPECT_EQ(store.schema_version(), kSchemaVersion);
  const auto jobs = store.sweep_jobs(sweep.id);
  ASSERT_EQ(jobs.size(), 2u);
  for (const SweepJob& job : jobs) {
    EXPECT_EQ(job.omega, 1.0 / 3.0) << "sample " << job.sample;
    EXPECT_EQ(job.phi, 0.85 + 1e-16) << "sample " << job.sample;
    EXPECT_EQ(job.mu, 0.5);
  }
  EXPECT_EQ(store.find_sweep_jobs(sweep.id, 0.5, 0.01, 1, 1.0 / 3.0, std::nullopt).size(), 1u)
      << "an old sweep's job is found by its omega";
}

TEST(Store, ACycleRowIsStoredOnceAndReadBackByCycle) {
  ScratchDir dir;
  Store store(dir.file("g.db"));
  const int64_t job = store.insert_job(sample_job("h1"), sample_params());
  store.insert_cycle(job, testing::cycle_row(1, 2.0), 10);
  store.insert_cycle(job, testing::cycle_row(2, 3.0), 11);
  // A second row of a cycle is refused by the key: an acknowledged row is never replaced.
  EXPECT_THROW(store.insert_cycle(job, testing::cycle_row(1, 9.0), 12), sqlite::SqliteError);
  const auto rows = store.cycles(job);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].cycle(), 1);
  EXPECT_EQ(rows[0].storage_modulus(), 2.0);
  EXPECT_EQ(rows[1].storage_modulus(), 3.0);
  EXPECT_EQ(store.cycle_count(), 2);
  ASSERT_TRUE(store.cycle(job, 2).has_value());
  EXPECT_EQ(store.cycle(job, 2)->storage_modulus(), 3.0);
  EXPECT_FALSE(store.cycle(job, 3).has_value());
  EXPECT_EQ(store.count_cycles(job, 1, 2), 2);
  EXPECT_EQ(store.count_cycles(job, 2, 5), 1);
  EXPECT_EQ(store.cycles(job, 2, 2).size(), 1u);
}

TEST(Store, CycleRowRoundTripsEveryFieldAndAnAbsentMsd) {
  ScratchDir dir;
  Store store(dir.file("g.db"));
  const int64_t job = store.insert_job(sample_job("h1"), sample_params());
  v1::CycleRow row = testing::cycle_row(1, 1.25);
  row.set_dissipation_frozen(0.125);
  row.set_steps(123456789012);
  store.insert_cycle(job, row, 10);
  row.set_cycle(2);
  row.set_msd(0.5);
  store.insert_cycle(job, row, 10);
  const auto rows = store.cycles(job);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_FALSE(rows[0].has_msd());
  EXPECT_EQ(rows[1].msd(), 0.5);
  EXPECT_EQ(rows[1].dissipation_frozen(), 0.125);
  EXPECT_EQ(rows[1].steps(), 123456789012);
}

TEST(Store, CommittedRowsSurviveAProcessKilledMidTransaction) {
  ScratchDir dir;
  int64_t job = 0;
  {
    Store store(dir.file("g.db"));
    job = store.insert_job(sample_job("h1"), sample_params());
  }
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    Store store(dir.file("g.db"));
    {
      auto transaction = store.transaction();
      store.insert_cycle(job, testing::cycle_row(1), 10);
      transaction.commit();
    }
    auto transaction = store.transaction();
    store.insert_cycle(job, testing::cycle_row(2), 11);
    raise(SIGKILL);  // dies holding the write lock and an uncommitted row
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFSIGNALED(status));
  Store reopened(dir.file("g.db"));
  const auto rows = reopened.cycles(job);
  ASSERT_EQ(rows.size(), 1u) << "the committed row is kept, the uncommitted one is not";
  EXPECT_EQ(rows[0].cycle(), 1);
  sqlite::Database db(dir.file("g.db"));
  sqlite::Statement check(db, "PRAGMA integrity_check");
  ASSERT_TRUE(check.step());
  EXPECT_EQ(check.column_text(0), "ok");
}

TEST(Store, CheckpointIsReplacedByTheLatest) {
  ScratchDir dir;
  Store store(dir.file("g.db"));
  const int64_t job = store.insert_job(sample_job("h1"), sample_params());
  store.put_checkpoint(job, 1, std::string("one\0bytes", 9), 10);
  store.put_checkpoint(job, 2, "two", 11);
  const auto checkpoint = store.checkpoint(job);
  ASSERT_TRUE(checkpoint);
  EXPECT_EQ(checkpoint->cycles_done, 2);
  EXPECT_EQ(checkpoint->state, "two");
  store.delete_checkpoint(job);
  EXPECT_FALSE(store.checkpoint(job));
}

TEST(Store, ResultKeepsItsTrajectories) {
  ScratchDir dir;
  Store store(dir.file("g.db"));
  const int64_t job = store.insert_job(sample_job("h1"), sample_params());
  v1::JobSummary summary;
  summary.set_storage_modulus(0.2);
  summary.set_diffusion(1e-7);
  auto* trajectory = summary.add_trajectories();
  trajectory->set_particle(3);
  auto* point = trajectory->add_samples();
  point->set_t(1.5);
  point->set_x(0.25);
  store.put_result(job, summary, 10);
  const auto stored = store.result(job);
  ASSERT_TRUE(stored);
  EXPECT_EQ(stored->storage_modulus(), 0.2);
  EXPECT_EQ(stored->diffusion(), 1e-7);
  ASSERT_EQ(stored->trajectories_size(), 1);
  EXPECT_EQ(stored->trajectories(0).samples(0).x(), 0.25);
}

TEST(Store, AResultKeepsItsLinearResponseAndOneFromVersion4HasNone) {
  ScratchDir dir;
  int64_t old_job = 0, job = 0;
  {
    Store store(dir.file("g.db"));
    old_job = store.insert_job(sample_job("h1"), sample_params());
    v1::JobSummary summary;
    summary.set_storage_modulus(0.2);
    store.put_result(old_job, summary, 10);
  }
  rewind_schema(dir.file("g.db"), kDropFromVersion5, 4);
  Store store(dir.file("g.db"));
  EXPECT_EQ(store.schema_version(), kSchemaVersion);
  ASSERT_TRUE(store.result(old_job));
  EXPECT_FALSE(store.result(old_job)->has_linear_response());
  job = store.insert_job(sample_job("h2"), sample_params());
  v1::JobSummary summary;
  summary.set_storage_modulus(0.19);
  summary.mutable_linear_response()->set_storage_modulus(1.0 / 3.0);
  summary.mutable_linear_response()->set_rattlers(5);
  store.put_result(job, summary, 11);
  const auto stored = store.result(job);
  ASSERT_TRUE(stored && stored->has_linear_response());
  EXPECT_EQ(stored->linear_response().storage_modulus(), 1.0 / 3.0);
  EXPECT_EQ(stored->linear_response().rattlers(), 5);
}

// kAddedCycleFields names optional CycleRow fields that a migration up to this schema added as
// a column of the cycles table: the resent-row check trusts it to be so.
TEST(Store, EveryCycleFieldAMigrationAddedIsAnOptionalColumn) {
  ScratchDir dir;
  Store store(dir.file("g.db"));
  sqlite::Database db(dir.file("g.db"));
  for (const AddedCycleField& added : kAddedCycleFields) {
    const auto* field = v1::CycleRow::descriptor()->FindFieldByName(std::string(added.name));
    ASSERT_NE(field, nullptr) << added.name;
    EXPECT_TRUE(field->has_presence()) << added.name << " must be optional: old rows lack it";
    EXPECT_GT(added.schema_version, 1);
    EXPECT_LE(added.schema_version, kSchemaVersion);
    sqlite::Statement columns(db,
                              "SELECT COUNT(*) FROM pragma_table_info('cycles') WHERE name = ?");
    columns.bind(1, added.name);
    ASSERT_TRUE(columns.step());
    EXPECT_EQ(columns.column_int(0), 1) << added.name << " is not a column of cycles";
  }
}

TEST(Store, AVersion5FileGainsBuildVersionAndItsOldResultsReadWithAnEmptyOne) {
  ScratchDir dir;
  int64_t old_job = 0;
  {
    Store store(dir.file("g.db"));
    old_job = store.insert_job(sample_job("h1"), sample_params());
    v1::JobSummary summary;
    summary.set_storage_modulus(0.2);
    summary.mutable_linear_response()->set_storage_modulus(0.25);
    store.put_result(old_job, summary, 10);
  }
  rewind_schema(dir.file("g.db"), kDropVersion6, 5);
  Store store(dir.file("g.db"));
  EXPECT_EQ(store.schema_version(), kSchemaVersion);
  const auto old_result = store.result(old_job);
  ASSERT_TRUE(old_result);
  EXPECT_EQ(old_result->build_version(), "") << "stored before builds were reported";
  EXPECT_EQ(old_result->storage_modulus(), 0.2);
  EXPECT_EQ(old_result->linear_response().storage_modulus(), 0.25) << "version 5's column kept";
  const int64_t job = store.insert_job(sample_job("h2"), sample_params());
  v1::JobSummary summary;
  summary.set_storage_modulus(0.19);
  summary.set_build_version("0.1.0+gcb86743.dirty");
  store.put_result(job, summary, 11);
  ASSERT_TRUE(store.result(job));
  EXPECT_EQ(store.result(job)->build_version(), "0.1.0+gcb86743.dirty");
}

// A job as a version-6 server stored it: the canonical form of the sweep in
// JobQueue.TheHashOfAJobDoesNotDependOnHowItWasSent, with contact_law as text, and its hash
// then (checked against that server's proto: protoc --encode of this job gives this SHA-256).
constexpr const char* kVersion6JobJson =
    R"({"protocol":{"n_particles":1000,"phi":0.87,"omega":0.01,"dt":0.05,"cycles":40,"kn":1,)"
    R"("kt":0.2,"eta_n":1,"eta_t":1,"contact_law":"paper","preparation":{"phi_initial":0.75,)"
    R"("phi_step":0.0001,"steps_per_compression":20,"relax_max_steps":"2000000",)"
    R"("relax_temperature":1e-08},"msd_reference_cycle":10,)"
    R"("trajectory_particles":[0,100,200,300,400],"trajectory_samples_per_cycle":200,)"
    R"("early_stop":{"dr_tolerance":0.001,"modulus_tolerance":0.001,"consecutive_cycles":3}},)"
    R"("mu":0.01,"gamma0":0.0001,"seed":"1"})";
constexpr const char* kVersion6JobHash =
    "c8c808926ae165840dd9fea8937e688790038b250551edb262a4aa02231693a8";

TEST(Store, AVersion6FileGetsEnumSpellingsCanonicalJobsNewHashesAndReboundCheckpoints) {
  ScratchDir dir;
  int64_t job_id = 0;
  {
    Store store(dir.file("g.db"));
    SweepRow sweep;
    sweep.id = "s1";
    sweep.name = "old";
    store.insert_sweep(sweep);
    job_id = store.insert_job(sample_job("placeholder"), sample_params());
    v1::CheckpointState state;
    state.set_params_hash(kVersion6JobHash);
    state.set_cycles_done(3);
    state.set_engine_state("engine bytes");
    store.put_checkpoint(job_id, 3, state.SerializeAsString(), 1000);
  }
  {
    sqlite::Database db(dir.file("g.db"));
    sqlite::Statement job(db, "UPDATE jobs SET params_json = ?, params_hash = ?");
    job.bind(1, kVersion6JobJson).bind(2, kVersion6JobHash).run();
    sqlite::Statement sweep(db, "UPDATE sweeps SET spec_json = ?");
    sweep
        .bind(1, R"({"name":"old","mu":[0.5],"gamma0":[0.01],"samples":1,)"
                 R"("protocol":{"contact_law":"lammps","equations":"newton","omega":0.1}})")
        .run();
  }
  rewind_schema(dir.file("g.db"), "SELECT 1", 6);
  Store store(dir.file("g.db"));
  EXPECT_EQ(store.schema_version(), kSchemaVersion);
  // The job is what this build's server makes of the same sweep, so that its result is shared
  // with the same sweep submitted again.
  v1::SweepSpec spec;
  spec.add_mu(0.01);
  spec.add_gamma0(1e-4);
  spec.set_samples(1);
  v1::Protocol& protocol = *spec.mutable_protocol();
  protocol.set_n_particles(1000);
  protocol.set_omega(1e-2);
  protocol.set_cycles(40);
  protocol.set_msd_reference_cycle(10);
  for (int particle : {0, 100, 200, 300, 400}) protocol.add_trajectory_particles(particle);
  const std::vector<ExpandedJob> jobs = expand_sweep(spec);
  ASSERT_EQ(jobs.size(), 1u);
  const std::string hash = canonical_hash(jobs[0].params);
  EXPECT_NE(hash, kVersion6JobHash) << "contact_law's encoding changed, so must the hash";
  const auto job = store.find_job_by_hash(hash);
  ASSERT_TRUE(job.has_value()) << "the stored job under its new hash";
  EXPECT_EQ(job->id, job_id);
  EXPECT_EQ(store.job_params(job_id).SerializeAsString(), jobs[0].params.SerializeAsString());
  EXPECT_EQ(store.job_params(job_id).protocol().contact_law(), v1::CONTACT_LAW_PAPER);
  // Its checkpoint names the new hash, so that a worker resumes it.
  const auto checkpoint = store.checkpoint(job_id);
  ASSERT_TRUE(checkpoint.has_value());
  v1::CheckpointState state;
  ASSERT_TRUE(state.ParseFromString(checkpoint->state));
  EXPECT_EQ(state.params_hash(), hash);
  EXPECT_EQ(state.engine_state(), "engine bytes");
  // The sweep's text spellings are enum values now.
  const auto sweep = store.find_sweep("s1");
  ASSERT_TRUE(sweep.has_value());
  EXPECT_EQ(sweep->spec.protocol().contact_law(), v1::CONTACT_LAW_LAMMPS);
  EXPECT_EQ(sweep->spec.protocol().equations(), v1::EQUATIONS_NEWTON);
  EXPECT_EQ(sweep->spec.protocol().omega(), 0.1);
  EXPECT_EQ(sweep->spec.mu(0), 0.5);
}

TEST(Store, ForeignKeysRefuseACycleOfAnUnknownJob) {
  ScratchDir dir;
  Store store(dir.file("g.db"));
  EXPECT_THROW(store.insert_cycle(42, testing::cycle_row(1), 10), sqlite::SqliteError);
}

}  // namespace
}  // namespace granrheo::server
