// Every malformed sweep is refused with a message naming the field and the allowed range;
// canonical parameters make equal jobs hash equally.
#include "server/validation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>

#include "tests/server/malformed_sweeps.h"
#include "tests/server/test_support.h"

namespace granrheo::server {
namespace {

using testing::kInf;
using testing::kMalformed;
using testing::kNaN;
using testing::MalformedCase;
using testing::valid_request;

class MalformedSweep : public ::testing::TestWithParam<MalformedCase> {};

TEST_P(MalformedSweep, IsRefusedNamingTheField) {
  v1::SubmitRequest request = valid_request();
  GetParam().spoil(*request.mutable_spec());
  const auto errors = validate_submit(request);
  ASSERT_FALSE(errors.empty()) << GetParam().what << " was accepted";
  const std::string text = describe(errors);
  EXPECT_NE(text.find(GetParam().message), std::string::npos)
      << GetParam().what << ": got \"" << text << "\"";
}

INSTANTIATE_TEST_SUITE_P(Table, MalformedSweep, ::testing::ValuesIn(kMalformed));

TEST(Validation, AcceptsAValidSweep) {
  EXPECT_TRUE(validate_submit(valid_request()).empty())
      << describe(validate_submit(valid_request()));
}

TEST(Validation, AnEarlyStopThatIsOffIsNotChecked) {
  // `granrheo submit` without --early-stop sends the engine's default tolerances, whose
  // consecutive_cycles (3) exceeds a 2-cycle run: meaningless while the stop is off.
  v1::SubmitRequest request = valid_request();
  request.mutable_spec()->mutable_protocol()->set_cycles(2);
  request.mutable_spec()->mutable_protocol()->mutable_early_stop()->set_consecutive_cycles(3);
  EXPECT_TRUE(validate_submit(request).empty()) << describe(validate_submit(request));
  request.mutable_spec()->mutable_protocol()->mutable_early_stop()->set_enabled(true);
  EXPECT_EQ(describe(validate_submit(request)),
            "spec.protocol.early_stop.consecutive_cycles: must be in [1, 2], got 3");
}

TEST(Validation, AMissingSpecIsRequired) {
  EXPECT_EQ(describe(validate_submit(v1::SubmitRequest())), "spec: is required");
}

TEST(Validation, UnknownFieldsSurviveTheWireAndAreRefused) {
  // A newer client's field: serialised by it, parsed here into the unknown-field set.
  v1::SubmitRequest request = valid_request();
  std::string bytes = request.SerializeAsString();
  bytes += std::string("\xa0\x06\x01", 3);  // field 100, varint 1, at the top level
  v1::SubmitRequest parsed;
  ASSERT_TRUE(parsed.ParseFromString(bytes));
  EXPECT_EQ(describe(validate_submit(parsed)).rfind("request: unknown field number 100"), 0u)
      << describe(validate_submit(parsed));
}

TEST(Validation, ListsEveryProblemNotJustTheFirst) {
  v1::SubmitRequest request = valid_request();
  request.mutable_spec()->set_samples(0);
  request.mutable_spec()->mutable_protocol()->set_omega(kNaN);
  EXPECT_EQ(validate_submit(request).size(), 2u);
}

TEST(Validation, ReportsWithNonFiniteNumbersAreRefused) {
  v1::JobReport report;
  report.set_job_id("1");
  report.set_lease_id("abc");
  *report.mutable_cycle() = testing::cycle_row(1);
  EXPECT_TRUE(validate_report(report).empty());
  report.mutable_cycle()->set_loss_modulus(kNaN);
  EXPECT_EQ(describe(validate_report(report)),
            "report.cycle.loss_modulus: must be finite, got nan");
  report.mutable_finished()->set_storage_modulus(kInf);
  EXPECT_EQ(describe(validate_report(report)),
            "report.finished.storage_modulus: must be finite, got inf");
}

TEST(Validation, AFinishedReportsBuildVersionIsShortTextOrEmpty) {
  v1::JobReport report;
  report.set_job_id("1");
  report.set_lease_id("abc");
  report.mutable_finished()->set_build_version("0.1.0+gcb86743.dirty");
  EXPECT_TRUE(validate_report(report).empty());
  report.mutable_finished()->set_build_version("");
  EXPECT_TRUE(validate_report(report).empty()) << "a worker from before builds were reported";
  report.mutable_finished()->set_build_version("0.1.0\x1b[2J");
  EXPECT_EQ(describe(validate_report(report)),
            "report.finished.build_version: character 6 is a control character (U+001B)");
  report.mutable_finished()->set_build_version(std::string(101, 'a'));
  EXPECT_EQ(describe(validate_report(report)),
            "report.finished.build_version: at most 100 characters, got 101");
}

TEST(Validation, ReportsNeedIdsAndABody) {
  const std::string text = describe(validate_report(v1::JobReport()));
  EXPECT_NE(text.find("report.job_id: is required"), std::string::npos) << text;
  EXPECT_NE(text.find("report.lease_id: is required"), std::string::npos) << text;
  EXPECT_NE(text.find("report.body"), std::string::npos) << text;
}

// The first job of the sweep, as the server stores it.
v1::JobParams job_of(const v1::SweepSpec& spec) { return expand_sweep(spec).front().params; }

TEST(CanonicalHash, DefaultsSpeltOutOrLeftUnsetAreTheSameJob) {
  v1::SweepSpec implicit = testing::small_sweep({0.5}, {0.01}, 1);
  v1::SweepSpec explicit_spec = implicit;
  explicit_spec.mutable_protocol()->set_dt(0.05);
  explicit_spec.mutable_protocol()->set_omega(1e-4);
  explicit_spec.mutable_protocol()->mutable_preparation()->set_phi_step(1e-4);
  explicit_spec.mutable_protocol()->set_trajectory_samples_per_cycle(50);  // no particle traced
  explicit_spec.mutable_protocol()->mutable_early_stop()->set_dr_tolerance(0.5);  // stop is off
  explicit_spec.set_base_seed(1);
  // SLLOD spelt out is the job that predates the field.
  explicit_spec.mutable_protocol()->set_equations(v1::EQUATIONS_SLLOD);
  EXPECT_EQ(canonical_hash(job_of(implicit)), canonical_hash(job_of(explicit_spec)));
}

TEST(CanonicalHash, AnyParameterThatMattersChangesTheHash) {
  const v1::SweepSpec base = testing::small_sweep({0.5}, {0.01}, 1);
  const std::string hash = canonical_hash(job_of(base));
  EXPECT_EQ(hash.size(), 64u);
  v1::SweepSpec other = base;
  other.set_mu(0, 0.5000000001);
  EXPECT_NE(canonical_hash(job_of(other)), hash);
  other = base;
  other.set_base_seed(2);
  EXPECT_NE(canonical_hash(job_of(other)), hash);
  other = base;
  other.mutable_protocol()->mutable_preparation()->set_relax_temperature(1e-9);
  EXPECT_NE(canonical_hash(job_of(other)), hash);
  other = base;
  other.mutable_protocol()->mutable_early_stop()->set_enabled(true);
  EXPECT_NE(canonical_hash(job_of(other)), hash);
  other = base;
  other.mutable_protocol()->set_equations(v1::EQUATIONS_NEWTON);
  EXPECT_NE(canonical_hash(job_of(other)), hash);
}

TEST(CanonicalHash, IsPinnedAndAnEarlyStopThatIsOffReadsNoTolerance) {
  // mu 0.01, gamma0 1e-4, seed 1 of `submit --N 1000 --omega 1e-2 --cycles 40 --msd-reference 10
  // --trajectory-particles 0,100,200,300,400`. Its hash is pinned: a change of the canonical form
  // changes the hash of every stored job, so it needs a store migration that rehashes them (as
  // schema 7's did: Store.AVersion6FileGetsEnumSpellingsCanonicalJobsNewHashesAndRebound...).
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
  EXPECT_EQ(canonical_hash(job_of(spec)),
            "799fe9092f60b8d71375a819401f6b9727c6a47d23e274f8795e536b992092a5");
  EXPECT_EQ(job_of(spec).protocol().early_stop().area_tolerance(), 0.05) << "the default";
  protocol.mutable_early_stop()->set_area_tolerance(0.2);  // the stop is off: no matter
  protocol.mutable_early_stop()->set_consecutive_cycles(7);
  EXPECT_EQ(canonical_hash(job_of(spec)),
            "799fe9092f60b8d71375a819401f6b9727c6a47d23e274f8795e536b992092a5");
}

TEST(CanonicalHash, AnEarlyStopCarriesItsAreaTolerance) {
  v1::SweepSpec on = testing::small_sweep({0.5}, {0.01}, 1);
  on.mutable_protocol()->mutable_early_stop()->set_enabled(true);
  const v1::JobParams job = job_of(on);
  EXPECT_EQ(job.protocol().early_stop().area_tolerance(), 0.05);  // the default, spelt out
  v1::SweepSpec explicit_default = on;
  explicit_default.mutable_protocol()->mutable_early_stop()->set_area_tolerance(0.05);
  EXPECT_EQ(canonical_hash(job_of(explicit_default)), canonical_hash(job));
  v1::SweepSpec other = on;
  other.mutable_protocol()->mutable_early_stop()->set_area_tolerance(0.1);
  EXPECT_NE(canonical_hash(job_of(other)), canonical_hash(job));
  other.mutable_protocol()->mutable_early_stop()->set_area_tolerance(0.0);
  v1::SubmitRequest request;
  *request.mutable_spec() = other;
  EXPECT_NE(describe(validate_submit(request)).find("spec.protocol.early_stop.area_tolerance"),
            std::string::npos)
      << "area_tolerance must be > 0: " << describe(validate_submit(request));
}

TEST(CanonicalHash, TheLinearResponseOptionIsPartOfTheJob) {
  const v1::SweepSpec base = testing::small_sweep({0.5}, {0.01}, 1);
  v1::SweepSpec off = base;
  off.mutable_protocol()->set_linear_response(false);
  EXPECT_EQ(canonical_hash(job_of(off)), canonical_hash(job_of(base)))
      << "linear_response = false is the default";
  EXPECT_TRUE(job_of(off).protocol().has_linear_response()) << "spelt out, as every field";
  v1::SweepSpec on = base;
  on.mutable_protocol()->set_linear_response(true);
  EXPECT_NE(canonical_hash(job_of(on)), canonical_hash(job_of(base)));
  // Only the paper's law has a modelled stiffness.
  on.mutable_protocol()->set_contact_law(v1::CONTACT_LAW_LAMMPS);
  v1::SubmitRequest request;
  *request.mutable_spec() = on;
  EXPECT_NE(describe(validate_submit(request))
                .find("spec.protocol.linear_response: needs "
                      "contact_law \"paper\""),
            std::string::npos)
      << describe(validate_submit(request));
}

TEST(CanonicalHash, NegativeZeroFrictionIsZeroFriction) {
  EXPECT_EQ(canonical_hash(job_of(testing::small_sweep({-0.0}, {0.01}, 1))),
            canonical_hash(job_of(testing::small_sweep({0.0}, {0.01}, 1))));
}

}  // namespace
}  // namespace granrheo::server
