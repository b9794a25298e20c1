// Range checks of every job parameter against limits.h: each message says the allowed range
// and the value given, in the words the CLI and the API use; the field is named beside it.
#include "granrheo/contract/params.h"

#include <cmath>
#include <cstdio>
#include <set>
#include <string>
#include <vector>

#include "granrheo/contract/limits.h"

namespace granrheo::contract {

std::string format_number(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%g", value);
  return buffer;
}

namespace {

// Collects FieldErrors; each check states the interval it enforces, with '(' / '[' marking
// open and closed ends, and refuses NaN and infinities.
class Checker {
 public:
  void real(const char* field, double value, double low, bool low_open, double high,
            bool high_open) {
    bool ok = std::isfinite(value) && (low_open ? value > low : value >= low) &&
              (high_open ? value < high : value <= high);
    if (!ok) {
      fail(field, std::string("must be in ") + (low_open ? "(" : "[") + format_number(low) + ", " +
                      format_number(high) + (high_open ? ")" : "]") + ", got " +
                      format_number(value));
    }
  }
  void positive(const char* field, double value) {
    if (!(std::isfinite(value) && value > 0)) {
      fail(field, "must be a finite number > 0, got " + format_number(value));
    }
  }
  void integer(const char* field, long long value, long long low, long long high) {
    if (value < low || value > high) {
      fail(field, "must be in [" + std::to_string(low) + ", " + std::to_string(high) + "], got " +
                      std::to_string(value));
    }
  }
  void fail(const std::string& field, const std::string& message) {
    errors_.push_back({field, message});
  }
  std::vector<FieldError> take() { return std::move(errors_); }
  size_t count() const { return errors_.size(); }

 private:
  std::vector<FieldError> errors_;
};

}  // namespace

std::vector<FieldError> validate(const Params& params) {
  Checker check;
  check.integer("n_particles", params.n_particles, limits::kMinParticles, limits::kMaxParticles);
  check.real("phi", params.phi, limits::kMinPhiExclusive, true, limits::kMaxPhiExclusive, true);
  check.real("mu", params.mu, 0.0, false, limits::kMaxMu, false);
  check.real("kn", params.kn, 0.0, true, limits::kMaxStiffness, false);
  check.real("kt", params.kt, 0.0, true, limits::kMaxStiffness, false);
  check.real("eta_n", params.eta_n, 0.0, false, limits::kMaxDamping, false);
  check.real("eta_t", params.eta_t, 0.0, false, limits::kMaxDamping, false);
  if (params.contact_law != ContactLaw::kPaper && params.contact_law != ContactLaw::kLammps) {
    check.fail("contact_law", "must be \"paper\" or \"lammps\"");
  }
  if (params.equations != Equations::kSllod && params.equations != Equations::kNewton) {
    check.fail("equations", "must be \"sllod\" or \"newton\"");
  }
  const double max_dt = limits::max_dt(params.kn, params.eta_n, params.eta_t);
  if (!(std::isfinite(params.dt) && params.dt >= limits::kMinDt && params.dt <= max_dt)) {
    check.fail("dt", "must be in [" + format_number(limits::kMinDt) + ", " + format_number(max_dt) +
                         "] for kn = " + format_number(params.kn) + ", eta_n = " +
                         format_number(params.eta_n) + ", eta_t = " + format_number(params.eta_t) +
                         " (" + limits::kMaxDtReason + "), got " + format_number(params.dt));
  }
  check.real("gamma0", params.gamma0, limits::kMinGamma0, false, limits::kMaxGamma0, false);
  check.real("omega", params.omega, 0.0, true, limits::kMaxOmega, false);
  check.integer("cycles", params.cycles, 1, limits::kMaxCycles);

  const PreparationParams& prep = params.preparation;
  // A start denser than phi starts at phi (prepare_packing: min(phi_initial, phi)).
  check.real("preparation.phi_initial", prep.phi_initial, limits::kMinPhiExclusive, true,
             limits::kMaxPhiExclusive, true);
  check.real("preparation.phi_step", prep.phi_step, 0.0, true, limits::kMaxPhiStep, false);
  check.integer("preparation.steps_per_compression", prep.steps_per_compression, 1,
                limits::kMaxStepsPerCompression);
  check.integer("preparation.relax_max_steps", prep.relax_max_steps, 1, limits::kMaxRelaxSteps);
  check.real("preparation.relax_temperature", prep.relax_temperature, 0.0, true,
             limits::kMaxRelaxTemperature, false);

  check.integer("msd_reference_cycle", params.msd_reference_cycle, 0, params.cycles);
  if (params.trajectory_particles.size() > static_cast<size_t>(limits::kMaxTrajectoryParticles)) {
    check.fail("trajectory_particles",
               "at most " + std::to_string(limits::kMaxTrajectoryParticles) + " particles, got " +
                   std::to_string(params.trajectory_particles.size()));
  } else {
    std::set<int> seen;
    for (size_t i = 0; i < params.trajectory_particles.size(); ++i) {
      const int particle = params.trajectory_particles[i];
      const std::string field = "trajectory_particles[" + std::to_string(i) + "]";
      if (particle < 0 || particle >= params.n_particles) {
        check.fail(field, "must be in [0, " + std::to_string(params.n_particles - 1) + "], got " +
                              std::to_string(particle));
      } else if (!seen.insert(particle).second) {
        check.fail(field, "duplicate particle " + std::to_string(particle));
      }
    }
  }
  check.integer("trajectory_samples_per_cycle", params.trajectory_samples_per_cycle, 1,
                limits::kMaxTrajectorySamplesPerCycle);

  // The cost bounds, once every quantity they combine is in its own range.
  if (check.count() == 0) {
    for (const limits::CostProblem& problem : limits::cost_problems(
             params.n_particles, params.omega, params.dt, params.cycles, prep.phi_initial,
             params.phi, prep.phi_step, prep.steps_per_compression,
             static_cast<double>(prep.relax_max_steps))) {
      check.fail(problem.field, problem.reason);
    }
  }

  if (params.linear_response && params.contact_law != ContactLaw::kPaper) {
    check.fail("linear_response",
               std::string("needs contact_law \"paper\": ") + limits::kLinearResponseLawReason);
  }

  // The early stop's rule is checked when it is on (off, nothing reads it).
  const EarlyStop& stop = params.early_stop;
  if (!stop.enabled) return check.take();
  // Relative tolerances: 1 already accepts any change.
  check.real("early_stop.dr_tolerance", stop.dr_tolerance, 0.0, true, 1.0, false);
  check.real("early_stop.modulus_tolerance", stop.modulus_tolerance, 0.0, true, 1.0, false);
  check.real("early_stop.area_tolerance", stop.area_tolerance, 0.0, true, 1.0, false);
  // A stop needs that many cycles in a row: more than the job has could never happen.
  check.integer("early_stop.consecutive_cycles", stop.consecutive_cycles, 1,
                std::max(1, params.cycles));
  return check.take();
}

const char* to_string(ContactLaw law) { return law == ContactLaw::kLammps ? "lammps" : "paper"; }

bool parse_contact_law(const std::string& text, ContactLaw* law) {
  if (text == "paper") {
    *law = ContactLaw::kPaper;
    return true;
  }
  if (text == "lammps") {
    *law = ContactLaw::kLammps;
    return true;
  }
  return false;
}

const char* to_string(Equations equations) {
  return equations == Equations::kNewton ? "newton" : "sllod";
}

bool parse_equations(const std::string& text, Equations* equations) {
  if (text == "sllod") {
    *equations = Equations::kSllod;
    return true;
  }
  if (text == "newton") {
    *equations = Equations::kNewton;
    return true;
  }
  return false;
}

std::vector<FieldError> validate_prepared(const Params& params) {
  std::vector<FieldError> errors = validate(params);
  if (!errors.empty()) return errors;
  const std::string box = limits::box_problem(params.n_particles, params.phi, params.gamma0);
  if (!box.empty()) errors.push_back({"n_particles", box});
  return errors;
}

}  // namespace granrheo::contract
