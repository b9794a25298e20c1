// SPEC.md "Preparation": the packing has the requested phi and box, the bidisperse mix,
// T_K below the threshold; it is deterministic in the seed; a budget too small fails with
// kPreparationFailed naming the budget and the T_K reached.
#include "engine/src/preparation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numbers>
#include <string>

#include "granrheo/contract/params.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"

namespace granrheo::engine {
namespace {

contract::Params small_job() {
  contract::Params params;
  params.n_particles = 64;
  params.mu = 0.5;
  return params;
}

bool same_bits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0;
}

TEST(Preparation, ReachesPhiAtRest) {
  const contract::Params params = small_job();
  const Packing packing = prepare_packing(params);
  ASSERT_EQ(packing.size(), 64);
  double area = 0.0;
  double temperature = 0.0;
  int large = 0;
  for (int i = 0; i < packing.size(); ++i) {
    const double d = packing.diameter[i];
    area += std::numbers::pi * d * d / 4.0;
    const double m = d * d;
    temperature += m * (packing.vx[i] * packing.vx[i] + packing.vy[i] * packing.vy[i]);
    large += d == 1.0 ? 1 : 0;
    EXPECT_TRUE(d == 1.0 || d == 1.0 / 1.4);
    EXPECT_GE(packing.x[i], 0.0);
    EXPECT_LT(packing.x[i], packing.box_length);
    EXPECT_GE(packing.y[i], 0.0);
    EXPECT_LT(packing.y[i], packing.box_length);
  }
  EXPECT_EQ(large, 32);
  EXPECT_NEAR(area / (packing.box_length * packing.box_length), params.phi, 1e-12);
  EXPECT_LT(temperature / packing.size(), params.preparation.relax_temperature);
}

TEST(Preparation, BoxOfThePapersSystem) {
  // SPEC.md: N = 1000 at phi = 0.870 gives L = 26.1089 d0 (the engine's own helpers, checked
  // without preparing).
  const std::vector<double> diameters = detail::bidisperse_diameters(1000);
  ASSERT_EQ(diameters.size(), 1000u);
  EXPECT_EQ(std::count(diameters.begin(), diameters.end(), 1.0), 500);
  EXPECT_NEAR(detail::box_length_for(diameters, 0.870), 26.1089, 1e-4);
}

TEST(Preparation, DeterministicInTheSeed) {
  contract::Params params = small_job();
  const Packing a = prepare_packing(params);
  const Packing b = prepare_packing(params);
  EXPECT_TRUE(a.box_length == b.box_length && same_bits(a.x, b.x) && same_bits(a.y, b.y) &&
              same_bits(a.vx, b.vx) && same_bits(a.vy, b.vy) && same_bits(a.spin, b.spin) &&
              same_bits(a.diameter, b.diameter));
  params.seed = 2;
  const Packing c = prepare_packing(params);
  EXPECT_FALSE(same_bits(a.x, c.x));
}

TEST(Preparation, TooSmallABudgetFailsWithANamedReason) {
  contract::Params params = small_job();
  // The slow compression leaves the packing near rest; ask for far less than that.
  params.preparation.relax_temperature = 1e-20;
  params.preparation.relax_max_steps = 10;
  try {
    prepare_packing(params);
    FAIL() << "expected kPreparationFailed";
  } catch (const EngineError& error) {
    EXPECT_EQ(error.code(), ErrorCode::kPreparationFailed);
    const std::string message = error.what();
    EXPECT_NE(message.find("preparation.relax_max_steps = 10"), std::string::npos) << message;
    EXPECT_NE(message.find("reached T_K ="), std::string::npos) << message;
  }
}

TEST(Preparation, InvalidParamsAndTinyBoxesAreRefused) {
  contract::Params params = small_job();
  params.phi = 0.97;
  try {
    prepare_packing(params);
    FAIL();
  } catch (const EngineError& error) {
    EXPECT_EQ(error.code(), ErrorCode::kInvalidParams);
    EXPECT_NE(std::string(error.what()).find("phi: must be in (0, 0.95)"), std::string::npos);
  }
  params = small_job();
  params.n_particles = 3;
  try {
    prepare_packing(params);
    FAIL();
  } catch (const EngineError& error) {
    EXPECT_EQ(error.code(), ErrorCode::kInvalidParams);
    EXPECT_NE(std::string(error.what()).find("n_particles: must be >= "), std::string::npos)
        << error.what();
  }
}

}  // namespace
}  // namespace granrheo::engine
