// granrheo against LAMMPS (Debian's `lmp`) on the same packing, cycle by cycle: with the
// LAMMPS-equivalent contact law and Newton's equations (`--contact lammps --equations newton`),
// the equations `fix deform ... remap v` integrates, G' and G'' must agree with LAMMPS in every
// cycle; under SLLOD they need not (docs/accuracy.md: SLLOD lacks Newton's -gddot(t) y). Both
// codes start with the SLLOD profile (bench/engine/shear.lmp -var sllod_start 1), so start-up
// memory is not part of the difference.
//
// Measured on this packing (N = 256, mu = 0.5, seed 1, gamma0 = 0.01, omega = 1e-2, dt 0.05,
// 4 cycles): Newton differs from LAMMPS by at most 0.008% in G' and 0.13% in G'' (the two codes
// sum in different orders, and the round-off grows); SLLOD by 0.39-0.64% in G' and 4-8% in G''.
// The bounds below sit between the two.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "tests/e2e/harness.h"

namespace granrheo::e2e {
namespace {

constexpr double kGamma0 = 0.01;
constexpr double kOmega = 1e-2;
constexpr int kCycles = 4;
constexpr int kStepsPerCycle = 12567;  // ceil(2 pi / omega / 0.05): granrheo's dt_eff
constexpr double kStorageTolerance = 5e-4;
constexpr double kLossTolerance = 1e-2;

struct Moduli {
  double storage, loss;
};

// The path of `lmp` on PATH, or "" (run_command wants a path).
std::string lammps_binary() {
  const CommandResult found = run_command({"/bin/sh", "-c", "command -v lmp"});
  if (found.exit_code != 0) return "";
  std::string path = found.out;
  while (!path.empty() && (path.back() == '\n' || path.back() == ' ')) path.pop_back();
  return path;
}

std::vector<Moduli> granrheo_cycles(const std::string& packing, const std::string& equations) {
  const CommandResult run =
      run_command({GRANRHEO_CLI_BINARY, "run", "--packing", packing, "--mu", "0.5", "--gamma0",
                   "0.01", "--omega", "1e-2", "--cycles", std::to_string(kCycles), "--contact",
                   "lammps", "--equations", equations, "--format", "json", "--quiet"});
  EXPECT_EQ(run.exit_code, 0) << run.err;
  std::vector<Moduli> out;
  const nlohmann::json result = nlohmann::json::parse(run.out);
  EXPECT_EQ(result["params"]["equations"], equations);
  for (const auto& cycle : result["cycles"]) {
    out.push_back({cycle["storage_modulus"].get<double>(), cycle["loss_modulus"].get<double>()});
  }
  return out;
}

TEST(LammpsCrossCheck, NewtonsEquationsFollowLammpsEveryCycle) {
  const std::string lmp = lammps_binary();
  if (lmp.empty()) GTEST_SKIP() << "no lmp on PATH (Debian package lammps)";
  char pattern[] = "/tmp/granrheo-lammps-XXXXXX";
  ASSERT_NE(mkdtemp(pattern), nullptr);
  const std::string folder = pattern;
  const std::string packing = folder + "/packing.data";
  const CommandResult prepared =
      run_command({GRANRHEO_CLI_BINARY, "run", "--N", "256", "--mu", "0.5", "--gamma0", "0.01",
                   "--omega", "0.1", "--cycles", "1", "--seed", "1", "--write-packing", packing,
                   "--format", "json", "--quiet"});
  ASSERT_EQ(prepared.exit_code, 0) << prepared.err;

  const std::string table = folder + "/cycles.txt";
  const CommandResult lammps = run_command({lmp,
                                            "-in",
                                            GRANRHEO_SHEAR_LMP,
                                            "-log",
                                            "none",
                                            "-var",
                                            "data",
                                            packing,
                                            "-var",
                                            "mu",
                                            "0.5",
                                            "-var",
                                            "gamma0",
                                            "0.01",
                                            "-var",
                                            "omega",
                                            "1e-2",
                                            "-var",
                                            "steps_per_cycle",
                                            std::to_string(kStepsPerCycle),
                                            "-var",
                                            "cycles",
                                            std::to_string(kCycles),
                                            "-var",
                                            "stress",
                                            "1",
                                            "-var",
                                            "out",
                                            table,
                                            "-var",
                                            "sllod_start",
                                            "1"},
                                           {{"OMP_NUM_THREADS", "1"}}, folder);
  ASSERT_EQ(lammps.exit_code, 0) << lammps.out << lammps.err;
  std::vector<Moduli> theirs;
  std::ifstream lines(table);
  for (std::string line; std::getline(lines, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream columns(line);
    double step = 0, sigma_sin = 0, sigma_cos = 0;
    columns >> step >> sigma_sin >> sigma_cos;
    theirs.push_back({2.0 * sigma_sin / kGamma0, 2.0 * sigma_cos / kGamma0});
  }
  ASSERT_EQ(theirs.size(), static_cast<size_t>(kCycles));

  const std::vector<Moduli> newton = granrheo_cycles(packing, "newton");
  const std::vector<Moduli> sllod = granrheo_cycles(packing, "sllod");
  ASSERT_EQ(newton.size(), theirs.size());
  ASSERT_EQ(sllod.size(), theirs.size());
  double sllod_worst = 0.0;
  for (int c = 0; c < kCycles; ++c) {
    SCOPED_TRACE("cycle " + std::to_string(c + 1));
    EXPECT_NEAR(newton[c].storage / theirs[c].storage, 1.0, kStorageTolerance);
    EXPECT_NEAR(newton[c].loss / theirs[c].loss, 1.0, kLossTolerance);
    sllod_worst = std::max(sllod_worst, std::fabs(sllod[c].storage / theirs[c].storage - 1.0));
  }
  // The check can tell the equations apart: SLLOD misses the storage bound somewhere.
  EXPECT_GT(sllod_worst, kStorageTolerance);
  std::filesystem::remove_all(folder);
}

}  // namespace
}  // namespace granrheo::e2e
