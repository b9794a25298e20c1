// Aggregation of a sweep's samples into its results table.
#include "server/results.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "tests/server/test_support.h"

namespace granrheo::server {
namespace {

SampleOutcome done(double mu, double gamma0, int sample, double storage, double loss = 0.0,
                   bool reversible = true) {
  SampleOutcome outcome{mu, gamma0, sample, v1::DONE, v1::JobSummary()};
  outcome.summary->set_storage_modulus(storage);
  outcome.summary->set_loss_modulus(loss);
  outcome.summary->set_loop_area(2 * storage);
  outcome.summary->set_reversible(reversible);
  return outcome;
}

TEST(Estimate, MeanAndStandardErrorOfTheMean) {
  const auto one = estimate({3.0});
  EXPECT_EQ(one.mean(), 3.0);
  EXPECT_FALSE(one.has_standard_error()) << "one value has no standard error, not 0";
  // 1, 2, 3, 4: mean 2.5, sample variance 5/3, standard error sqrt(5/3 / 4).
  const auto four = estimate({1, 2, 3, 4});
  EXPECT_DOUBLE_EQ(four.mean(), 2.5);
  EXPECT_DOUBLE_EQ(four.standard_error(), std::sqrt(5.0 / 3.0 / 4.0));
}

TEST(Results, OneRowPerGridPointInSpecOrder) {
  const auto spec = testing::small_sweep({1.0, 0.1}, {0.04, 1e-3}, 2);
  const auto rows = aggregate_results(
      spec, {done(0.1, 1e-3, 0, 1.0, 0.5), done(0.1, 1e-3, 1, 3.0, 0.7), done(1.0, 0.04, 0, 9.0)});
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows[0].mu(), 1.0);
  EXPECT_EQ(rows[0].gamma0(), 0.04);
  EXPECT_EQ(rows[0].samples(), 1);
  EXPECT_EQ(rows[1].samples(), 0);
  EXPECT_FALSE(rows[1].reversible()) << "no finished sample: no verdict";
  const auto& row = rows[3];
  EXPECT_EQ(row.mu(), 0.1);
  EXPECT_EQ(row.gamma0(), 1e-3);
  EXPECT_EQ(row.samples(), 2);
  EXPECT_DOUBLE_EQ(row.storage_modulus().mean(), 2.0);
  EXPECT_DOUBLE_EQ(row.storage_modulus().standard_error(), 1.0);
  EXPECT_DOUBLE_EQ(row.loss_modulus().mean(), 0.6);
  EXPECT_DOUBLE_EQ(row.loop_area().mean(), 4.0);
  EXPECT_FALSE(row.has_storage_ratio()) << "no gamma0 = 1e-4 in this sweep";
}

TEST(Results, StorageRatioIsPerSampleAgainstTheSameSamplesLinearModulus) {
  const auto spec = testing::small_sweep({0.5}, {1e-4, 1e-2}, 2);
  // Sample 0: G'_0 = 2, G' = 1 -> 0.5. Sample 1: G'_0 = 4, G' = 3 -> 0.75. The ratio of the
  // means (2/3) would be a different number.
  const auto rows = aggregate_results(spec, {done(0.5, 1e-4, 0, 2.0), done(0.5, 1e-4, 1, 4.0),
                                             done(0.5, 1e-2, 0, 1.0), done(0.5, 1e-2, 1, 3.0)});
  ASSERT_EQ(rows.size(), 2u);
  ASSERT_TRUE(rows[0].has_storage_ratio());
  EXPECT_DOUBLE_EQ(rows[0].storage_ratio().mean(), 1.0);
  EXPECT_DOUBLE_EQ(rows[0].storage_ratio().standard_error(), 0.0);
  ASSERT_TRUE(rows[1].has_storage_ratio());
  EXPECT_DOUBLE_EQ(rows[1].storage_ratio().mean(), 0.625);
  EXPECT_DOUBLE_EQ(rows[1].storage_ratio().standard_error(), 0.125);
}

TEST(Results, LinearResponseRatioIsPerSampleAgainstItsOwnPackingsExactModulus) {
  const auto spec = testing::small_sweep({0.5}, {1e-2}, 2);
  // Sample 0: G'_0 = 2 (stiffness matrix), G' = 1 -> 0.5; sample 1: G'_0 = 4, G' = 3 -> 0.75.
  SampleOutcome a = done(0.5, 1e-2, 0, 1.0), b = done(0.5, 1e-2, 1, 3.0);
  a.summary->mutable_linear_response()->set_storage_modulus(2.0);
  b.summary->mutable_linear_response()->set_storage_modulus(4.0);
  const auto rows = aggregate_results(spec, {a, b});
  ASSERT_EQ(rows.size(), 1u);
  ASSERT_TRUE(rows[0].has_linear_response_modulus());
  EXPECT_DOUBLE_EQ(rows[0].linear_response_modulus().mean(), 3.0);
  EXPECT_DOUBLE_EQ(rows[0].linear_response_modulus().standard_error(), 1.0);
  ASSERT_TRUE(rows[0].has_linear_response_ratio());
  EXPECT_DOUBLE_EQ(rows[0].linear_response_ratio().mean(), 0.625);
  EXPECT_DOUBLE_EQ(rows[0].linear_response_ratio().standard_error(), 0.125);
  EXPECT_FALSE(rows[0].has_storage_ratio()) << "no gamma0 = 1e-4 in this sweep";
  // Without the option no such column is filled.
  EXPECT_FALSE(aggregate_results(spec, {done(0.5, 1e-2, 0, 1.0)})[0].has_linear_response_ratio());
}

TEST(Results, BuildVersionsAreTheSamplesDistinctBuildsInSampleOrder) {
  const auto spec = testing::small_sweep({0.5}, {1e-2}, 5);
  // Listed out of sample order; sample 3 from before builds were reported, sample 4 failed.
  std::vector<SampleOutcome> outcomes{done(0.5, 1e-2, 2, 1.0),
                                      done(0.5, 1e-2, 0, 1.0),
                                      done(0.5, 1e-2, 1, 1.0),
                                      done(0.5, 1e-2, 3, 1.0),
                                      {0.5, 1e-2, 4, v1::FAILED, std::nullopt}};
  outcomes[0].summary->set_build_version("0.1.0+gaaaaaaa");
  outcomes[1].summary->set_build_version("0.1.0+gbbbbbbb");
  outcomes[2].summary->set_build_version("0.1.0+gaaaaaaa");
  const auto rows = aggregate_results(spec, outcomes);
  ASSERT_EQ(rows.size(), 1u);
  ASSERT_EQ(rows[0].build_versions_size(), 2) << rows[0].DebugString();
  EXPECT_EQ(rows[0].build_versions(0), "0.1.0+gbbbbbbb") << "sample 0's";
  EXPECT_EQ(rows[0].build_versions(1), "0.1.0+gaaaaaaa") << "samples 1 and 2's, once";
  EXPECT_EQ(aggregate_results(spec, {done(0.5, 1e-2, 0, 1.0)})[0].build_versions_size(), 0);
}

TEST(Results, RatioSkipsSamplesWhoseLinearJobIsNotDone) {
  const auto spec = testing::small_sweep({0.5}, {1e-4, 1e-2}, 2);
  SampleOutcome failed{0.5, 1e-4, 1, v1::FAILED, std::nullopt};
  const auto rows = aggregate_results(
      spec, {done(0.5, 1e-4, 0, 2.0), failed, done(0.5, 1e-2, 0, 1.0), done(0.5, 1e-2, 1, 3.0)});
  EXPECT_EQ(rows[0].failed_samples(), 1);
  EXPECT_EQ(rows[0].samples(), 1);
  EXPECT_EQ(rows[1].samples(), 2);
  EXPECT_DOUBLE_EQ(rows[1].storage_ratio().mean(), 0.5) << "sample 1 has no G'_0";
}

TEST(Results, PhasePerSampleFromDrAndDiffusionAndUnknownWithoutD) {
  // Three samples: dr/gamma0 and D both below SPEC.md's thresholds (reversible); D above
  // (irreversible); a large dr but no D, as after a few cycles of start-up (unknown). The
  // summaries' own `reversible` flags are ignored: the verdict comes from dr and D.
  const auto spec = testing::small_sweep({0.5}, {0.04, 0.1}, 3);
  auto a = done(0.5, 0.04, 0, 1.0, 0, false);
  auto b = done(0.5, 0.04, 1, 1.0, 0, true);
  auto c = done(0.5, 0.04, 2, 1.0, 0, true);
  a.summary->set_dr_over_gamma0(0.005);
  a.summary->set_diffusion(1e-6);
  b.summary->set_dr_over_gamma0(0.005);
  b.summary->set_diffusion(3e-5);
  c.summary->set_dr_over_gamma0(0.5);
  auto d = done(0.5, 0.1, 0, 1.0, 0, false);
  d.summary->set_dr_over_gamma0(0.001);
  d.summary->set_diffusion(1e-7);
  auto e = d;
  e.sample = 1;
  const auto rows = aggregate_results(spec, {a, b, c, d, e});
  EXPECT_EQ(rows[0].reversible_samples(), 1);
  EXPECT_EQ(rows[0].irreversible_samples(), 1);
  EXPECT_EQ(rows[0].unknown_samples(), 1);
  EXPECT_EQ(rows[0].phase(), "mixed");
  EXPECT_FALSE(rows[0].reversible());
  ASSERT_TRUE(rows[0].has_diffusion());
  EXPECT_DOUBLE_EQ(rows[0].diffusion().mean(), 1.55e-5);  // over the samples that have D
  EXPECT_EQ(rows[1].phase(), "reversible");
  EXPECT_TRUE(rows[1].reversible());
  EXPECT_EQ(rows[1].reversible_samples(), 2);
}

TEST(Results, PhaseOfARowWhereEverySampleAgrees) {
  const auto spec = testing::small_sweep({0.5}, {0.04, 0.1, 0.2}, 2);
  std::vector<SampleOutcome> outcomes;
  for (int sample = 0; sample < 2; ++sample) {
    auto unknown = done(0.5, 0.04, sample, 1.0);  // no D: a large dr settles nothing
    unknown.summary->set_dr_over_gamma0(0.3);
    auto irreversible = done(0.5, 0.1, sample, 1.0);
    irreversible.summary->set_dr_over_gamma0(0.3);
    irreversible.summary->set_diffusion(1e-3);
    outcomes.push_back(unknown);
    outcomes.push_back(irreversible);
  }
  const auto rows = aggregate_results(spec, outcomes);
  EXPECT_EQ(rows[0].phase(), "unknown");
  EXPECT_EQ(rows[0].unknown_samples(), 2);
  EXPECT_EQ(rows[1].phase(), "irreversible");
  EXPECT_EQ(rows[1].irreversible_samples(), 2);
  EXPECT_EQ(rows[2].phase(), "") << "no finished sample: no verdict";
  EXPECT_FALSE(rows[2].reversible());
}

}  // namespace
}  // namespace granrheo::server
