// The granrheo CLI as scripts meet it: exit codes, one-line reasons naming the field, typos
// answered with the nearest known name, connection mistakes answered with their likely fix, the
// embedded one-machine mode, --db reads of its file with no server running, Ctrl-C during
// `granrheo run`, and what all three programs share (--version, logs on stderr).
#include <gtest/gtest.h>
#include <signal.h>

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <thread>

#include "tests/e2e/harness.h"

namespace granrheo::e2e {
namespace {

using nlohmann::json;

CommandResult granrheo(std::vector<std::string> arguments,
                       const std::map<std::string, std::string>& environment = {},
                       const std::string& folder = "") {
  arguments.insert(arguments.begin(), GRANRHEO_CLI_BINARY);
  return run_command(arguments, environment, folder);
}

std::string file_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

void write_file(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

// A scratch folder for one test's files (removed by the test).
std::string scratch_folder() {
  char pattern[] = "/tmp/granrheo-cli-XXXXXX";
  return mkdtemp(pattern);
}

struct BadSubmit {
  std::vector<std::string> arguments;
  std::string field;
};

TEST(Cli, BadSweepInputExits2NamingTheField) {
  const std::vector<BadSubmit> cases{
      {{"--mu", "-1", "--gamma0", "0.01"}, "mu"},
      {{"--mu", "0.1", "--gamma0", "2"}, "gamma0"},
      {{"--mu", "0.1", "--gamma0", "0"}, "gamma0"},
      {{"--mu", "nan", "--gamma0", "0.01"}, "mu"},
      {{"--mu", "0:1:3", "--gamma0", "0.01"}, "mu"},
      {{"--mu", "0.1,,1", "--gamma0", "0.01"}, "mu"},
      {{"--mu", "0.1", "--gamma0", "1e-3:1e-1:1"}, "gamma0"},
      {{"--mu", "0.1", "--gamma0", "0.01", "--dt", "1"}, "dt"},
      {{"--mu", "0.1", "--gamma0", "0.01", "--phi", "0.99"}, "phi"},
      {{"--mu", "0.1", "--gamma0", "0.01", "--samples", "0"}, "samples"},
      {{"--mu", "0.1", "--gamma0", "0.01", "--contact", "hertz"}, "contact_law"},
  };
  for (const BadSubmit& bad : cases) {
    std::vector<std::string> arguments{"submit"};
    arguments.insert(arguments.end(), bad.arguments.begin(), bad.arguments.end());
    // No server listens there: the input is refused before any is asked.
    arguments.insert(arguments.end(),
                     {"--server", "127.0.0.1:" + std::to_string(free_loopback_port())});
    const CommandResult result = granrheo(arguments, {{"GRANRHEO_TOKEN", "x"}});
    SCOPED_TRACE(bad.field);
    EXPECT_EQ(result.exit_code, 2) << result.err;
    EXPECT_NE(result.err.find(bad.field), std::string::npos) << result.err;
    EXPECT_EQ(std::count(result.err.begin(), result.err.end(), '\n'), 1) << result.err;
    EXPECT_TRUE(result.out.empty());
  }
}

TEST(Cli, AnUnreachableServerExits4) {
  const std::string address = "127.0.0.1:" + std::to_string(free_loopback_port());
  for (const std::vector<std::string>& command : {std::vector<std::string>{"status"},
                                                  {"results", "nosuchsweep"},
                                                  {"submit", "--mu", "0.1", "--gamma0", "0.01"}}) {
    std::vector<std::string> arguments = command;
    arguments.insert(arguments.end(), {"--server", address});
    const CommandResult result = granrheo(arguments, {{"GRANRHEO_TOKEN", "x"}});
    EXPECT_EQ(result.exit_code, 4) << command[0] << ": " << result.err;
    EXPECT_NE(result.err.find("unreachable"), std::string::npos) << result.err;
  }
}

// A mistyped subcommand or option is named, with the nearest known name, whatever CLI11 would
// have complained of instead (a missing subcommand, a missing required option, a stray value).
TEST(Cli, TyposAreAnsweredWithTheNearestName) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases{
      {{"stauts"}, "unknown command 'stauts'; did you mean 'status'?"},
      {{"resluts", "abc"}, "unknown command 'resluts'; did you mean 'results'?"},
      {{"frobnicate"}, "unknown command 'frobnicate' (granrheo --help lists the commands)"},
      {{"run", "--gama0", "0.01"}, "unknown option --gama0 of 'run'; did you mean '--gamma0'?"},
      {{"submit", "--mu", "0.1", "--gama0", "0.01"},
       "unknown option --gama0 of 'submit'; did you mean '--gamma0'?"},
      {{"run", "--mu=-1", "--cylces=3"},
       "unknown option --cylces of 'run'; did you mean '--cycles'?"},
      {{"status", "--sever", "127.0.0.1:1"},
       "unknown option --sever of 'status'; did you mean '--server'?"},
      {{"run", "--colour"}, "unknown option --colour of 'run' (granrheo run --help lists"},
  };
  for (const auto& [arguments, message] : cases) {
    SCOPED_TRACE(arguments[0] + " " + (arguments.size() > 1 ? arguments[1] : ""));
    const CommandResult result = granrheo(arguments, {{"GRANRHEO_TOKEN", "x"}});
    EXPECT_EQ(result.exit_code, 2) << result.err;
    EXPECT_NE(result.err.find(message), std::string::npos) << result.err;
    EXPECT_EQ(std::count(result.err.begin(), result.err.end(), '\n'), 1) << result.err;
  }
  // Negative numbers are values, not options; a known name with a bad value keeps CLI11's
  // message, which names the option.
  const CommandResult negative = granrheo({"run", "--mu", "-1", "--N", "1"});
  EXPECT_EQ(negative.exit_code, 2);
  EXPECT_EQ(negative.err.find("unknown"), std::string::npos) << negative.err;
  const CommandResult bad_value = granrheo({"run", "--format", "xml"});
  EXPECT_EQ(bad_value.exit_code, 2);
  EXPECT_NE(bad_value.err.find("--format"), std::string::npos) << bad_value.err;
}

TEST(Cli, NoTokenIsAUsageError) {
  const CommandResult result =
      granrheo({"status", "--server", "127.0.0.1:1"}, {{"GRANRHEO_TOKEN", ""}});
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("token"), std::string::npos) << result.err;
}

TEST(Cli, DbOfAMissingFileIsAUsageErrorAndCreatesNothing) {
  char folder_template[] = "/tmp/granrheo-nodb-XXXXXX";
  ASSERT_NE(mkdtemp(folder_template), nullptr);
  const std::string folder = folder_template;
  const CommandResult result = granrheo({"status", "--db", "missing.db"}, {}, folder);
  EXPECT_EQ(result.exit_code, 2) << result.err;
  EXPECT_NE(result.err.find("missing.db"), std::string::npos) << result.err;
  EXPECT_NE(run_command({"/usr/bin/test", "-e", folder + "/missing.db"}).exit_code, 0);
  run_command({"/bin/rm", "-rf", folder});
}

TEST(Cli, LocalThenStatusAndResultsReadTheSameFile) {
  char folder_template[] = "/tmp/granrheo-local-XXXXXX";
  ASSERT_NE(mkdtemp(folder_template), nullptr);
  const std::string folder = folder_template;
  const CommandResult local =
      granrheo({"local", "--mu", "0.1,1", "--gamma0", "1e-3,1e-2", "--N", "64", "--omega", "0.1",
                "--cycles", "2", "--workers", "2", "--format", "csv"},
               {}, folder);
  ASSERT_EQ(local.exit_code, 0) << local.err;
  EXPECT_EQ(local.out.rfind("mu,gamma0,samples,storage_modulus,", 0), 0u) << local.out;

  const CommandResult status =
      granrheo({"status", "--db", "granrheo.db", "--format", "json"}, {}, folder);
  ASSERT_EQ(status.exit_code, 0) << status.err;
  const json sweeps = json::parse(status.out);
  ASSERT_EQ(sweeps.size(), 1u);
  EXPECT_EQ(sweeps[0]["state"], "done");
  const std::string sweep_id = sweeps[0]["sweep_id"];

  const CommandResult results =
      granrheo({"results", sweep_id, "--db", "granrheo.db", "--format", "json"}, {}, folder);
  ASSERT_EQ(results.exit_code, 0) << results.err;
  const json rows = json::parse(results.out);
  ASSERT_EQ(rows.size(), 4u);
  for (const json& row : rows) {
    EXPECT_EQ(row["samples"], 1);
    EXPECT_TRUE(row["storage_modulus"].is_number());
    // One sample has no standard error: null, not 0.
    EXPECT_TRUE(row["storage_modulus_se"].is_null()) << row.dump();
    EXPECT_TRUE(row["loop_area_se"].is_null()) << row.dump();
  }
  // The same table as the local run printed, through the same file.
  const CommandResult csv =
      granrheo({"results", sweep_id, "--db", "granrheo.db", "--format", "csv"}, {}, folder);
  EXPECT_EQ(csv.out, local.out);
  run_command({"/bin/rm", "-rf", folder});
}

// --linear-response end to end: a job of `granrheo run` and the jobs of a sweep through the
// service (`granrheo local`: the server, its store and the workers) carry the G'_0 that
// `granrheo linear-response` computes for the same packing, bit for bit, and the results give
// G'/G'_0 per sample with it; a sweep without the option has none.
TEST(Cli, TheLinearResponseOptionReachesRunAndTheResults) {
  const std::vector<std::string> job = {"--N", "64", "--mu", "0.5", "--omega", "0.1"};
  std::vector<double> exact;
  for (const char* seed : {"1", "2"}) {
    std::vector<std::string> arguments = {"linear-response", "--seed", seed, "--format", "json"};
    arguments.insert(arguments.end(), job.begin(), job.end());
    const CommandResult linear = granrheo(arguments);
    ASSERT_EQ(linear.exit_code, 0) << linear.err;
    exact.push_back(json::parse(linear.out)["storage_modulus"].get<double>());
  }
  std::vector<std::string> run = {"run", "--gamma0",          "1e-3",     "--cycles", "2", "--seed",
                                  "2",   "--linear-response", "--format", "json"};
  run.insert(run.end(), job.begin(), job.end());
  const CommandResult ran = granrheo(run);
  ASSERT_EQ(ran.exit_code, 0) << ran.err;
  const json report = json::parse(ran.out);
  EXPECT_EQ(report["params"]["linear_response"], true);
  EXPECT_EQ(report["linear_response"]["storage_modulus"].get<double>(), exact[1]);
  EXPECT_DOUBLE_EQ(report["linear_response"]["storage_ratio"].get<double>(),
                   report["storage_modulus"].get<double>() / exact[1]);

  char folder_template[] = "/tmp/granrheo-linear-XXXXXX";
  ASSERT_NE(mkdtemp(folder_template), nullptr);
  const std::string folder = folder_template;
  for (const bool with : {true, false}) {
    std::vector<std::string> local = {"local", "--gamma0",  "1e-3", "--samples", "2",   "--cycles",
                                      "2",     "--workers", "2",    "--format",  "json"};
    local.insert(local.end(), job.begin(), job.end());
    if (with) local.push_back("--linear-response");
    const CommandResult sweep = granrheo(local, {}, folder);
    ASSERT_EQ(sweep.exit_code, 0) << sweep.err;
    const json rows = json::parse(sweep.out);
    ASSERT_EQ(rows.size(), 1u);
    if (!with) {
      EXPECT_TRUE(rows[0]["linear_response_modulus"].is_null()) << rows.dump();
      EXPECT_TRUE(rows[0]["linear_response_ratio"].is_null()) << rows.dump();
      continue;
    }
    EXPECT_DOUBLE_EQ(rows[0]["linear_response_modulus"].get<double>(), (exact[0] + exact[1]) / 2);
    EXPECT_DOUBLE_EQ(rows[0]["linear_response_modulus_se"].get<double>(),
                     std::fabs(exact[0] - exact[1]) / 2);
    // Per sample G'/G'_0 with its own packing's G'_0: at gamma0 = 1e-3 and mu = 0.5 these
    // 64-disk packings are near their linear regime (measured 1.008 and 1.022 for seeds 1 and
    // 2 at omega = 0.1 after 2 cycles: rate and start-up, not the ratio's arithmetic, which
    // the results test checks exactly).
    EXPECT_NEAR(rows[0]["linear_response_ratio"].get<double>(), 1.0, 0.1) << rows.dump();
  }
  run_command({"/bin/rm", "-rf", folder});
}

// `submit --dry-run` lists the sweep's jobs in the server's order (omega outermost, then mu,
// gamma0, sample) with their seeds and shear cost, asks no server (the address given has none
// listening), submits nothing, and refuses what the server or a worker would refuse, naming it.
TEST(Cli, SubmitDryRunListsTheJobsAndTheirCostWithoutAServer) {
  const std::string nowhere = "127.0.0.1:" + std::to_string(free_loopback_port());
  const CommandResult dry =
      granrheo({"submit", "--dry-run", "--mu",      "0.1,1", "--gamma0", "1e-3",     "--samples",
                "2",      "--omega",   "1e-2,1e-3", "--N",   "100",      "--cycles", "3",
                "--seed", "5",         "--format",  "json",  "--server", nowhere});
  ASSERT_EQ(dry.exit_code, 0) << dry.err;
  const json jobs = json::parse(dry.out);
  ASSERT_EQ(jobs.size(), 8u);
  const double omegas[] = {1e-2, 1e-3}, mus[] = {0.1, 1.0};
  int k = 0;
  for (double omega : omegas) {
    for (double mu : mus) {
      for (int sample = 0; sample < 2; ++sample, ++k) {
        EXPECT_EQ(jobs[k]["omega"].get<double>(), omega) << k;
        EXPECT_EQ(jobs[k]["mu"].get<double>(), mu) << k;
        EXPECT_EQ(jobs[k]["sample"], sample) << k;
        EXPECT_EQ(jobs[k]["seed"], 5 + sample) << k;
        const double cycle_steps = std::ceil(2 * M_PI / omega / 0.05);
        EXPECT_EQ(jobs[k]["steps_per_cycle"].get<double>(), cycle_steps) << k;
        EXPECT_EQ(jobs[k]["shear_particle_steps"].get<double>(), 100 * 3 * cycle_steps) << k;
      }
    }
  }
  EXPECT_NE(dry.err.find("8 jobs"), std::string::npos) << dry.err;
  EXPECT_NE(dry.err.find("nothing submitted"), std::string::npos) << dry.err;
  // The rate of the estimate: this build's for the sweep's form unless --rate names one.
  EXPECT_NE(dry.err.find("core-hours at 4e+07 particle-steps"), std::string::npos) << dry.err;
  const std::vector<std::string> small = {"submit", "--dry-run", "--mu", "0.1",      "--gamma0",
                                          "1e-3",   "--N",       "64",   "--cycles", "2"};
  std::vector<std::string> booked = small;
  booked.push_back("--dissipation-channels");
  const CommandResult channels = granrheo(booked);
  EXPECT_NE(channels.err.find("core-hours at 2.3e+07 particle-steps"), std::string::npos)
      << channels.err;
  std::vector<std::string> given = booked;
  given.insert(given.end(), {"--rate", "1.5e7"});
  const CommandResult named = granrheo(given);
  EXPECT_NE(named.err.find("core-hours at 1.5e+07 particle-steps"), std::string::npos) << named.err;
  // --measure-rate: this build's rate on this machine, measured first and used for the total.
  const CommandResult measured =
      granrheo({"submit", "--dry-run", "--measure-rate", "--mu", "0.1", "--gamma0", "1e-3", "--N",
                "64", "--omega", "1e-3", "--cycles", "2"});
  ASSERT_EQ(measured.exit_code, 0) << measured.err;
  std::smatch rate, used;
  ASSERT_TRUE(std::regex_search(measured.err, rate,
                                std::regex("measured ([0-9.e+]+) particle-steps per second")))
      << measured.err;
  ASSERT_TRUE(
      std::regex_search(measured.err, used, std::regex("core-hours at ([0-9.e+]+) particle-steps")))
      << measured.err;
  EXPECT_EQ(rate[1], used[1]);
  EXPECT_GT(std::stod(rate[1]), 1e5);
  EXPECT_EQ(granrheo({"submit", "--measure-rate", "--mu", "0.1", "--gamma0", "1e-3"}).exit_code, 2);
  // What only the server's check of a sweep refuses (a grid value twice), named as the server
  // names it.
  const CommandResult bad =
      granrheo({"submit", "--dry-run", "--mu", "0.1,0.1", "--gamma0", "1e-3", "--cycles", "3"});
  EXPECT_EQ(bad.exit_code, 2) << bad.err;
  EXPECT_NE(bad.err.find("spec.mu[1]: duplicate value 0.1"), std::string::npos) << bad.err;
  EXPECT_TRUE(bad.out.empty()) << bad.out;
}

// Extended XYZ frames of 64 disks in `path` (each frame: count, comment, 64 rows).
int frames_in(const std::string& path) {
  const std::string text = file_text(path);
  return static_cast<int>(std::count(text.begin(), text.end(), '\n') / (64 + 2));
}

// A sweep file holds the sweep flags without their dashes, grids as lists or as text: its jobs
// are those of the same flags, and a flag on the command line overrides the file's key.
TEST(Cli, ASweepFileMeansWhatItsFlagsMeanAndAFlagOverridesIt) {
  const std::string folder = scratch_folder();
  const std::string file = folder + "/sweep.yaml";
  write_file(file,
             "# a small friction scan\n"
             "name: file-sweep\n"
             "mu: [0.1, 1]\n"
             "gamma0: \"1e-3:1e-2:2\"\n"
             "samples: 2\n"
             "seed: 7\n"
             "N: 100\n"
             "cycles: 3\n"
             "omega: [1e-2, 1e-3]\n"
             "early-stop: true\n"
             "early-stop-cycles: 2\n"
             "trajectory-particles: [0, 5]\n");
  const std::vector<std::string> flags{"--mu",
                                       "0.1,1",
                                       "--gamma0",
                                       "1e-3:1e-2:2",
                                       "--samples",
                                       "2",
                                       "--seed",
                                       "7",
                                       "--N",
                                       "100",
                                       "--cycles",
                                       "3",
                                       "--omega",
                                       "1e-2,1e-3",
                                       "--early-stop",
                                       "--early-stop-cycles",
                                       "2",
                                       "--trajectory-particles",
                                       "0,5"};
  auto dry_run = [](std::vector<std::string> arguments) {
    arguments.insert(arguments.begin(), {"submit", "--dry-run", "--format", "csv"});
    return granrheo(arguments);
  };
  const CommandResult from_file = dry_run({"--file", file});
  ASSERT_EQ(from_file.exit_code, 0) << from_file.err;
  const CommandResult from_flags = dry_run(flags);
  ASSERT_EQ(from_flags.exit_code, 0) << from_flags.err;
  EXPECT_EQ(from_file.out, from_flags.out);
  EXPECT_NE(from_file.err.find("16 jobs"), std::string::npos) << from_file.err;

  // The command line wins: one mu, 4 cycles.
  const CommandResult overridden = dry_run({"--file", file, "--mu", "0.5", "--cycles", "4"});
  ASSERT_EQ(overridden.exit_code, 0) << overridden.err;
  std::vector<std::string> override_flags = flags;
  override_flags[1] = "0.5";
  override_flags[11] = "4";
  EXPECT_EQ(overridden.out, dry_run(override_flags).out);
  EXPECT_NE(overridden.err.find("8 jobs"), std::string::npos) << overridden.err;

  // JSON is YAML: the same sweep as a JSON file.
  const std::string json_file = folder + "/sweep.json";
  write_file(json_file,
             R"({"mu": [0.1, 1], "gamma0": "1e-3:1e-2:2", "samples": 2, "seed": 7, "N": 100,
                 "cycles": 3, "omega": [1e-2, 1e-3], "early-stop": true,
                 "early-stop-cycles": 2, "trajectory-particles": [0, 5]})");
  EXPECT_EQ(dry_run({"--file", json_file}).out, from_flags.out);
  run_command({"/bin/rm", "-rf", folder});
}

// A mistake in a sweep file is a usage error naming the file, the line and the key, with the
// nearest key for a typo; nothing is submitted (no server is asked: none listens).
TEST(Cli, ASweepFileWithAMistakeIsRefusedNamingTheKey) {
  const std::string folder = scratch_folder();
  const std::string file = folder + "/sweep.yaml";
  const std::string nowhere = "127.0.0.1:" + std::to_string(free_loopback_port());
  struct Case {
    std::string text, message;
  };
  const std::vector<Case> cases{
      {"mu: 0.1\ngama0: 0.01\n", "line 2: unknown key 'gama0'; did you mean 'gamma0'?"},
      {"mu: 0.1\ngamma0: 0.01\nN: many\n", "line 3: N: "},
      {"mu: 0.1\ngamma0: 0.01\ncycles: [3, 4]\n", "line 3: cycles: takes one value, not a list"},
      {"mu: 0.1\ngamma0: 0.01\nomega:\n", "line 3: omega: has no value"},
      {"mu: 0.1\ngamma0: 0.01\nserver: 127.0.0.1:1\n", "unknown key 'server'"},
      {"mu: [0.1\ngamma0: 0.01\n", ": not YAML: "},
      {"- mu\n- 0.1\n", "must be a mapping of sweep flags to values"},
      {"gamma0: 0.01\n",
       "--mu is required: a list or start:stop:count, as a flag or in the --file"},
      {"mu: [0.1, -1]\ngamma0: 0.01\n", "mu"},
  };
  for (const Case& bad : cases) {
    SCOPED_TRACE(bad.text);
    write_file(file, bad.text);
    const CommandResult result =
        granrheo({"submit", "--file", file, "--server", nowhere}, {{"GRANRHEO_TOKEN", "x"}});
    EXPECT_EQ(result.exit_code, 2) << result.err;
    EXPECT_NE(result.err.find(bad.message), std::string::npos) << result.err;
    EXPECT_TRUE(result.out.empty()) << result.out;
  }
  const CommandResult missing =
      granrheo({"submit", "--file", folder + "/none.yaml", "--server", nowhere});
  EXPECT_EQ(missing.exit_code, 2) << missing.err;
  EXPECT_NE(missing.err.find("none.yaml"), std::string::npos) << missing.err;
  run_command({"/bin/rm", "-rf", folder});
}

// Ctrl-C in the middle of a long `granrheo run` prints the cycles finished so far in the format
// asked for, marked as interrupted, and exits 5 with a message; the rows printed are exactly
// the cycles whose end frame was written (t = 0 plus one frame per finished cycle).
// `run --threads K` gives the same G', G'', A, dr, MSD and energy balance to the bit as one
// thread, and a count outside [1, 256] is refused naming --threads.
TEST(Cli, RunOnSeveralThreadsGivesTheSameBits) {
  const std::vector<std::string> job = {"run",      "--N",      "200",     "--mu", "0.5",
                                        "--gamma0", "0.1",      "--omega", "0.1",  "--cycles",
                                        "2",        "--format", "json"};
  std::vector<json> cycles;
  for (const char* threads : {"1", "2"}) {
    std::vector<std::string> arguments = job;
    arguments.insert(arguments.end(), {"--threads", threads});
    const CommandResult ran = granrheo(arguments);
    ASSERT_EQ(ran.exit_code, 0) << ran.err;
    json report = json::parse(ran.out);
    for (json& cycle : report["cycles"]) {
      cycle.erase("wall_seconds");
    }
    cycles.push_back(report["cycles"]);
  }
  ASSERT_EQ(cycles[0].size(), 2u);
  EXPECT_EQ(cycles[0], cycles[1]);
  for (const char* threads : {"0", "257"}) {
    std::vector<std::string> arguments = job;
    arguments.insert(arguments.end(), {"--threads", threads});
    const CommandResult refused = granrheo(arguments);
    EXPECT_EQ(refused.exit_code, 2) << refused.err;
    EXPECT_NE(refused.err.find("--threads"), std::string::npos) << refused.err;
    EXPECT_NE(refused.err.find("not in range 1 to 256"), std::string::npos) << refused.err;
  }
}

TEST(Cli, InterruptedRunPrintsTheFinishedCyclesAndExits5) {
  char folder_template[] = "/tmp/granrheo-interrupt-XXXXXX";
  ASSERT_NE(mkdtemp(folder_template), nullptr);
  const std::string folder = folder_template;
  for (const std::string format : {"csv", "json"}) {
    SCOPED_TRACE(format);
    const std::string frames = folder + "/" + format + ".xyz";
    const std::string out = folder + "/" + format + ".out", err = folder + "/" + format + ".err";
    // sh execs granrheo (same pid, so the signal reaches it) with stderr in its own file.
    Process run({"/bin/sh",
                 "-c",
                 "exec \"$0\" \"$@\" 2>" + err,
                 GRANRHEO_CLI_BINARY,
                 "run",
                 "--N",
                 "64",
                 "--mu",
                 "0.5",
                 "--gamma0",
                 "0.01",
                 "--omega",
                 "0.1",
                 "--cycles",
                 "100000",
                 "--format",
                 format,
                 "--trajectory",
                 frames,
                 "--frames-per-cycle",
                 "0"},
                out);
    ASSERT_TRUE(wait_until([&] { return frames_in(frames) >= 2; }, std::chrono::seconds(120)))
        << file_text(err);
    run.signal(SIGINT);
    EXPECT_EQ(run.wait(std::chrono::seconds(60)), 5) << file_text(err);
    const int finished = frames_in(frames) - 1;
    ASSERT_GE(finished, 1);
    ASSERT_LT(finished, 100000);
    const std::string stdout_text = file_text(out), stderr_text = file_text(err);
    EXPECT_NE(stderr_text.find("interrupted after " + std::to_string(finished) + " of 100000"),
              std::string::npos)
        << stderr_text;
    if (format == "csv") {
      std::istringstream lines(stdout_text);
      std::string line;
      std::getline(lines, line);
      EXPECT_EQ(line.rfind("cycle,storage_modulus,", 0), 0u) << stdout_text;
      int rows = 0;
      while (std::getline(lines, line)) {
        ++rows;
        EXPECT_EQ(line.rfind(std::to_string(rows) + ",", 0), 0u) << line;
      }
      EXPECT_EQ(rows, finished) << stdout_text;
    } else {
      const json result = json::parse(stdout_text);
      EXPECT_EQ(result["interrupted"], true);
      ASSERT_EQ(result["cycles"].size(), static_cast<size_t>(finished));
      EXPECT_EQ(result["cycles"][finished - 1]["cycle"], finished);
      EXPECT_EQ(result["storage_modulus"], result["cycles"][finished - 1]["storage_modulus"]);
    }
  }
  run_command({"/bin/rm", "-rf", folder});
}

// Connection mistakes against a real server process: each message names the likely fix.
class CliConnection : public ServiceTest {
 protected:
  // `granrheo status --server ADDRESS ARGS...` with only the environment given.
  CommandResult status(const std::string& address, std::vector<std::string> arguments,
                       const std::map<std::string, std::string>& environment = {}) const {
    arguments.insert(arguments.begin(), {"status", "--server", address});
    return granrheo(arguments, environment);
  }
  static int lines(const std::string& text) {
    return static_cast<int>(std::count(text.begin(), text.end(), '\n'));
  }
};

TEST_F(CliConnection, AnAddressWithoutAPortIsRefusedNamingTheField) {
  const CommandResult flag = status("127.0.0.1", {}, {{"GRANRHEO_TOKEN", "x"}});
  EXPECT_EQ(flag.exit_code, 2) << flag.err;
  EXPECT_NE(flag.err.find("--server: '127.0.0.1' has no port (host:port"), std::string::npos)
      << flag.err;
  const CommandResult port = status("127.0.0.1:70000", {}, {{"GRANRHEO_TOKEN", "x"}});
  EXPECT_EQ(port.exit_code, 2) << port.err;
  EXPECT_NE(port.err.find("--server: the port of '127.0.0.1:70000' must be a number in [1, 65535]"),
            std::string::npos)
      << port.err;
  const CommandResult variable =
      granrheo({"status"}, {{"GRANRHEO_TOKEN", "x"}, {"GRANRHEO_SERVER", "localhost"}});
  EXPECT_EQ(variable.exit_code, 2) << variable.err;
  EXPECT_NE(variable.err.find("GRANRHEO_SERVER: 'localhost' has no port"), std::string::npos)
      << variable.err;
}

TEST_F(CliConnection, NoServerListeningAsksWhetherItRuns) {
  const std::string address = "127.0.0.1:" + std::to_string(free_loopback_port());
  const CommandResult result = status(address, {"--token-file", client_token_file_});
  EXPECT_EQ(result.exit_code, 4) << result.err;
  EXPECT_NE(result.err.find("is the server running at " + address + "?"), std::string::npos)
      << result.err;
}

TEST_F(CliConnection, PlaintextAgainstATlsServerAsksForTheCa) {
  if (!use_tls()) GTEST_SKIP() << "openssl cannot make a certificate here";
  start_server();
  const CommandResult result = status(server_address(), {"--token-file", client_token_file_});
  EXPECT_EQ(result.exit_code, 4) << result.err;
  EXPECT_NE(result.err.find("closed the connection: if the server serves TLS"), std::string::npos)
      << result.err;
  EXPECT_NE(result.err.find("give --tls-ca"), std::string::npos) << result.err;
  // The same command with the CA works.
  const CommandResult fixed = status(
      server_address(), {"--token-file", client_token_file_, "--tls-ca", client_tls_flags_.back()});
  EXPECT_EQ(fixed.exit_code, 0) << fixed.err;
}

TEST_F(CliConnection, TlsAgainstAPlaintextServerSaysToLeaveTheCaOut) {
  if (!use_tls()) GTEST_SKIP() << "openssl cannot make a certificate here";
  const std::string ca = client_tls_flags_.back();
  server_tls_flags_.clear();  // the server serves plaintext
  start_server();
  const CommandResult result =
      status(server_address(), {"--token-file", client_token_file_, "--tls-ca", ca});
  EXPECT_EQ(result.exit_code, 4) << result.err;
  EXPECT_NE(result.err.find(server_address() + " does not speak TLS: leave --tls-ca out"),
            std::string::npos)
      << result.err;
  // One line: gRPC's own log line of the failed handshake does not reach the terminal.
  EXPECT_EQ(lines(result.err), 1) << result.err;
}

TEST_F(CliConnection, ACaThatDidNotSignTheServerIsNamed) {
  if (!use_tls()) GTEST_SKIP() << "openssl cannot make a certificate here";
  start_server();
  const std::string other = folder_ + "/other.crt";
  ASSERT_EQ(
      run_command({"/usr/bin/openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days",
                   "1", "-subj", "/CN=other", "-keyout", folder_ + "/other.key", "-out", other})
          .exit_code,
      0);
  const CommandResult result =
      status(server_address(), {"--token-file", client_token_file_, "--tls-ca", other});
  EXPECT_EQ(result.exit_code, 4) << result.err;
  EXPECT_NE(result.err.find("the certificate of " + server_address() +
                            " is not signed by the CA in --tls-ca"),
            std::string::npos)
      << result.err;
  EXPECT_EQ(lines(result.err), 1) << result.err;
}

TEST_F(CliConnection, ARefusedTokenNamesWhereItCameFrom) {
  start_server();
  const CommandResult worker_token = status(server_address(), {"--token-file", worker_token_file_});
  EXPECT_EQ(worker_token.exit_code, 3) << worker_token.err;
  EXPECT_NE(worker_token.err.find("refused the token from --token-file " + worker_token_file_),
            std::string::npos)
      << worker_token.err;
  EXPECT_NE(worker_token.err.find("give the client token"), std::string::npos) << worker_token.err;

  const CommandResult wrong =
      status(server_address(), {}, {{"GRANRHEO_TOKEN", "not-the-client-token-0123456789"}});
  EXPECT_EQ(wrong.exit_code, 3) << wrong.err;
  EXPECT_NE(wrong.err.find("refused the token from GRANRHEO_TOKEN (invalid token)"),
            std::string::npos)
      << wrong.err;
  EXPECT_NE(wrong.err.find("GRANRHEO_TOKEN holds the token itself"), std::string::npos)
      << wrong.err;

  // A path in GRANRHEO_TOKEN is sent as the token; the message says to use --token-file.
  const CommandResult path = status(server_address(), {}, {{"GRANRHEO_TOKEN", client_token_file_}});
  EXPECT_EQ(path.exit_code, 3) << path.err;
  EXPECT_NE(path.err.find("its value is the path of a file: give --token-file with that path"),
            std::string::npos)
      << path.err;

  const CommandResult right = status(server_address(), {"--token-file", client_token_file_});
  EXPECT_EQ(right.exit_code, 0) << right.err;
}

// `status SWEEP --format yaml` writes the sweep as the server stored it, every flag written
// out; submitting that file again gives a sweep of the same jobs (every one shared, since each
// job's hash covers its whole protocol), whose own file differs only in the heading's id.
TEST_F(CliConnection, StatusWritesTheSweepAsAFileThatSubmitsTheSameJobs) {
  start_server();
  const CommandResult submitted = cli({"submit",
                                       "--name",
                                       "round trip",
                                       "--priority",
                                       "3",
                                       "--mu",
                                       "0.1,1",
                                       "--gamma0",
                                       "1e-3:1e-2:3",
                                       "--samples",
                                       "2",
                                       "--seed",
                                       "11",
                                       "--N",
                                       "64",
                                       "--cycles",
                                       "4",
                                       "--omega",
                                       "1e-2,2e-2",
                                       "--phi",
                                       "0.86",
                                       "--dt",
                                       "0.04",
                                       "--kt",
                                       "0.3",
                                       "--eta-t",
                                       "0.5",
                                       "--msd-reference",
                                       "1",
                                       "--trajectory-particles",
                                       "3,1",
                                       "--trajectory-samples",
                                       "20",
                                       "--early-stop",
                                       "--early-stop-dr",
                                       "2e-3",
                                       "--early-stop-cycles",
                                       "2",
                                       "--linear-response",
                                       "--prep-phi-step",
                                       "2e-4",
                                       "--equations",
                                       "newton"});
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  const std::string first_id = submitted.out.substr(0, submitted.out.find('\n'));
  const CommandResult first = cli({"status", first_id, "--format", "yaml"});
  ASSERT_EQ(first.exit_code, 0) << first.err;
  EXPECT_NE(first.out.find("name: round trip\n"), std::string::npos) << first.out;
  EXPECT_NE(first.out.find("mu: [0.1, 1]\n"), std::string::npos) << first.out;
  EXPECT_NE(first.out.find("trajectory-particles: [3, 1]\n"), std::string::npos) << first.out;
  EXPECT_NE(first.out.find("early-stop: true\n"), std::string::npos) << first.out;
  EXPECT_NE(first.out.find("kn: 1\n"), std::string::npos) << first.out;  // defaults too

  // Submits the file `text` again: every job is shared with the first sweep. The new id.
  auto resubmit = [&](const std::string& name, const std::string& text) {
    const std::string file = folder_ + "/" + name;
    write_file(file, text);
    const CommandResult again = cli({"submit", "--file", file});
    EXPECT_EQ(again.exit_code, 0) << again.err;
    EXPECT_NE(again.err.find("24 jobs (24 already computed or queued by other sweeps)"),
              std::string::npos)
        << again.err;
    return again.out.substr(0, again.out.find('\n'));
  };
  const std::string second_id = resubmit("round-trip.yaml", first.out);
  ASSERT_NE(second_id, first_id);
  const CommandResult second = cli({"status", second_id, "--format", "yaml"});
  ASSERT_EQ(second.exit_code, 0) << second.err;
  auto body = [](const std::string& text) { return text.substr(text.find("\nmu:")); };
  EXPECT_EQ(body(second.out), body(first.out));

  // The same file as JSON.
  const CommandResult as_json = cli({"status", first_id, "--sweep-file", "--format", "json"});
  ASSERT_EQ(as_json.exit_code, 0) << as_json.err;
  const json object = json::parse(as_json.out);
  EXPECT_EQ(object["mu"], json::parse("[0.1, 1]"));
  EXPECT_EQ(object["early-stop"], true);
  EXPECT_EQ(object["N"], 64);
  resubmit("round-trip.json", as_json.out);

  const CommandResult all = cli({"status", "--format", "yaml"});
  EXPECT_EQ(all.exit_code, 2) << all.err;
  EXPECT_NE(all.err.find("--format yaml and --sweep-file write one sweep's file: name the sweep"),
            std::string::npos)
      << all.err;
}

// `watch` in a log (stderr not a terminal): while nothing changes it writes no line after the
// first, it says once that no worker leases the queued jobs, and once a worker comes the
// progress lines and the end follow.
TEST_F(CliConnection, WatchInALogWritesLinesOnChangeAndSaysWhenNoWorkerLeases) {
  start_server();
  const CommandResult submitted = cli({"submit", "--mu", "0.1,1", "--gamma0", "0.01", "--N", "64",
                                       "--omega", "0.1", "--cycles", "2"});
  ASSERT_EQ(submitted.exit_code, 0) << submitted.err;
  const std::string sweep = submitted.out.substr(0, submitted.out.find('\n'));
  Process watch({GRANRHEO_CLI_BINARY, "watch", sweep, "--idle-warning-seconds", "2", "--server",
                 server_address(), "--token-file", client_token_file_},
                folder_ + "/watch.log");
  const std::string idle = "no worker has leased a job of sweep " + sweep + " for 2s (2 queued)";
  ASSERT_TRUE(wait_until([&] { return watch.output().find(idle) != std::string::npos; },
                         std::chrono::seconds(30)))
      << watch.output();
  // Twelve seconds unchanged: the log-mode bar (a line every 5 s at most) would have written
  // two lines or more had it repeated itself.
  std::this_thread::sleep_for(std::chrono::seconds(12));
  const auto progress_lines = [&] {
    const std::string log = watch.output();
    int count = 0;
    for (size_t at = log.find("sweep "); at != std::string::npos; at = log.find("sweep ", at + 1)) {
      count += log.compare(at, 11, "sweep   0.0") == 0 ? 1 : 0;
    }
    return count;
  };
  EXPECT_LE(progress_lines(), 1) << watch.output();
  start_worker("w1");
  EXPECT_EQ(watch.wait(std::chrono::seconds(120)), 0) << watch.output();
  const std::string log = watch.output();
  EXPECT_EQ(log.find(idle), log.rfind(idle)) << "said more than once:\n" << log;
  EXPECT_NE(log.find("2 done, 0 failed, 0 cancelled of 2 jobs"), std::string::npos) << log;
}

// --version of the three programs: exit 0 and one line "<program> <version>", the same version.
TEST(Programs, VersionIsTheSameOnAllThree) {
  const CommandResult cli = granrheo({"--version"});
  ASSERT_EQ(cli.exit_code, 0) << cli.err;
  ASSERT_EQ(cli.out.rfind("granrheo ", 0), 0u) << cli.out;
  const std::string version = cli.out.substr(std::string("granrheo ").size());
  EXPECT_TRUE(version.size() > 1 && std::isdigit(static_cast<unsigned char>(version[0])) &&
              version.back() == '\n')
      << cli.out;
  for (const auto& [program, binary] :
       {std::pair<std::string, std::string>{"granrheo-server", GRANRHEO_SERVER_BINARY},
        {"granrheo-worker", GRANRHEO_WORKER_BINARY}}) {
    const CommandResult result = run_command({binary, "--version"});
    EXPECT_EQ(result.exit_code, 0) << program << ": " << result.err;
    EXPECT_EQ(result.out, program + " " + version);
  }
}

// The worker logs on stderr (stdout stays empty), starting with its version and server.
TEST(Programs, TheWorkerLogsOnStderr) {
  const std::string address = "127.0.0.1:" + std::to_string(free_loopback_port());
  // No server there: the worker logs its failed leases until it is killed after 3 s.
  const CommandResult result = run_command(
      {GRANRHEO_WORKER_BINARY, "--server", address, "--worker-id", "w1"},
      {{"GRANRHEO_WORKER_TOKEN", "worker-token-e2e-0123456789"}}, "", std::chrono::seconds(3));
  EXPECT_EQ(result.out, "");
  const std::string version = granrheo({"--version"}).out.substr(std::string("granrheo ").size());
  EXPECT_NE(result.err.find("granrheo-worker " + version.substr(0, version.size() - 1) +
                            " leasing from " + address),
            std::string::npos)
      << result.err;
  EXPECT_NE(result.err.find("lease failed"), std::string::npos) << result.err;
}

}  // namespace
}  // namespace granrheo::e2e
