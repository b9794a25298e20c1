// validate() and validate_prepared(): every field refused outside its range with a message
// naming the field and the range; NaN and infinities refused; contact-law names; error-code
// names.
#include "granrheo/contract/params.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "engine/src/preparation.h"
#include "granrheo/contract/limits.h"
#include "granrheo/engine/errors.h"

namespace granrheo::engine {
namespace {

// The single error validate() reports for `params`, or a failure.
contract::FieldError only_error(const contract::Params& params) {
  const std::vector<contract::FieldError> errors = contract::validate(params);
  EXPECT_EQ(errors.size(), 1u);
  return errors.empty() ? contract::FieldError{} : errors.front();
}

TEST(Validate, DefaultsAreAccepted) { EXPECT_TRUE(contract::validate(contract::Params{}).empty()); }

TEST(Validate, MessageNamesFieldAndRange) {
  contract::Params params;
  params.gamma0 = -0.1;
  const contract::FieldError error = only_error(params);
  EXPECT_EQ(error.field, "gamma0");
  EXPECT_EQ(error.message, "must be in [1e-08, 1], got -0.1");
  EXPECT_EQ(error.to_string(), "gamma0: must be in [1e-08, 1], got -0.1");
}

TEST(Validate, RefusesNanAndInfinity) {
  for (double bad : {std::nan(""), std::numeric_limits<double>::infinity()}) {
    contract::Params params;
    params.mu = bad;
    EXPECT_EQ(only_error(params).field, "mu");
    params = contract::Params{};
    params.dt = bad;
    EXPECT_EQ(only_error(params).field, "dt");
  }
}

TEST(Validate, EveryFieldHasARange) {
  struct Case {
    const char* field;
    void (*spoil)(contract::Params&);
  };
  const Case cases[] = {
      {"n_particles", [](contract::Params& p) { p.n_particles = 1; }},
      {"phi", [](contract::Params& p) { p.phi = 0.95; }},
      {"mu", [](contract::Params& p) { p.mu = -0.5; }},
      {"kn", [](contract::Params& p) { p.kn = 0.0; }},
      {"kt", [](contract::Params& p) { p.kt = 2e6; }},
      {"eta_n", [](contract::Params& p) { p.eta_n = -1.0; }},
      {"eta_t", [](contract::Params& p) { p.eta_t = -1.0; }},
      {"contact_law",
       [](contract::Params& p) { p.contact_law = static_cast<contract::ContactLaw>(7); }},
      {"equations", [](contract::Params& p) { p.equations = static_cast<contract::Equations>(3); }},
      {"dt", [](contract::Params& p) { p.dt = 0.2; }},
      {"gamma0", [](contract::Params& p) { p.gamma0 = 0.0; }},
      {"omega", [](contract::Params& p) { p.omega = 2.0; }},
      {"cycles", [](contract::Params& p) { p.cycles = 0; }},
      {"preparation.phi_initial", [](contract::Params& p) { p.preparation.phi_initial = 0.0; }},
      {"preparation.phi_step", [](contract::Params& p) { p.preparation.phi_step = 0.5; }},
      {"preparation.steps_per_compression",
       [](contract::Params& p) { p.preparation.steps_per_compression = -1; }},
      {"preparation.relax_max_steps",
       [](contract::Params& p) { p.preparation.relax_max_steps = -5; }},
      {"preparation.relax_temperature",
       [](contract::Params& p) { p.preparation.relax_temperature = 0; }},
      {"msd_reference_cycle", [](contract::Params& p) { p.msd_reference_cycle = 11; }},
      {"trajectory_particles[0]", [](contract::Params& p) { p.trajectory_particles = {1000}; }},
      {"trajectory_samples_per_cycle",
       [](contract::Params& p) { p.trajectory_samples_per_cycle = 0; }},
      // The early stop's rule is checked when it is on.
      {"early_stop.dr_tolerance",
       [](contract::Params& p) {
         p.early_stop.enabled = true;
         p.early_stop.dr_tolerance = 0.0;
       }},
      {"early_stop.modulus_tolerance",
       [](contract::Params& p) {
         p.early_stop.enabled = true;
         p.early_stop.modulus_tolerance = 1.5;
       }},
      {"early_stop.area_tolerance",
       [](contract::Params& p) {
         p.early_stop.enabled = true;
         p.early_stop.area_tolerance = -1;
       }},
      {"early_stop.consecutive_cycles",
       [](contract::Params& p) {
         p.early_stop.enabled = true;
         p.early_stop.consecutive_cycles = 11;
       }},
  };
  for (const Case& c : cases) {
    contract::Params params;
    c.spoil(params);
    const contract::FieldError error = only_error(params);
    EXPECT_EQ(error.field, c.field);
    EXPECT_EQ(error.message.rfind("must ", 0), 0u) << error.message;
  }
}

// A prepared packing's box must be 2 (d0 + skin)(1 + gamma0) wide: the fewest disks that make
// one pass, one fewer is refused naming that count, and a packing given by the user is
// checked on its own box (validate() alone).
TEST(Validate, APreparedPackingNeedsABoxTheNeighbourListSupports) {
  for (double gamma0 : {1e-2, 0.5, 1.0}) {
    SCOPED_TRACE(gamma0);
    contract::Params params;
    params.gamma0 = gamma0;
    const double needed = contract::limits::minimum_box_length(1.0, gamma0);
    int fewest = 2;
    while (contract::limits::packing_box_length(fewest, params.phi) < needed) ++fewest;
    params.n_particles = fewest;
    EXPECT_TRUE(contract::validate_prepared(params).empty());
    params.n_particles = fewest - 1;
    const std::vector<contract::FieldError> errors = contract::validate_prepared(params);
    ASSERT_EQ(errors.size(), 1u);
    EXPECT_EQ(errors[0].field, "n_particles");
    EXPECT_NE(errors[0].message.find("must be >= " + std::to_string(fewest) + " "),
              std::string::npos)
        << errors[0].message;
    EXPECT_TRUE(contract::validate(params).empty());
  }
}

// The box of limits::packing_box_length is the box the preparation makes, to the bit.
TEST(Validate, ThePackingBoxIsThePreparedBox) {
  for (int n : {11, 64, 1000, 1001}) {
    for (double phi : {0.5, 0.87}) {
      EXPECT_EQ(contract::limits::packing_box_length(n, phi),
                detail::box_length_for(detail::bidisperse_diameters(n), phi));
    }
  }
}

TEST(Validate, TrajectoryParticlesMustBeDistinct) {
  contract::Params params;
  params.trajectory_particles = {3, 3};
  EXPECT_EQ(only_error(params).to_string(), "trajectory_particles[1]: duplicate particle 3");
}

TEST(Validate, AJobThatCouldNeverFinishIsRefusedNamingWhatToChange) {
  contract::Params tiny_gamma0;
  tiny_gamma0.gamma0 = 5e-324;  // its moduli overflow to infinity
  EXPECT_EQ(only_error(tiny_gamma0).field, "gamma0");

  contract::Params endless_cycle;
  endless_cycle.omega = 1e-300;
  const contract::FieldError omega = only_error(endless_cycle);
  EXPECT_EQ(omega.field, "omega");
  EXPECT_EQ(omega.message,
            "must be >= 1.26e-08 at dt = 0.05 (omega = 1e-300 gives 1.26e+302 steps per "
            "cycle; at most 1e+10)");
  endless_cycle.omega = 1.3e-8;  // just above the bound: accepted
  EXPECT_TRUE(contract::validate(endless_cycle).empty());

  contract::Params endless_compression;
  endless_compression.preparation.phi_step = 1e-300;
  const contract::FieldError phi_step = only_error(endless_compression);
  EXPECT_EQ(phi_step.field, "preparation.phi_step");
  EXPECT_NE(phi_step.message.find("must be >= 2.4e-09 with steps_per_compression = 20"),
            std::string::npos)
      << phi_step.message;

  contract::Params core_years;
  core_years.n_particles = 1'000'000;
  core_years.cycles = 100'000;
  const contract::FieldError cost = only_error(core_years);
  EXPECT_EQ(cost.field, "cycles");
  EXPECT_NE(cost.message.find("the job would take 1.26e+17 particle-steps"), std::string::npos)
      << cost.message;
}

TEST(EquationsNames, RoundTrip) {
  for (contract::Equations equations :
       {contract::Equations::kSllod, contract::Equations::kNewton}) {
    contract::Equations parsed = equations == contract::Equations::kSllod
                                     ? contract::Equations::kNewton
                                     : contract::Equations::kSllod;
    ASSERT_TRUE(parse_equations(to_string(equations), &parsed));
    EXPECT_EQ(parsed, equations);
  }
  contract::Equations unchanged = contract::Equations::kSllod;
  EXPECT_FALSE(parse_equations("langevin", &unchanged));
  EXPECT_EQ(unchanged, contract::Equations::kSllod);
}

TEST(ContactLawNames, RoundTrip) {
  for (contract::ContactLaw law : {contract::ContactLaw::kPaper, contract::ContactLaw::kLammps}) {
    contract::ContactLaw parsed = law == contract::ContactLaw::kPaper
                                      ? contract::ContactLaw::kLammps
                                      : contract::ContactLaw::kPaper;
    ASSERT_TRUE(parse_contact_law(to_string(law), &parsed));
    EXPECT_EQ(parsed, law);
  }
  contract::ContactLaw unchanged = contract::ContactLaw::kPaper;
  EXPECT_FALSE(parse_contact_law("hertz", &unchanged));
  EXPECT_EQ(unchanged, contract::ContactLaw::kPaper);
}

TEST(ErrorCodes, Names) {
  EXPECT_STREQ(to_string(ErrorCode::kInvalidParams), "invalid_params");
  EXPECT_STREQ(to_string(ErrorCode::kDiverged), "diverged");
  EXPECT_STREQ(to_string(ErrorCode::kPreparationFailed), "preparation_failed");
  EXPECT_STREQ(to_string(ErrorCode::kBadPacking), "bad_packing");
  EXPECT_STREQ(to_string(ErrorCode::kBadCheckpoint), "bad_checkpoint");
}

}  // namespace
}  // namespace granrheo::engine
