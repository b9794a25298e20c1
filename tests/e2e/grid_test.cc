// Grids of --mu and --gamma0 (client/service_sweep.h): lists, log-spaced ranges, refusals.
#include <gtest/gtest.h>

#include <cmath>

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

}  // namespace
}  // namespace granrheo::client
