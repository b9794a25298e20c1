// `granrheo run` as a subprocess: bad input exits 2 naming the flag, a blow-up exits 5 naming
// the reason, --format json has the keys client/run_report.h lists, a packing written with
// --write-packing and read back with --packing gives bit-identical results, and --trajectory
// writes extended XYZ frames, saying so when it holds fewer inside the cycles than
// --frames-per-cycle asks.
// `granrheo linear-response` shares --packing and the preparation with it: the
// same packing prepared or read back gives the same G'_0, a packing read back is relaxed (or,
// with --no-relax, refused naming the reason), --format json has the documented keys, and
// --displacements writes one extended XYZ frame.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

struct Outcome {
  int exit_code = -1;
  std::string out, err;
};

std::string read_file(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

class RunCommand : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::path(::testing::TempDir()) / (std::string("granrheo_run_") + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Runs `granrheo run ARGS...`; arguments must not need shell quoting.
  Outcome run(const std::vector<std::string>& args) { return invoke("run", args); }

  // Runs `granrheo SUBCOMMAND ARGS...`.
  Outcome invoke(const std::string& subcommand, const std::vector<std::string>& args) {
    std::string command = std::string(GRANRHEO_CLI) + " " + subcommand;
    for (const std::string& arg : args) command += " " + arg;
    command += " >" + (dir_ / "stdout").string() + " 2>" + (dir_ / "stderr").string();
    const int status = std::system(command.c_str());
    Outcome outcome;
    outcome.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    outcome.out = read_file(dir_ / "stdout");
    outcome.err = read_file(dir_ / "stderr");
    return outcome;
  }

  fs::path path(const std::string& name) const { return dir_ / name; }

  // A small, fast job: 64 disks, T = 2 pi / 0.1 = 62.8 t0, so 1257 steps a cycle.
  static std::vector<std::string> small_job(std::vector<std::string> extra) {
    std::vector<std::string> args = {"--N",     "64",  "--mu",     "0.5", "--gamma0", "0.01",
                                     "--omega", "0.1", "--cycles", "2",   "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  }

 private:
  fs::path dir_;
};

TEST_F(RunCommand, BadValuesExitTwoNamingTheFlag) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--gamma0", "0"}, "--gamma0"},
      {{"--gamma0", "1.5"}, "--gamma0"},
      {{"--mu", "-1"}, "--mu"},
      {{"--dt", "1"}, "--dt"},
      {{"--dt", "0"}, "--dt"},
      {{"--phi", "0.96"}, "--phi"},
      {{"--phi", "0"}, "--phi"},
      {{"--omega", "0"}, "--omega"},
      {{"--N", "1"}, "--N"},
      {{"--cycles", "0"}, "--cycles"},
      {{"--prep-phi-step", "0"}, "--prep-phi-step"},
      {{"--contact", "glue"}, "--contact"},
      {{"--format", "xml"}, "--format"},
      {{"--mu", "abc"}, "--mu"},
      {{"--packing", "/nonexistent/file"}, "--packing"},
  };
  for (const auto& [args, flag] : cases) {
    const Outcome outcome = run(args);
    EXPECT_EQ(outcome.exit_code, 2) << args[0] << " " << args[1] << "\n" << outcome.err;
    EXPECT_NE(outcome.err.find(flag), std::string::npos)
        << args[0] << " " << args[1] << ": stderr does not name " << flag << ":\n"
        << outcome.err;
    EXPECT_EQ(outcome.out, "") << args[0] << " " << args[1];
  }
}

TEST_F(RunCommand, EveryBadFieldIsReportedAtOnce) {
  const Outcome outcome = run({"--gamma0", "0", "--mu", "-1", "--dt", "1"});
  EXPECT_EQ(outcome.exit_code, 2);
  for (const char* flag : {"--gamma0: ", "--mu: ", "--dt: "}) {
    EXPECT_NE(outcome.err.find(flag), std::string::npos) << flag << " missing in\n" << outcome.err;
  }
}

TEST_F(RunCommand, MalformedPackingExitsTwoNamingTheLine) {
  std::ofstream(path("bad.data")) << "title\n2 atoms\n0 4 xlo xhi\n0 5 ylo yhi\n\nAtoms # sphere\n";
  const Outcome outcome = run({"--packing", path("bad.data").string()});
  EXPECT_EQ(outcome.exit_code, 2) << outcome.err;
  EXPECT_NE(outcome.err.find("--packing"), std::string::npos) << outcome.err;
  EXPECT_NE(outcome.err.find("line 6"), std::string::npos) << outcome.err;
  EXPECT_NE(outcome.err.find("square"), std::string::npos) << outcome.err;
}

TEST_F(RunCommand, ADtTooLargeForTheSpringsIsRefusedNamingTheBound) {
  // kn = 1e6: a collision of two small disks lasts ~ 1.6e-3 t0; dt must be <= 1.5e-4.
  const Outcome outcome = run(small_job({"--kn", "1e6", "--dt", "0.05"}));
  EXPECT_EQ(outcome.exit_code, 2) << outcome.err;
  EXPECT_NE(outcome.err.find("--dt: must be in [1e-05, 0.000151523] for kn = 1e+06"),
            std::string::npos)
      << outcome.err;
}

TEST_F(RunCommand, BlowUpExitsFiveNamingTheReason) {
  // The dt limit assumes SPEC.md's disks (limits.h); a packing of disks 0.05 d0 across has
  // m = 2.5e-3, and its normal dashpots damp at eta_n / m_eff = 800 / t0, so dt = 0.05 sits
  // 20 times past the damping's stability: the run must diverge and say so.
  std::ofstream file(path("tiny.data"));
  file << "LAMMPS data file\n\n16 atoms\n1 atom types\n\n0 4 xlo xhi\n0 4 ylo yhi\n"
          "-0.5 0.5 zlo zhi\n\nAtoms # sphere\n\n";
  for (int k = 0; k < 16; ++k) {
    // Eight pairs, each overlapping by 0.04 of its 0.05 contact distance.
    const double x = 0.25 + 0.5 * (k / 2) + (k % 2) * 0.01;
    file << k + 1 << " 1 0.05 1 " << x << " 2 0\n";
  }
  file.close();
  const Outcome outcome = run({"--packing", path("tiny.data").string(), "--mu", "0.5", "--gamma0",
                               "0.01", "--omega", "0.1", "--cycles", "1"});
  EXPECT_EQ(outcome.exit_code, 5) << outcome.err;
  EXPECT_NE(outcome.err.find("diverged"), std::string::npos) << outcome.err;
  EXPECT_NE(outcome.err.find("blew up"), std::string::npos) << outcome.err;
}

TEST_F(RunCommand, JsonHasTheKeysOfIssueTwo) {
  const Outcome outcome = run(small_job({"--format", "json"}));
  ASSERT_EQ(outcome.exit_code, 0) << outcome.err;
  const nlohmann::json result = nlohmann::json::parse(outcome.out);
  for (const char* key : {"params", "cycles", "storage_modulus", "loss_modulus", "loop_area",
                          "diffusion", "reversible", "steps", "wall_seconds", "steps_per_second"}) {
    EXPECT_TRUE(result.contains(key)) << key;
  }
  EXPECT_EQ(result["params"]["n_particles"], 64);
  // The build that computed it: the version `granrheo --version` prints.
  const std::string version = invoke("--version", {}).out;
  EXPECT_EQ("granrheo " + result.value("build_version", std::string("(none)")) + "\n", version);
  // Two cycles give no D: the phase is a value, "unknown", and not reversible or irreversible.
  EXPECT_EQ(result["phase"], "unknown");
  EXPECT_EQ(result["reversible"], false);
  EXPECT_EQ(result["params"]["mu"], 0.5);
  EXPECT_EQ(result["params"]["contact_law"], "paper");
  ASSERT_EQ(result["cycles"].size(), 2u);
  for (const char* key : {"cycle", "storage_modulus", "loss_modulus", "loop_area", "dr", "msd",
                          "work", "dissipation", "contacts", "sliding_fraction", "wall_seconds"}) {
    EXPECT_TRUE(result["cycles"][0].contains(key)) << "cycles[0]." << key;
  }
  EXPECT_EQ(result["cycles"][1]["cycle"], 2);
  // The top level repeats the last cycle's moduli; a solid packing has G' > 0.
  EXPECT_EQ(result["storage_modulus"], result["cycles"][1]["storage_modulus"]);
  EXPECT_GT(result["storage_modulus"].get<double>(), 0.0);
  EXPECT_EQ(result["steps"], 2 * 1257);
}

TEST_F(RunCommand, PackingRoundTripGivesIdenticalResults) {
  const std::string packing = path("prepared.data").string();
  const Outcome prepared = run(small_job({"--format", "json", "--write-packing", packing}));
  ASSERT_EQ(prepared.exit_code, 0) << prepared.err;
  const Outcome reread = run(small_job({"--format", "json", "--packing", packing}));
  ASSERT_EQ(reread.exit_code, 0) << reread.err;
  nlohmann::json a = nlohmann::json::parse(prepared.out);
  nlohmann::json b = nlohmann::json::parse(reread.out);
  // Everything but the timings must agree bit for bit.
  for (nlohmann::json* result : {&a, &b}) {
    for (const char* key : {"wall_seconds", "steps_per_second", "particle_steps_per_second"}) {
      result->erase(key);
    }
    for (auto& cycle : (*result)["cycles"]) cycle.erase("wall_seconds");
    // --packing sets phi from the file's disks and box, which may differ from the requested
    // phi in the last digits.
    (*result)["params"].erase("phi");
  }
  EXPECT_EQ(a, b) << "with --write-packing:\n" << a.dump(1) << "\nwith --packing:\n" << b.dump(1);
}

TEST_F(RunCommand, PackingFixesTheParticleCount) {
  const std::string packing = path("prepared.data").string();
  ASSERT_EQ(run(small_job({"--write-packing", packing})).exit_code, 0);
  const Outcome outcome = run({"--N", "100", "--packing", packing});
  EXPECT_EQ(outcome.exit_code, 2);
  EXPECT_NE(outcome.err.find("--N 100 does not match the 64 particles"), std::string::npos)
      << outcome.err;
}

TEST_F(RunCommand, CsvHasOneRowPerCycle) {
  const Outcome outcome = run(small_job({"--format", "csv"}));
  ASSERT_EQ(outcome.exit_code, 0) << outcome.err;
  std::istringstream lines(outcome.out);
  std::string header, row;
  std::getline(lines, header);
  EXPECT_EQ(header.rfind("cycle,storage_modulus,loss_modulus,loop_area,", 0), 0u) << header;
  int rows = 0;
  while (std::getline(lines, row)) ++rows;
  EXPECT_EQ(rows, 2);
}

TEST_F(RunCommand, TableEndsWithTheSummary) {
  const Outcome outcome = run(small_job({}));
  ASSERT_EQ(outcome.exit_code, 0) << outcome.err;
  for (const char* text :
       {"cycle", "G''", "G' (last cycle)", "A/(gamma0 d0)^2", "phase", "particle-steps/s"}) {
    EXPECT_NE(outcome.out.find(text), std::string::npos) << text << " missing in\n" << outcome.out;
  }
}

TEST_F(RunCommand, TrajectoryIsExtendedXyz) {
  const std::string trajectory = path("frames.xyz").string();
  const Outcome outcome = run(small_job({"--trajectory", trajectory, "--frames-per-cycle", "4"}));
  ASSERT_EQ(outcome.exit_code, 0) << outcome.err;
  std::ifstream in(trajectory);
  std::string line;
  int frames = 0, stroboscopic = 0;
  while (std::getline(in, line)) {
    ASSERT_EQ(line, "64") << "frame " << frames << " does not start with the particle count";
    std::getline(in, line);
    EXPECT_NE(line.find("Properties=species:S:1:pos:R:3:radius:R:1:"), std::string::npos);
    EXPECT_EQ(line.rfind("Lattice=\"", 0), 0u) << line;
    const double time = std::stod(line.substr(line.find(" Time=") + 6));
    const double strain = std::stod(line.substr(line.find(" Strain=") + 8));
    if (strain == 0.0) {
      ++stroboscopic;
    } else {
      // A frame inside a cycle carries the strain of its own time.
      EXPECT_NEAR(strain, 0.01 * std::sin(0.1 * time), 1e-15) << line;
    }
    for (int i = 0; i < 64; ++i) {
      ASSERT_TRUE(std::getline(in, line));
      EXPECT_TRUE(line[0] == 'L' || line[0] == 'S') << line;
    }
    ++frames;
  }
  // t = 0 and the two cycle ends; frames inside the cycles land on the engine's progress
  // reports, so there are at most three per cycle (the fourth is the cycle end).
  EXPECT_EQ(stroboscopic, 3);
  EXPECT_GT(frames, stroboscopic) << "no frame inside a cycle";
  EXPECT_LE(frames, 9);
}

// Frames of a --trajectory file: its particle-count lines (64 disks a frame).
int count_frames(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  int frames = 0;
  while (std::getline(in, line)) frames += line == "64" ? 1 : 0;
  return frames;
}

TEST_F(RunCommand, FramesPerCycleIsHonoured) {
  // --trajectory writes t = 0, then per cycle the frames inside it and its end: 1 + C x F frames
  // for --frames-per-cycle F over C cycles, at omega 0.01 (12566 steps a cycle) as at 0.1 (1257).
  for (const char* omega : {"0.01", "0.1"}) {
    for (int per_cycle : {2, 4, 10, 16}) {
      SCOPED_TRACE(testing::Message() << "omega " << omega << ", " << per_cycle << " per cycle");
      const std::string file = path("frames.xyz").string();
      const Outcome outcome =
          run({"--N", "64", "--mu", "0.5", "--gamma0", "0.01", "--omega", omega, "--cycles", "2",
               "--quiet", "--trajectory", file, "--frames-per-cycle", std::to_string(per_cycle)});
      ASSERT_EQ(outcome.exit_code, 0) << outcome.err;
      EXPECT_EQ(count_frames(file), 1 + 2 * per_cycle);
      EXPECT_EQ(outcome.err.find("warning"), std::string::npos) << outcome.err;
    }
  }
}

TEST_F(RunCommand, LinearResponseOfPreparedAndReadBackPackingAgree) {
  const std::vector<std::string> job = {"--N", "64", "--mu", "0.5", "--seed", "3", "--quiet"};
  std::vector<std::string> write =
      small_job({"--seed", "3", "--write-packing", path("p.data").string()});
  ASSERT_EQ(run(write).exit_code, 0);
  std::vector<std::string> prepared = job;
  prepared.insert(prepared.end(),
                  {"--format", "json", "--displacements", path("field.xyz").string()});
  const Outcome from_preparation = invoke("linear-response", prepared);
  ASSERT_EQ(from_preparation.exit_code, 0) << from_preparation.err;
  const Outcome from_file = invoke("linear-response", {"--packing", path("p.data").string(), "--mu",
                                                       "0.5", "--quiet", "--format", "json"});
  ASSERT_EQ(from_file.exit_code, 0) << from_file.err;
  const auto a = nlohmann::json::parse(from_preparation.out);
  const auto b = nlohmann::json::parse(from_file.out);
  for (const char* key : {"storage_modulus", "affine_modulus", "nonaffine_correction", "pressure",
                          "contacts", "sliding_contacts", "rattlers", "degrees_of_freedom",
                          "symmetric", "solver_residual", "wall_seconds", "relaxation"}) {
    EXPECT_TRUE(a.contains(key)) << key;
  }
  EXPECT_EQ(a["storage_modulus"].get<double>(), b["storage_modulus"].get<double>());
  EXPECT_GT(a["storage_modulus"].get<double>(), 0.0);
  EXPECT_TRUE(a["relaxation"]["ran"].get<bool>());
  EXPECT_LT(a["relaxation"]["residual_after"].get<double>(), 1e-10);
  EXPECT_GT(a["relaxation"]["residual_before"].get<double>(), 1e-6);
  // The displacement field: one extended XYZ frame, a row per disk.
  std::istringstream field(read_file(path("field.xyz")));
  std::string line;
  int lines = 0;
  while (std::getline(field, line)) ++lines;
  EXPECT_EQ(lines, 64 + 2);

  const Outcome refused = invoke("linear-response", {"--packing", path("p.data").string(), "--mu",
                                                     "0.5", "--quiet", "--no-relax"});
  EXPECT_EQ(refused.exit_code, 2);
  EXPECT_NE(refused.err.find("not at mechanical equilibrium"), std::string::npos) << refused.err;
  const Outcome wrong_n =
      invoke("linear-response", {"--packing", path("p.data").string(), "--N", "65", "--quiet"});
  EXPECT_EQ(wrong_n.exit_code, 2);
  EXPECT_NE(wrong_n.err.find("--N"), std::string::npos) << wrong_n.err;
}

}  // namespace
