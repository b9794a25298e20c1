// Grids of --mu, --gamma0, --omega and --phi (client/service_sweep.h): lists, log-spaced
// ranges, refusals, and how one or several omega/phi values reach the sweep.
#include <gtest/gtest.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "client/commands.h"
#include "client/service_sweep.h"

namespace granrheo::client {
namespace {

TEST(Grid, ListsAndLogRangesMix) {
  EXPECT_EQ(parse_grid("mu", "0.1, 0.5,1"), (std::vector<double>{0.1, 0.5, 1.0}));
  EXPECT_EQ(parse_grid("gamma0", "1e-4:1e-1:4"), (std::vector<double>{1e-4, 1e-3, 1e-2, 1e-1}));
  EXPECT_EQ(parse_grid("mu", "0,0.01:1:3"), (std::vector<double>{0.0, 0.01, 0.1, 1.0}));
  // Inner points rounded to 12 significant digits; the ends exactly as given.
  const std::vector<double> grid = parse_grid("gamma0", "0.001:0.04:5");
  ASSERT_EQ(grid.size(), 5u);
  EXPECT_EQ(grid.front(), 0.001);
  EXPECT_EQ(grid.back(), 0.04);
  EXPECT_NEAR(grid[2], std::sqrt(0.001 * 0.04), 1e-12 * grid[2]);
}

TEST(Grid, BadGridsAreUsageErrorsNamingTheField) {
  for (const char* text : {"", "0.1,,1", "abc", "nan", "inf", "0:1:3", "1e-3:1e-1:1",
                           "1e-3:1e-1:2.5", "1e-3:1e-1", "1:2:3:4", "-1:1:3", "1e-3:1e-1:5000"}) {
    try {
      parse_grid("gamma0", text);
      ADD_FAILURE() << "accepted \"" << text << "\"";
    } catch (const CommandError& error) {
      EXPECT_EQ(error.exit_code(), kExitUsage);
      EXPECT_EQ(std::string(error.what()).rfind("gamma0: ", 0), 0u) << error.what();
    }
  }
}

// The spec `submit` would send for these arguments.
v1::SweepSpec spec_of(std::vector<std::string> arguments) {
  CLI::App app("test");
  SweepFlags flags;
  flags.add_to(&app);
  arguments.insert(arguments.begin(), {"--mu", "0.5", "--gamma0", "0.01"});
  std::reverse(arguments.begin(), arguments.end());
  app.parse(arguments);
  return flags.to_spec();
}

TEST(SweepAxes, OneOmegaOrPhiIsTheProtocolsFieldAsBefore) {
  const v1::SweepSpec spec = spec_of({"--omega", "1e-2", "--phi", "0.85"});
  EXPECT_EQ(spec.omega_size(), 0);
  EXPECT_EQ(spec.phi_size(), 0);
  EXPECT_EQ(spec.protocol().omega(), 1e-2);
  EXPECT_EQ(spec.protocol().phi(), 0.85);
  const v1::SweepSpec defaults = spec_of({});
  EXPECT_EQ(defaults.omega_size(), 0);
  EXPECT_EQ(defaults.protocol().omega(), 1e-4) << "the engine's default, as `run` has it";
}

TEST(SweepAxes, SeveralValuesAreTheSpecsListsWithTheProtocolFieldUnset) {
  const v1::SweepSpec spec = spec_of({"--omega", "1e-3:1e-1:3", "--phi", "0.85,0.87"});
  EXPECT_EQ(std::vector<double>(spec.omega().begin(), spec.omega().end()),
            (std::vector<double>{1e-3, 1e-2, 1e-1}));
  EXPECT_EQ(std::vector<double>(spec.phi().begin(), spec.phi().end()),
            (std::vector<double>{0.85, 0.87}));
  EXPECT_FALSE(spec.protocol().has_omega());
  EXPECT_FALSE(spec.protocol().has_phi());
}

TEST(SweepAxes, AValueOutsideTheEnginesRangeIsAUsageErrorNamingTheFlag) {
  for (const auto& [arguments, start] :
       std::vector<std::pair<std::vector<std::string>, std::string>>{
           {{"--omega", "1e-2,2"}, "--omega: must be in (0, 1], got 2"},
           {{"--phi", "0.87,0.96"}, "--phi: must be in (0, 0.95), got 0.96"},
           {{"--omega", "abc"}, "omega: \"abc\" is not a finite number"}}) {
    try {
      spec_of(arguments);
      ADD_FAILURE() << "accepted " << arguments[1];
    } catch (const CommandError& error) {
      EXPECT_EQ(error.exit_code(), kExitUsage);
      EXPECT_EQ(std::string(error.what()).rfind(start, 0), 0u) << error.what();
    }
  }
}

}  // namespace
}  // namespace granrheo::client
