// The service end to end through real processes on loopback: a sweep through
// granrheo-server + two granrheo-worker + the granrheo CLI matches `granrheo run` bit for bit,
// and stays right when a worker is killed, the server is killed, a lease expires under a
// stopped worker, or a worker is told to stop.
#include <gtest/gtest.h>
#include <signal.h>

#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "granrheo.pb.h"
#include "tests/e2e/harness.h"

namespace granrheo::e2e {
namespace {

using nlohmann::json;
using std::chrono::seconds;

// One cycle of 64 disks at omega 1e-2 is ~12.6k steps, a few tenths of a second: long enough
// to land a kill in the middle of a job, short enough for the suite.
const std::vector<std::string> kSlowProtocol{"--N", "64", "--omega", "1e-2", "--dt", "0.05"};
const std::vector<std::string> kFastProtocol{"--N", "64", "--omega", "1e-1", "--dt", "0.05"};

std::vector<std::string> concat(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

class ServiceEndToEnd : public ServiceTest {
 protected:
  // Submits and returns the sweep id, checking that stdout holds the id alone.
  std::string submit(const std::vector<std::string>& arguments) {
    const CommandResult result = cli(concat({"submit"}, arguments));
    EXPECT_EQ(result.exit_code, 0) << result.err;
    EXPECT_TRUE(std::regex_match(result.out, std::regex("[A-Za-z0-9_-]+\n")))
        << "submit must print the sweep id alone, got \"" << result.out << "\"";
    return result.out.substr(0, result.out.find('\n'));
  }

  json results_json(const std::string& sweep_id) {
    const CommandResult result = cli({"results", sweep_id, "--format", "json"});
    EXPECT_EQ(result.exit_code, 0) << result.err;
    return json::parse(result.out);
  }

  // Watches the sweep to its end; the exit code tells whether every job is done.
  void watch_to_the_end(const std::string& sweep_id) {
    const CommandResult watched = cli({"watch", sweep_id});
    ASSERT_EQ(watched.exit_code, 0) << watched.err;
  }

  // Every row of the results equals `granrheo run` of the same job, to the last bit.
  void expect_results_match_local_runs(const json& rows, const std::vector<std::string>& protocol,
                                       int cycles) {
    for (const json& row : rows) {
      const double mu = row["mu"], gamma0 = row["gamma0"];
      const json local = json::parse(
          run_locally(mu, gamma0, 1, concat(protocol, {"--cycles", std::to_string(cycles)})));
      SCOPED_TRACE("mu " + std::to_string(mu) + " gamma0 " + std::to_string(gamma0));
      EXPECT_EQ(row["samples"], 1);
      EXPECT_EQ(row["storage_modulus"].get<double>(), local["storage_modulus"].get<double>());
      EXPECT_EQ(row["loss_modulus"].get<double>(), local["loss_modulus"].get<double>());
      EXPECT_EQ(row["loop_area"].get<double>(), local["loop_area"].get<double>());
    }
  }

  // Submits a sweep of mu 0.5, gamma0 0.01 over the `axis` ("omega" or "phi") values, watches
  // it to its end and checks that row i is at values[i] and is `granrheo run` there, bit for
  // bit, and that the rows differ. Returns the sweep id and its results.
  std::pair<std::string, json> scan_matching_local_runs(const std::string& axis,
                                                        const std::vector<std::string>& values,
                                                        const std::vector<std::string>& protocol) {
    std::string list;
    for (const std::string& value : values) list += (list.empty() ? "" : ",") + value;
    const std::string sweep =
        submit(concat({"--mu", "0.5", "--gamma0", "0.01", "--" + axis, list}, protocol));
    watch_to_the_end(sweep);
    const json rows = results_json(sweep);
    EXPECT_EQ(rows.size(), values.size());
    for (std::size_t i = 0; i < rows.size() && i < values.size(); ++i) {
      const json& row = rows[i];
      SCOPED_TRACE(axis + " " + values[i]);
      EXPECT_EQ(row[axis].get<double>(), std::stod(values[i]));
      EXPECT_EQ(row["samples"], 1);
      const json local =
          json::parse(run_locally(0.5, 0.01, 1, concat(protocol, {"--" + axis, values[i]})));
      EXPECT_EQ(row["storage_modulus"].get<double>(), local["storage_modulus"].get<double>());
      EXPECT_EQ(row["loss_modulus"].get<double>(), local["loss_modulus"].get<double>());
      EXPECT_EQ(row["loop_area"].get<double>(), local["loop_area"].get<double>());
    }
    if (rows.size() == 2) {
      EXPECT_NE(rows[0]["storage_modulus"], rows[1]["storage_modulus"]) << "two different jobs";
    }
    return {sweep, rows};
  }

  int64_t cycle_rows() const { return query_int("SELECT COUNT(*) FROM cycles"); }
};

TEST_F(ServiceEndToEnd, SweepThroughTwoWorkersMatchesGranrheoRunBitForBit) {
  start_server();
  start_worker("w1");
  start_worker("w2");
  const std::string sweep =
      submit(concat({"--mu", "0.1,1", "--gamma0", "1e-3:1e-2:2", "--cycles", "2", "--name", "e2e"},
                    kFastProtocol));
  watch_to_the_end(sweep);

  const json rows = results_json(sweep);
  ASSERT_EQ(rows.size(), 4u);
  expect_results_match_local_runs(rows, kFastProtocol, 2);
  EXPECT_EQ(cycle_rows(), 8);
  EXPECT_EQ(query_int("SELECT COUNT(*) FROM jobs WHERE attempts <> 1"), 0);

  // CSV for pandas and gnuplot: a named header and one line per grid point.
  const CommandResult csv = cli({"results", sweep, "--format", "csv"});
  ASSERT_EQ(csv.exit_code, 0) << csv.err;
  std::istringstream lines(csv.out);
  std::string header;
  std::getline(lines, header);
  EXPECT_EQ(header.rfind("mu,gamma0,samples,storage_modulus,storage_modulus_se,loss_modulus,", 0),
            0u)
      << header;
  int data_lines = 0;
  for (std::string line; std::getline(lines, line);) ++data_lines;
  EXPECT_EQ(data_lines, 4);

  const CommandResult cycles =
      cli({"cycles", sweep, "--mu", "1", "--gamma0", "0.01", "--format", "json"});
  ASSERT_EQ(cycles.exit_code, 0) << cycles.err;
  EXPECT_EQ(json::parse(cycles.out).size(), 2u);

  const CommandResult status = cli({"status", sweep, "--format", "json"});
  ASSERT_EQ(status.exit_code, 0) << status.err;
  const json sweep_status = json::parse(status.out);
  ASSERT_EQ(sweep_status.size(), 1u);
  EXPECT_EQ(sweep_status[0]["state"], "done");
  EXPECT_EQ(sweep_status[0]["done"], 4);

  // A grid the server refuses (too many jobs) is bad input too: exit 2 with the server's reason.
  const CommandResult huge =
      cli(concat({"submit", "--mu", "1e-3:1:1000", "--gamma0", "1e-4:1:1000"}, kFastProtocol));
  EXPECT_EQ(huge.exit_code, 2) << huge.err;
  EXPECT_TRUE(huge.out.empty());
}

TEST_F(ServiceEndToEnd, AJobOfAKilledWorkerFinishesOnTheOtherWithTheSameNumbers) {
  start_server(/*lease_seconds=*/2);
  Process& doomed = start_worker("doomed");
  const std::string sweep =
      submit(concat({"--mu", "0.5", "--gamma0", "0.01", "--cycles", "6"}, kSlowProtocol));
  ASSERT_TRUE(wait_until([&] { return cycle_rows() >= 1; }, seconds(60)));
  ASSERT_LT(cycle_rows(), 6) << "the job ended before the kill: make it longer";
  const int64_t rows_at_kill = cycle_rows();
  doomed.signal(SIGKILL);
  doomed.wait(seconds(10));
  const auto killed = std::chrono::steady_clock::now();
  start_worker("survivor");
  watch_to_the_end(sweep);
  std::printf(
      "kill -9 of a worker after %lld of 6 cycles: the job finished on the other %.2f s "
      "later (2 s lease)\n",
      static_cast<long long>(rows_at_kill),
      std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count());

  expect_results_match_local_runs(results_json(sweep), kSlowProtocol, 6);
  EXPECT_EQ(cycle_rows(), 6);
  EXPECT_EQ(query_int("SELECT attempts FROM jobs"), 2);
}

TEST_F(ServiceEndToEnd, AKilledServerRestartedOnItsFileLosesNoAcknowledgedRow) {
  start_server();
  start_worker("w1");
  start_worker("w2");
  const std::string sweep =
      submit(concat({"--mu", "0.2,1", "--gamma0", "0.01,0.02", "--cycles", "4"}, kSlowProtocol));
  ASSERT_TRUE(wait_until([&] { return cycle_rows() >= 6; }, seconds(60)));
  kill_server();
  const auto before = query_rows("SELECT job_id, cycle, storage_modulus, loss_modulus FROM cycles");
  ASSERT_LT(before.size(), 16u) << "the sweep ended before the kill: make it longer";
  // Workers keep computing and retry their reports while the server is away.
  std::this_thread::sleep_for(seconds(1));
  start_server();
  const auto restarted = std::chrono::steady_clock::now();
  ASSERT_TRUE(
      wait_until([&] { return cycle_rows() > static_cast<int64_t>(before.size()); }, seconds(60)));
  std::printf(
      "kill -9 of the server after %zu acknowledged cycle rows: all kept; workers "
      "streaming again %.2f s after the restart\n",
      before.size(),
      std::chrono::duration<double>(std::chrono::steady_clock::now() - restarted).count());
  watch_to_the_end(sweep);

  const auto after = query_rows("SELECT job_id, cycle, storage_modulus, loss_modulus FROM cycles");
  const std::set<std::vector<std::string>> stored(after.begin(), after.end());
  for (const auto& row : before) EXPECT_TRUE(stored.count(row)) << "lost row of job " << row[0];
  EXPECT_EQ(after.size(), 16u);
  // Nothing computed twice: no job was started by more than one worker. (The server's attempt
  // count may still say 2 for a job whose lease the kill caught between its commit and its
  // answer: no worker ever ran that lease, and it expired.)
  std::map<std::string, int> starts;
  const std::regex leased("job ([^:]+): leased");
  for (const std::string name : {"w1", "w2"}) {
    const std::string log = workers_[name]->output();
    for (std::sregex_iterator match(log.begin(), log.end(), leased), end; match != end; ++match) {
      ++starts[(*match)[1]];
    }
  }
  EXPECT_EQ(starts.size(), 4u);
  for (const auto& [job, count] : starts) EXPECT_EQ(count, 1) << "job " << job << " ran twice";
  expect_results_match_local_runs(results_json(sweep), kSlowProtocol, 4);
}

TEST_F(ServiceEndToEnd, LateReportsOfAWorkerWhoseLeaseExpiredAreRefused) {
  start_server(/*lease_seconds=*/2);
  Process& frozen = start_worker("frozen");
  const std::string sweep =
      submit(concat({"--mu", "0.5", "--gamma0", "0.01", "--cycles", "6"}, kSlowProtocol));
  ASSERT_TRUE(wait_until([&] { return cycle_rows() >= 1; }, seconds(60)));
  frozen.signal(SIGSTOP);
  // Past the lease: the server requeues the job and the other worker takes it over.
  start_worker("taker");
  ASSERT_TRUE(wait_until([&] { return query_int("SELECT attempts FROM jobs") == 2; }, seconds(30)));
  frozen.signal(SIGCONT);
  watch_to_the_end(sweep);

  ASSERT_TRUE(wait_until([&] { return frozen.output().find("lease lost") != std::string::npos; },
                         seconds(30)))
      << frozen.output();
  expect_results_match_local_runs(results_json(sweep), kSlowProtocol, 6);
  EXPECT_EQ(cycle_rows(), 6) << "a cycle was counted twice";
  EXPECT_EQ(query_int("SELECT attempts FROM jobs"), 2);
}

TEST_F(ServiceEndToEnd, ASigtermedWorkerHandsItsJobBackAndItResumesFromTheCheckpoint) {
  start_server();
  Process& stopping = start_worker("stopping", {"--checkpoint-every", "100"});
  const std::string sweep =
      submit(concat({"--mu", "0.5", "--gamma0", "0.01", "--cycles", "6"}, kSlowProtocol));
  ASSERT_TRUE(wait_until([&] { return cycle_rows() >= 1; }, seconds(60)));
  const auto signalled = std::chrono::steady_clock::now();
  stopping.signal(SIGTERM);
  ASSERT_EQ(stopping.wait(seconds(30)), 0) << stopping.output();
  std::printf("SIGTERM: the worker checkpointed, released and exited 0 in %.2f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - signalled).count());
  ASSERT_LT(cycle_rows(), 6) << "the job ended before the stop: make it longer";
  EXPECT_EQ(query_int("SELECT COUNT(*) FROM checkpoints"), 1);
  EXPECT_EQ(query_rows("SELECT state FROM jobs")[0][0], "queued");

  Process& resuming = start_worker("resuming");
  watch_to_the_end(sweep);
  EXPECT_NE(resuming.output().find("resuming after cycle"), std::string::npos) << resuming.output();
  expect_results_match_local_runs(results_json(sweep), kSlowProtocol, 6);
  EXPECT_EQ(cycle_rows(), 6);
}

TEST_F(ServiceEndToEnd, AJobThatCannotBePreparedFailsWithTheEnginesReason) {
  start_server();
  start_worker("w1");
  // Ten relaxation steps cannot bring the packing down to T_K < 1e-20.
  const std::string sweep =
      submit(concat({"--mu", "0.5", "--gamma0", "0.01", "--cycles", "2", "--prep-relax-max-steps",
                     "10", "--prep-relax-temperature", "1e-20"},
                    kFastProtocol));
  const CommandResult watched = cli({"watch", sweep});
  EXPECT_EQ(watched.exit_code, 5) << watched.err;
  EXPECT_NE(watched.err.find("preparation_failed"), std::string::npos) << watched.err;
  EXPECT_EQ(query_rows("SELECT state FROM jobs")[0][0], "failed");
  EXPECT_EQ(cycle_rows(), 0) << "a failed job stores no numbers";
}

TEST_F(ServiceEndToEnd, CancelStopsARunningJob) {
  start_server();
  Process& worker = start_worker("w1");
  const std::string sweep =
      submit(concat({"--mu", "0.5", "--gamma0", "0.01", "--cycles", "20"}, kSlowProtocol));
  ASSERT_TRUE(wait_until([&] { return cycle_rows() >= 1; }, seconds(60)));
  const CommandResult cancelled = cli({"cancel", sweep});
  ASSERT_EQ(cancelled.exit_code, 0) << cancelled.err;
  EXPECT_NE(cancelled.err.find("cancelled 1 jobs"), std::string::npos) << cancelled.err;
  EXPECT_EQ(cli({"watch", sweep}).exit_code, 5);
  ASSERT_TRUE(wait_until([&] { return worker.output().find(": cancelled") != std::string::npos; },
                         seconds(30)))
      << worker.output();
  EXPECT_LT(cycle_rows(), 20);
  const json status = json::parse(cli({"status", sweep, "--format", "json"}).out);
  EXPECT_EQ(status[0]["state"], "cancelled");
}

TEST_F(ServiceEndToEnd, WorkersAndTheCliReachATlsServerWithItsCertificate) {
  if (!use_tls()) GTEST_SKIP() << "no openssl command to make a certificate";
  start_server();
  start_worker("tls");
  const std::string sweep =
      submit(concat({"--mu", "0.5", "--gamma0", "0.01", "--cycles", "2"}, kFastProtocol));
  watch_to_the_end(sweep);
  expect_results_match_local_runs(results_json(sweep), kFastProtocol, 2);

  // The same port without TLS gets no answer: the CLI says the server is unreachable.
  const CommandResult plaintext =
      run_command({GRANRHEO_CLI_BINARY, "status", "--server", server_address(), "--token-file",
                   client_token_file_});
  EXPECT_EQ(plaintext.exit_code, 4) << plaintext.err;
}

// A frequency scan is one sweep: each omega's row is `granrheo run` at that omega, bit for bit,
// and the jobs of one omega are named with --omega.
TEST_F(ServiceEndToEnd, AnOmegaScanIsOneSweepWhoseRowsMatchGranrheoRunAtEachOmega) {
  start_server();
  start_worker("scan");
  const auto [sweep, rows] = scan_matching_local_runs(
      "omega", {"0.1", "0.2"}, {"--N", "64", "--dt", "0.05", "--cycles", "2"});
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0]["phi"].get<double>(), 0.87) << "the protocol's phi";

  // The default table names omega, since it varies, and still fits 100 columns.
  const CommandResult table = cli({"results", sweep});
  ASSERT_EQ(table.exit_code, 0) << table.err;
  EXPECT_EQ(table.out.find("omega"), table.out.find_first_not_of(' ')) << table.out;
  std::istringstream lines(table.out);
  for (std::string line; std::getline(lines, line);) {
    EXPECT_LE(line.size(), 100u) << "the default table fits 100 columns: " << line;
  }

  // Which job's cycles: without --omega the request is ambiguous and refused naming it.
  const std::vector<std::string> job{"cycles",   sweep,  "--mu",     "0.5",
                                     "--gamma0", "0.01", "--format", "json"};
  const CommandResult ambiguous = cli(job);
  EXPECT_EQ(ambiguous.exit_code, 2) << ambiguous.err;
  EXPECT_NE(ambiguous.err.find("omega: is required"), std::string::npos) << ambiguous.err;
  const CommandResult cycles = cli(concat(job, {"--omega", "0.2"}));
  ASSERT_EQ(cycles.exit_code, 0) << cycles.err;
  const json cycle_rows = json::parse(cycles.out);
  ASSERT_EQ(cycle_rows.size(), 2u);
  EXPECT_EQ(cycle_rows[1]["storage_modulus"], rows[1]["storage_modulus"]);
}

// A packing-fraction scan likewise (phi changes the preparation as well as the shear).
TEST_F(ServiceEndToEnd, APhiScanIsOneSweepWhoseRowsMatchGranrheoRunAtEachPhi) {
  start_server();
  start_worker("scan");
  const auto [sweep, rows] = scan_matching_local_runs(
      "phi", {"0.85", "0.87"}, {"--N", "64", "--omega", "0.1", "--cycles", "2"});
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0]["omega"].get<double>(), 0.1);
}

TEST_F(ServiceEndToEnd, TrajectoriesAndThePhaseOfAShortRunReachTheCli) {
  start_server();
  start_worker("traj");
  const std::vector<std::string> traced{"--trajectory-particles", "0,3", "--trajectory-samples",
                                        "10"};
  const std::string sweep = submit(concat(
      concat({"--mu", "0.5", "--gamma0", "0.01,0.2", "--cycles", "2"}, kFastProtocol), traced));
  watch_to_the_end(sweep);

  // The stored trajectories are `granrheo run`'s, sample for sample: 2 particles x 2 cycles x
  // 10 samples, one row each.
  const CommandResult fetched =
      cli({"trajectories", sweep, "--mu", "0.5", "--gamma0", "0.01", "--format", "json"});
  ASSERT_EQ(fetched.exit_code, 0) << fetched.err;
  const json rows = json::parse(fetched.out);
  ASSERT_EQ(rows.size(), 40u);
  const json local = json::parse(
      run_locally(0.5, 0.01, 1, concat(concat(kFastProtocol, {"--cycles", "2"}), traced)));
  ASSERT_EQ(local["trajectories"].size(), 2u);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const json& trajectory = local["trajectories"][i / 20];
    EXPECT_EQ(rows[i]["particle"], trajectory["particle"]);
    EXPECT_EQ(rows[i]["t"].get<double>(), trajectory["t"][i % 20].get<double>()) << i;
    EXPECT_EQ(rows[i]["x"].get<double>(), trajectory["x"][i % 20].get<double>()) << i;
    EXPECT_EQ(rows[i]["y"].get<double>(), trajectory["y"][i % 20].get<double>()) << i;
  }

  // --format xyz: one extended XYZ frame per sample time, read back here as a reader would: the
  // count line, the comment with the column layout and the time, then one row per particle
  // (id, x~, y~, 0) holding the same numbers as the JSON rows.
  const CommandResult xyz =
      cli({"trajectories", sweep, "--mu", "0.5", "--gamma0", "0.01", "--format", "xyz"});
  ASSERT_EQ(xyz.exit_code, 0) << xyz.err;
  std::istringstream frames(xyz.out);
  int frame = 0;
  for (std::string count; std::getline(frames, count); ++frame) {
    SCOPED_TRACE("frame " + std::to_string(frame));
    ASSERT_EQ(count, "2");
    std::string comment;
    ASSERT_TRUE(std::getline(frames, comment));
    std::smatch time;
    ASSERT_TRUE(std::regex_match(
        comment, time, std::regex(R"(Properties=id:I:1:pos:R:3 Time=(\S+) pbc="F F F" .*)")))
        << comment;
    for (int particle = 0; particle < 2; ++particle) {
      const json& row = rows[particle * 20 + frame];
      EXPECT_EQ(std::stod(time[1].str()), row["t"].get<double>());
      std::string line;
      ASSERT_TRUE(std::getline(frames, line));
      std::istringstream fields(line);
      int id = -1;
      double x = 0, y = 0, z = 1;
      fields >> id >> x >> y >> z;
      ASSERT_FALSE(fields.fail()) << line;
      EXPECT_EQ(id, row["particle"].get<int>());
      EXPECT_EQ(x, row["x"].get<double>()) << line;
      EXPECT_EQ(y, row["y"].get<double>()) << line;
      EXPECT_EQ(z, 0.0);
    }
  }
  EXPECT_EQ(frame, 20) << "2 cycles x 10 samples";

  // Two cycles give no D: the phase is "unknown" at both amplitudes, not "irreversible" for the
  // start-up transient's large dr, in the JSON and in the table.
  for (const json& row : results_json(sweep)) {
    EXPECT_EQ(row["phase"], "unknown") << row.dump();
    EXPECT_EQ(row["unknown_samples"], 1);
    EXPECT_EQ(row["reversible"], 0);
  }
  const CommandResult table = cli({"results", sweep});
  ASSERT_EQ(table.exit_code, 0) << table.err;
  std::istringstream lines(table.out);
  int data_lines = 0;
  for (std::string line; std::getline(lines, line);) {
    EXPECT_LE(line.size(), 100u) << "the default table fits 100 columns: " << line;
    if (line.find("unknown") != std::string::npos) ++data_lines;
  }
  EXPECT_EQ(data_lines, 2) << table.out;
}

// `granrheo jobs`: one row per job with its grid point, sample, seed, state, attempts, the
// worker holding it (its --worker-id), cycles done, last update in UTC ISO-8601 and error, in
// JSON (integers as integers), CSV and the table.
TEST_F(ServiceEndToEnd, JobsListsEachJobWithItsStateWorkerAndProgress) {
  start_server();
  const std::string sweep =
      submit(concat({"--mu", "0.5", "--gamma0", "0.01,0.02", "--cycles", "2"}, kSlowProtocol));
  const auto jobs_json = [&] {
    const CommandResult result = cli({"jobs", sweep, "--format", "json"});
    EXPECT_EQ(result.exit_code, 0) << result.err;
    return result.exit_code == 0 ? json::parse(result.out) : json::array();
  };
  json queued = jobs_json();
  ASSERT_EQ(queued.size(), 2u) << queued.dump();
  for (const json& job : queued) {
    EXPECT_EQ(job["state"], "queued") << job.dump();
    EXPECT_TRUE(job["worker"].is_null()) << job.dump();
    EXPECT_EQ(job["attempts"], 0);
    EXPECT_EQ(job["cycles_done"], 0);
    EXPECT_EQ(job["cycles_total"], 2);
  }
  EXPECT_EQ(queued[0]["gamma0"], 0.01);
  EXPECT_EQ(queued[1]["gamma0"], 0.02);

  start_worker("w1");
  json running, leased;
  ASSERT_TRUE(wait_until(
      [&] {
        running = jobs_json();
        for (const json& job : running) {
          if (job["state"] == "leased") leased = job;
        }
        return !leased.is_null();
      },
      seconds(60)))
      << running.dump();
  EXPECT_EQ(leased["worker"], "w1") << running.dump();
  EXPECT_EQ(leased["attempts"], 1);
  for (const json& job : running) {
    if (job != leased) EXPECT_NE(job["state"], "leased") << "one job at a time";
  }

  watch_to_the_end(sweep);
  const json done = jobs_json();
  ASSERT_EQ(done.size(), 2u);
  for (const json& job : done) {
    SCOPED_TRACE(job.dump());
    EXPECT_EQ(job["state"], "done");
    EXPECT_TRUE(job["worker"].is_null());
    EXPECT_EQ(job["attempts"], 1);
    EXPECT_EQ(job["cycles_done"], 2);
    EXPECT_TRUE(job["cycles_done"].is_number_integer());
    EXPECT_EQ(job["mu"], 0.5);
    EXPECT_EQ(job["sample"], 0);
    EXPECT_EQ(job["seed"], 1);
    EXPECT_TRUE(job["error"].is_null());
    EXPECT_TRUE(std::regex_match(job["last_update"].get<std::string>(),
                                 std::regex(R"(20\d\d-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z)")));
  }
  const CommandResult csv = cli({"jobs", sweep, "--format", "csv"});
  ASSERT_EQ(csv.exit_code, 0) << csv.err;
  EXPECT_EQ(csv.out.rfind("job_id,omega,phi,mu,gamma0,sample,seed,state,attempts,worker,"
                          "cycles_done,cycles_total,last_update,error\n",
                          0),
            0u)
      << csv.out;
  const CommandResult table = cli({"jobs", sweep});
  ASSERT_EQ(table.exit_code, 0) << table.err;
  EXPECT_NE(table.out.find("done"), std::string::npos) << table.out;
  EXPECT_EQ(table.out.find("omega"), std::string::npos) << "one omega: no column\n" << table.out;
  // The text tables of `jobs` and `status` fit a 100-column terminal.
  const CommandResult status = cli({"status", sweep});
  for (const std::string* text : {&table.out, &status.out}) {
    std::istringstream lines(*text);
    for (std::string line; std::getline(lines, line);) EXPECT_LE(line.size(), 100u) << line;
  }
}

// Every command that takes SWEEP takes its full id, a unique id prefix or its --name; a name two
// sweeps share is bad usage (exit 2) listing both, an unknown sweep is said to be unknown.
TEST_F(ServiceEndToEnd, EveryCommandFindsASweepByIdPrefixOrName) {
  start_server();
  start_worker("w1");
  const std::string sweep = submit(concat(
      {"--mu", "0.5", "--gamma0", "0.01", "--cycles", "1", "--name", "scan-a"}, kFastProtocol));
  watch_to_the_end(sweep);
  const std::vector<std::string> job{"--mu", "0.5", "--gamma0", "0.01", "--format", "json"};
  for (const std::string& reference : {sweep, sweep.substr(0, 6), std::string("scan-a")}) {
    SCOPED_TRACE(reference);
    const CommandResult status = cli({"status", reference, "--format", "json"});
    ASSERT_EQ(status.exit_code, 0) << status.err;
    EXPECT_EQ(json::parse(status.out)[0]["sweep_id"], sweep);
    EXPECT_EQ(cli({"watch", reference}).exit_code, 0);
    const CommandResult results = cli({"results", reference, "--format", "json"});
    ASSERT_EQ(results.exit_code, 0) << results.err;
    EXPECT_EQ(json::parse(results.out).size(), 1u);
    const CommandResult cycles = cli(concat({"cycles", reference}, job));
    ASSERT_EQ(cycles.exit_code, 0) << cycles.err;
    EXPECT_EQ(json::parse(cycles.out).size(), 1u);
    EXPECT_EQ(cli(concat({"trajectories", reference}, job)).exit_code, 0);
    const CommandResult jobs = cli({"jobs", reference, "--format", "json"});
    ASSERT_EQ(jobs.exit_code, 0) << jobs.err;
    EXPECT_EQ(json::parse(jobs.out)[0]["state"], "done");
    EXPECT_EQ(cli({"cancel", reference}).exit_code, 0);
  }

  const std::string first = submit(concat(
      {"--mu", "0.4", "--gamma0", "0.01", "--cycles", "1", "--name", "twin"}, kFastProtocol));
  const std::string second = submit(concat(
      {"--mu", "0.3", "--gamma0", "0.01", "--cycles", "1", "--name", "twin"}, kFastProtocol));
  for (const std::vector<std::string>& command :
       {std::vector<std::string>{"status", "twin"},
        {"jobs", "twin"},
        {"cancel", "twin"},
        {"cycles", "twin", "--mu", "0.4", "--gamma0", "0.01"}}) {
    SCOPED_TRACE(command[0]);
    const CommandResult ambiguous = cli(command);
    EXPECT_EQ(ambiguous.exit_code, 2) << ambiguous.err;
    EXPECT_NE(ambiguous.err.find("'twin' is ambiguous"), std::string::npos) << ambiguous.err;
    EXPECT_NE(ambiguous.err.find(first), std::string::npos) << ambiguous.err;
    EXPECT_NE(ambiguous.err.find(second), std::string::npos) << ambiguous.err;
    EXPECT_TRUE(ambiguous.out.empty());
  }
  const CommandResult unknown = cli({"results", "no-such-sweep"});
  EXPECT_EQ(unknown.exit_code, 3) << unknown.err;
  EXPECT_NE(unknown.err.find("no sweep 'no-such-sweep'"), std::string::npos) << unknown.err;
}

// `granrheo status` names the workers: the one-sweep form those holding its jobs, the
// all-sweeps form every worker heard from, each with its jobs and last contact; a sweep whose
// worker died shows none once the lease expires, while the dead worker's last contact ages.
TEST_F(ServiceEndToEnd, StatusShowsTheWorkersTheirJobsAndLastContact) {
  start_server(/*lease_seconds=*/2);
  const std::string sweep =
      submit(concat({"--mu", "0.5", "--gamma0", "0.01", "--cycles", "20"}, kSlowProtocol));
  const auto status_json = [&] {
    const CommandResult result = cli({"status", sweep, "--format", "json"});
    EXPECT_EQ(result.exit_code, 0) << result.err;
    return result.exit_code == 0 ? json::parse(result.out)[0] : json::object();
  };
  EXPECT_TRUE(status_json()["workers"].is_null());
  CommandResult table = cli({"status", sweep});
  EXPECT_NE(table.out.find("workers: none holds a job of this sweep"), std::string::npos)
      << table.out;

  Process& worker = start_worker("w1");
  json running;
  ASSERT_TRUE(wait_until(
      [&] {
        running = status_json();
        return running["workers"] == "w1";
      },
      seconds(60)))
      << running.dump();
  EXPECT_TRUE(std::regex_match(running["last_contact"].get<std::string>(),
                               std::regex(R"(20\d\d-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z)")))
      << running.dump();
  table = cli({"status", sweep});
  EXPECT_TRUE(std::regex_search(table.out, std::regex(R"(\nw1 +1 +1 +20\d\d-.*Z \(\d+s ago\))")))
      << table.out;
  CommandResult all = cli({"status"});
  EXPECT_TRUE(std::regex_search(all.out, std::regex(R"(\nworkers:\n(.*\n)*w1 +1 )"))) << all.out;

  worker.signal(SIGKILL);
  worker.wait(seconds(10));
  ASSERT_TRUE(wait_until([&] { return status_json()["workers"].is_null(); }, seconds(30)))
      << "the dead worker's lease expires";
  table = cli({"status", sweep});
  EXPECT_NE(table.out.find("workers: none holds a job of this sweep"), std::string::npos)
      << table.out;
  all = cli({"status"});
  EXPECT_TRUE(std::regex_search(all.out, std::regex(R"(\nw1 +0 +- +20\d\d-.*Z \(\d+s ago\))")))
      << "still known, holding nothing:\n"
      << all.out;
  cli({"cancel", sweep});
}

// The results and cycles CSV/JSON say where they came from: N, phi, omega, dt, cycles, contact
// law, equations and the samples and first seed (results) or the job's mu, gamma0, sample and
// seed (cycles), with the defaults the jobs ran with filled in, and the worker's build.
TEST_F(ServiceEndToEnd, ResultsAndCyclesCarryTheirProvenance) {
  const CommandResult worker_version = run_command({GRANRHEO_WORKER_BINARY, "--version"});
  ASSERT_EQ(worker_version.out.rfind("granrheo-worker ", 0), 0u) << worker_version.out;
  // "0.1.0+gcb86743" or the like: no comma, quote or space, so one plain CSV cell.
  std::string build = worker_version.out.substr(std::string("granrheo-worker ").size());
  if (!build.empty() && build.back() == '\n') build.pop_back();
  ASSERT_TRUE(std::regex_match(build, std::regex("[0-9][0-9A-Za-z.+-]*"))) << build;
  start_server();
  start_worker("w1");
  const std::string sweep = submit(
      concat({"--mu", "0.5", "--gamma0", "0.02", "--cycles", "2", "--samples", "2", "--seed", "7"},
             kFastProtocol));
  watch_to_the_end(sweep);
  const json rows = results_json(sweep);
  ASSERT_EQ(rows.size(), 1u);
  const json& row = rows[0];
  EXPECT_EQ(row["n_particles"], 64) << row.dump();
  EXPECT_EQ(row["phi"], 0.87) << "the default, filled in";
  EXPECT_EQ(row["omega"], 0.1);
  EXPECT_EQ(row["dt"], 0.05);
  EXPECT_EQ(row["cycles"], 2);
  EXPECT_EQ(row["contact_law"], "paper");
  EXPECT_EQ(row["equations"], "sllod");
  EXPECT_EQ(row["sweep_samples"], 2);
  EXPECT_EQ(row["base_seed"], 7);
  EXPECT_EQ(row["build_version"], build) << "both samples by the one worker";
  const CommandResult results = cli({"results", sweep, "--format", "csv"});
  ASSERT_EQ(results.exit_code, 0) << results.err;
  std::istringstream result_lines(results.out);
  std::string result_header, result_row;
  std::getline(result_lines, result_header);
  std::getline(result_lines, result_row);
  EXPECT_TRUE(result_header.ends_with(",build_version")) << result_header;
  EXPECT_TRUE(result_row.ends_with("," + build)) << result_row;

  const CommandResult cycles =
      cli({"cycles", sweep, "--mu", "0.5", "--gamma0", "0.02", "--sample", "1", "--format", "csv"});
  ASSERT_EQ(cycles.exit_code, 0) << cycles.err;
  std::istringstream lines(cycles.out);
  std::string header, line;
  std::getline(lines, header);
  EXPECT_TRUE(
      header.ends_with(",mu,gamma0,sample,seed,n_particles,phi,omega,dt,cycles,"
                       "contact_law,equations,build_version"))
      << header;
  int data_lines = 0;
  while (std::getline(lines, line)) {
    ++data_lines;
    EXPECT_TRUE(line.ends_with(",0.5,0.02,1,8,64,0.87,0.1,0.05,2,paper,sllod," + build)) << line;
  }
  EXPECT_EQ(data_lines, 2);
  // One cycle record: the columns before the provenance are CycleRow's fields in declaration
  // order (the store's columns come from the same descriptor), and `granrheo run` of the same
  // job writes the same header and the same rows, provenance included.
  std::string fields;
  const auto* descriptor = v1::CycleRow::descriptor();
  for (int i = 0; i < descriptor->field_count(); ++i) {
    fields += (i ? "," : "") + descriptor->field(i)->name();
  }
  EXPECT_EQ(header.rfind(fields + ",mu,", 0), 0u) << header;
  std::vector<std::string> local_run{
      GRANRHEO_CLI_BINARY, "run", "--mu",     "0.5", "--gamma0", "0.02", "--seed", "8",
      "--cycles",          "2",   "--format", "csv", "--quiet"};
  local_run.insert(local_run.end(), kFastProtocol.begin(), kFastProtocol.end());
  const CommandResult local = run_command(local_run);
  ASSERT_EQ(local.exit_code, 0) << local.err;
  std::istringstream local_lines(local.out), service_lines(cycles.out);
  std::string local_line, service_line;
  std::getline(local_lines, local_line);
  EXPECT_EQ(local_line, header) << "the same columns, provenance included";
  std::getline(service_lines, service_line);
  // The observables before wall_seconds, the one field the two runs measure for themselves.
  auto observables = [](const std::string& row) {
    return row.substr(0, row.rfind(',', row.find(",0.5,0.02,") - 1));
  };
  int local_rows = 0;
  while (std::getline(local_lines, local_line) && std::getline(service_lines, service_line)) {
    ++local_rows;
    EXPECT_EQ(observables(local_line), observables(service_line)) << service_line;
    // A run has no sample; the rest of its provenance is the job's.
    EXPECT_TRUE(local_line.ends_with(",0.5,0.02,,8,64,0.87,0.1,0.05,2,paper,sllod," + build))
        << local_line;
  }
  EXPECT_EQ(local_rows, 2);
  // The readable cycles table keeps to the observables.
  const CommandResult table = cli({"cycles", sweep, "--mu", "0.5", "--gamma0", "0.02"});
  EXPECT_EQ(table.out.find("contact_law"), std::string::npos) << table.out;
  EXPECT_EQ(table.out.find(build), std::string::npos) << table.out;
}

}  // namespace
}  // namespace granrheo::e2e
