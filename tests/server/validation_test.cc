// Every malformed sweep is refused with a message naming the field and the allowed range;
// canonical parameters make equal jobs hash equally.
#include "server/validation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>

#include "tests/server/test_support.h"

namespace granrheo::server {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

v1::SubmitRequest valid_request() {
  v1::SubmitRequest request;
  *request.mutable_spec() = testing::small_sweep({0.1, 1.0}, {1e-4, 1e-2}, 2);
  return request;
}

struct MalformedCase {
  const char* what;
  std::function<void(v1::SweepSpec&)> spoil;
  const char* message;  // expected substring of the refusal
};

void PrintTo(const MalformedCase& malformed, std::ostream* out) { *out << malformed.what; }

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

const MalformedCase kMalformed[] = {
    {"NaN mu", [](auto& s) { s.set_mu(1, kNaN); }, "spec.mu[1]: must be in [0, 1000], got nan"},
    {"negative mu", [](auto& s) { s.set_mu(0, -0.1); },
     "spec.mu[0]: must be in [0, 1000], got -0.1"},
    {"infinite mu", [](auto& s) { s.set_mu(0, kInf); },
     "spec.mu[0]: must be in [0, 1000], got inf"},
    {"zero gamma0", [](auto& s) { s.add_gamma0(0); }, "spec.gamma0[2]: must be in (0, 1], got 0"},
    {"gamma0 above 1", [](auto& s) { s.set_gamma0(0, 1.5); }, "spec.gamma0[0]: must be in (0, 1]"},
    {"NaN gamma0", [](auto& s) { s.set_gamma0(0, kNaN); },
     "spec.gamma0[0]: must be in (0, 1], got nan"},
    {"duplicate gamma0", [](auto& s) { s.add_gamma0(1e-2); },
     "spec.gamma0[2]: duplicate value 0.01"},
    {"empty mu", [](auto& s) { s.clear_mu(); }, "spec.mu: must list at least one value"},
    {"empty gamma0", [](auto& s) { s.clear_gamma0(); },
     "spec.gamma0: must list at least one value"},
    {"zero samples", [](auto& s) { s.set_samples(0); },
     "spec.samples: must be in [1, 1000], got 0"},
    {"negative samples", [](auto& s) { s.set_samples(-3); }, "spec.samples: must be in [1, 1000]"},
    {"too many samples", [](auto& s) { s.set_samples(1001); },
     "spec.samples: must be in [1, 1000]"},
    {"huge grid",
     [](auto& s) {
       for (int i = 0; i < 98; ++i) s.add_mu(2.0 + i);
       s.set_samples(100);
     },
     "spec.mu x gamma0 x samples: at most 10000 jobs, got 20000"},
    {"long name", [](auto& s) { s.set_name(std::string(201, 'x')); },
     "spec.name: at most 200 characters, got 201"},
    {"seed overflow", [](auto& s) { s.set_base_seed(std::numeric_limits<uint64_t>::max()); },
     "spec.base_seed"},
    {"zero omega", [](auto& s) { s.mutable_protocol()->set_omega(0); },
     "spec.protocol.omega: must be in (0, 1], got 0"},
    {"negative omega", [](auto& s) { s.mutable_protocol()->set_omega(-1e-4); },
     "spec.protocol.omega: must be in (0, 1]"},
    {"NaN dt", [](auto& s) { s.mutable_protocol()->set_dt(kNaN); },
     "spec.protocol.dt: must be in [1e-05, 0.15], got nan"},
    {"dt too large", [](auto& s) { s.mutable_protocol()->set_dt(0.2); },
     "spec.protocol.dt: must be in [1e-05, 0.15], got 0.2"},
    {"phi too high", [](auto& s) { s.mutable_protocol()->set_phi(0.95); },
     "spec.protocol.phi: must be in (0, 0.95), got 0.95"},
    {"one particle", [](auto& s) { s.mutable_protocol()->set_n_particles(1); },
     "spec.protocol.n_particles: must be in [2, 1000000], got 1"},
    {"zero cycles", [](auto& s) { s.mutable_protocol()->set_cycles(0); },
     "spec.protocol.cycles: must be in [1, 100000], got 0"},
    {"too many cycles", [](auto& s) { s.mutable_protocol()->set_cycles(100001); },
     "spec.protocol.cycles: must be in [1, 100000]"},
    {"zero kn", [](auto& s) { s.mutable_protocol()->set_kn(0); },
     "spec.protocol.kn: must be in (0, 1e+06], got 0"},
    {"negative eta_t", [](auto& s) { s.mutable_protocol()->set_eta_t(-1); },
     "spec.protocol.eta_t: must be in [0, 1e+06], got -1"},
    {"unknown contact law", [](auto& s) { s.mutable_protocol()->set_contact_law("hertz"); },
     "spec.protocol.contact_law: must be \"paper\" or \"lammps\", got \"hertz\""},
    {"phi_initial above phi",
     [](auto& s) { s.mutable_protocol()->mutable_preparation()->set_phi_initial(0.9); },
     "spec.protocol.preparation.phi_initial: must be in (0, 0.87], got 0.9"},
    {"zero phi_step", [](auto& s) { s.mutable_protocol()->mutable_preparation()->set_phi_step(0); },
     "spec.protocol.preparation.phi_step: must be in (0, 0.1], got 0"},
    {"zero relax steps",
     [](auto& s) { s.mutable_protocol()->mutable_preparation()->set_relax_max_steps(0); },
     "spec.protocol.preparation.relax_max_steps: must be in [1, 10000000000], got 0"},
    {"msd reference past the end",
     [](auto& s) { s.mutable_protocol()->set_msd_reference_cycle(4); },
     "spec.protocol.msd_reference_cycle: must be in [0, 3], got 4"},
    {"trajectory particle out of range",
     [](auto& s) { s.mutable_protocol()->add_trajectory_particles(16); },
     "spec.protocol.trajectory_particles[0]: must be in [0, 15], got 16"},
    {"early stop tolerance NaN",
     [](auto& s) {
       s.mutable_protocol()->mutable_early_stop()->set_enabled(true);
       s.mutable_protocol()->mutable_early_stop()->set_dr_tolerance(kNaN);
     },
     "spec.protocol.early_stop.dr_tolerance: must be in (0, 1], got nan"},
    {"unknown field in the protocol",
     [](auto& s) {
       s.mutable_protocol()
           ->GetReflection()
           ->MutableUnknownFields(s.mutable_protocol())
           ->AddVarint(99, 1);
     },
     "spec.protocol: unknown field number 99"},
    {"unknown field in the spec",
     [](auto& s) { s.GetReflection()->MutableUnknownFields(&s)->AddFixed64(42, 7); },
     "spec: unknown field number 42"},
};

INSTANTIATE_TEST_SUITE_P(Table, MalformedSweep, ::testing::ValuesIn(kMalformed));

TEST(Validation, AcceptsAValidSweep) {
  EXPECT_TRUE(validate_submit(valid_request()).empty())
      << describe(validate_submit(valid_request()));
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

TEST(Validation, ReportsNeedIdsAndABody) {
  const std::string text = describe(validate_report(v1::JobReport()));
  EXPECT_NE(text.find("report.job_id: is required"), std::string::npos) << text;
  EXPECT_NE(text.find("report.lease_id: is required"), std::string::npos) << text;
  EXPECT_NE(text.find("report.body"), std::string::npos) << text;
}

v1::JobParams job_of(const v1::SweepSpec& spec) {
  v1::JobParams params;
  *params.mutable_protocol() = canonical_protocol(spec.protocol());
  params.set_mu(spec.mu(0) + 0.0);
  params.set_gamma0(spec.gamma0(0));
  params.set_seed(sample_seed(spec, 0));
  return params;
}

TEST(CanonicalHash, DefaultsSpeltOutOrLeftUnsetAreTheSameJob) {
  v1::SweepSpec implicit = testing::small_sweep({0.5}, {0.01}, 1);
  v1::SweepSpec explicit_spec = implicit;
  explicit_spec.mutable_protocol()->set_dt(0.05);
  explicit_spec.mutable_protocol()->set_omega(1e-4);
  explicit_spec.mutable_protocol()->mutable_preparation()->set_phi_step(1e-4);
  explicit_spec.mutable_protocol()->set_trajectory_samples_per_cycle(50);  // no particle traced
  explicit_spec.mutable_protocol()->mutable_early_stop()->set_dr_tolerance(0.5);  // stop is off
  explicit_spec.set_base_seed(1);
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
}

TEST(CanonicalHash, NegativeZeroFrictionIsZeroFriction) {
  EXPECT_EQ(canonical_hash(job_of(testing::small_sweep({-0.0}, {0.01}, 1))),
            canonical_hash(job_of(testing::small_sweep({0.0}, {0.01}, 1))));
}

}  // namespace
}  // namespace granrheo::server
