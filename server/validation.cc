#include "server/validation.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/unknown_field_set.h>
#include <openssl/evp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <stdexcept>

#include "common/message_limits.h"
#include "common/text.h"
#include "granrheo/engine/limits.h"
#include "granrheo/engine/params.h"

namespace granrheo::server {

namespace limits = engine::limits;

namespace {

std::string number(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", value);
  return text;
}

std::string number(int64_t value) { return std::to_string(value); }

// Collects errors for one message, each field named under `prefix`.
class Checker {
 public:
  Checker(std::vector<FieldError>* errors, std::string prefix)
      : errors_(errors), prefix_(std::move(prefix)) {}

  void fail(const std::string& field, const std::string& message) {
    errors_->push_back({prefix_ + field, message});
  }

  // lo < value <= hi (or lo <= value when lo_inclusive), finite.
  void real(const std::string& field, double value, double lo, bool lo_inclusive, double hi,
            bool hi_inclusive) {
    const bool above_lo = lo_inclusive ? value >= lo : value > lo;
    const bool below_hi = hi_inclusive ? value <= hi : value < hi;
    if (std::isfinite(value) && above_lo && below_hi) return;
    fail(field, "must be in " + std::string(lo_inclusive ? "[" : "(") + number(lo) + ", " +
                    number(hi) + (hi_inclusive ? "]" : ")") + ", got " + number(value));
  }

  size_t count() const { return errors_->size(); }

  void integer(const std::string& field, int64_t value, int64_t lo, int64_t hi) {
    if (value >= lo && value <= hi) return;
    fail(field, "must be in [" + number(lo) + ", " + number(hi) + "], got " + number(value));
  }

 private:
  std::vector<FieldError>* errors_;
  std::string prefix_;
};

// The API's spelling of a contact law. engine::to_string says the same, but it is compiled in
// the engine, which the server does not link.
const char* contact_law_name(engine::ContactLaw law) {
  switch (law) {
    case engine::ContactLaw::kPaper:
      return "paper";
    case engine::ContactLaw::kLammps:
      return "lammps";
  }
  return "paper";
}

void check_preparation(const v1::Preparation& preparation, Checker& check) {
  // A start denser than phi starts at phi (the engine's prepare_packing), as engine::validate
  // allows.
  if (preparation.has_phi_initial()) {
    check.real("protocol.preparation.phi_initial", preparation.phi_initial(),
               limits::kMinPhiExclusive, false, limits::kMaxPhiExclusive, false);
  }
  if (preparation.has_phi_step()) {
    check.real("protocol.preparation.phi_step", preparation.phi_step(), 0.0, false,
               limits::kMaxPhiStep, true);
  }
  if (preparation.has_steps_per_compression()) {
    check.integer("protocol.preparation.steps_per_compression", preparation.steps_per_compression(),
                  1, limits::kMaxStepsPerCompression);
  }
  if (preparation.has_relax_max_steps()) {
    check.integer("protocol.preparation.relax_max_steps", preparation.relax_max_steps(), 1,
                  limits::kMaxRelaxSteps);
  }
  if (preparation.has_relax_temperature()) {
    check.real("protocol.preparation.relax_temperature", preparation.relax_temperature(), 0.0,
               false, limits::kMaxRelaxTemperature, true);
  }
}

void check_protocol(const v1::Protocol& given, Checker& check) {
  const size_t errors_before = check.count();
  const v1::Protocol protocol = canonical_protocol(given);
  check.integer("protocol.n_particles", protocol.n_particles(), limits::kMinParticles,
                limits::kMaxParticles);
  check.real("protocol.phi", protocol.phi(), limits::kMinPhiExclusive, false,
             limits::kMaxPhiExclusive, false);
  check.real("protocol.omega", protocol.omega(), 0.0, false, limits::kMaxOmega, true);
  // The same bound as engine::validate (limits::max_dt), with the same reason.
  const double max_dt = limits::max_dt(protocol.kn(), protocol.eta_n(), protocol.eta_t());
  if (!(std::isfinite(protocol.dt()) && protocol.dt() >= limits::kMinDt &&
        protocol.dt() <= max_dt)) {
    check.fail("protocol.dt", "must be in [" + number(limits::kMinDt) + ", " + number(max_dt) +
                                  "] for kn = " + number(protocol.kn()) +
                                  ", eta_n = " + number(protocol.eta_n()) +
                                  ", eta_t = " + number(protocol.eta_t()) + " (" +
                                  limits::kMaxDtReason + "), got " + number(protocol.dt()));
  }
  check.integer("protocol.cycles", protocol.cycles(), 1, limits::kMaxCycles);
  check.real("protocol.kn", protocol.kn(), 0.0, false, limits::kMaxStiffness, true);
  // kt > 0 as engine::validate asks (a zero tangential spring was accepted here and then
  // refused by the worker); the dashpots may be 0.
  check.real("protocol.kt", protocol.kt(), 0.0, false, limits::kMaxStiffness, true);
  check.real("protocol.eta_n", protocol.eta_n(), 0.0, true, limits::kMaxDamping, true);
  check.real("protocol.eta_t", protocol.eta_t(), 0.0, true, limits::kMaxDamping, true);
  if (protocol.contact_law() != contact_law_name(engine::ContactLaw::kPaper) &&
      protocol.contact_law() != contact_law_name(engine::ContactLaw::kLammps)) {
    check.fail("protocol.contact_law", "must be \"paper\" or \"lammps\", got \"" +
                                           common::escape_text(protocol.contact_law()) + "\"");
  }
  if (protocol.has_equations() && protocol.equations() != "newton") {
    check.fail("protocol.equations", "must be \"sllod\" or \"newton\", got \"" +
                                         common::escape_text(protocol.equations()) + "\"");
  }
  if (protocol.linear_response() &&
      protocol.contact_law() != contact_law_name(engine::ContactLaw::kPaper)) {
    check.fail("protocol.linear_response",
               std::string("needs contact_law \"paper\": ") + limits::kLinearResponseLawReason);
  }
  check_preparation(given.preparation(), check);
  check.integer("protocol.msd_reference_cycle", protocol.msd_reference_cycle(), 0,
                protocol.cycles());
  if (protocol.trajectory_particles_size() > limits::kMaxTrajectoryParticles) {
    check.fail("protocol.trajectory_particles",
               "at most " + number(int64_t{limits::kMaxTrajectoryParticles}) + " particles, got " +
                   number(int64_t{protocol.trajectory_particles_size()}));
  } else {
    std::set<int> seen;
    for (int i = 0; i < protocol.trajectory_particles_size(); ++i) {
      const int particle = protocol.trajectory_particles(i);
      const std::string field = "protocol.trajectory_particles[" + std::to_string(i) + "]";
      check.integer(field, particle, 0, protocol.n_particles() - 1);
      if (!seen.insert(particle).second)
        check.fail(field, "duplicate particle " + number(int64_t{particle}));
    }
  }
  check.integer("protocol.trajectory_samples_per_cycle", protocol.trajectory_samples_per_cycle(), 1,
                limits::kMaxTrajectorySamplesPerCycle);
  // The finished job's summary carries the trajectories in one message.
  const int particles = protocol.trajectory_particles_size();
  if (particles > 0 && !common::fits_in_a_message(common::trajectory_bytes(
                           particles, protocol.trajectory_samples_per_cycle()))) {
    const double largest = ((common::kMaxMessageBytes - common::kMessageOverheadBytes) /
                                static_cast<double>(particles) -
                            16.0) /
                           58.0;
    check.fail("protocol.trajectory_samples_per_cycle",
               "must be <= " + number(static_cast<int64_t>(largest)) + " with " +
                   number(int64_t{particles}) +
                   " trajectory particles (their two cycles of samples must fit the summary's " +
                   number(int64_t{common::kMaxMessageBytes}) + "-byte message), got " +
                   number(int64_t{protocol.trajectory_samples_per_cycle()}));
  }
  // The cost bounds (limits.h), once every quantity they combine passed its own check.
  if (check.count() == errors_before) {
    const v1::Preparation& prep = protocol.preparation();
    for (const limits::CostProblem& problem : limits::cost_problems(
             protocol.n_particles(), protocol.omega(), protocol.dt(), protocol.cycles(),
             prep.phi_initial(), protocol.phi(), prep.phi_step(), prep.steps_per_compression(),
             static_cast<double>(prep.relax_max_steps()))) {
      check.fail(std::string("protocol.") + problem.field, problem.reason);
    }
  }
  // The tolerances of an early stop that is off mean nothing (the canonical form drops them),
  // so they are checked only when it is on.
  // The values the job will run with (the canonical form fills the defaults), as the engine
  // checks them: a default of 3 cycles in a row needs a job of at least 3 cycles.
  if (!given.early_stop().enabled()) return;
  const v1::EarlyStop& early_stop = protocol.early_stop();
  check.real("protocol.early_stop.dr_tolerance", early_stop.dr_tolerance(), 0.0, false, 1.0, true);
  check.real("protocol.early_stop.modulus_tolerance", early_stop.modulus_tolerance(), 0.0, false,
             1.0, true);
  check.real("protocol.early_stop.area_tolerance", early_stop.area_tolerance(), 0.0, false, 1.0,
             true);
  check.integer("protocol.early_stop.consecutive_cycles", early_stop.consecutive_cycles(), 1,
                protocol.cycles());
}

// A grid list: non-empty, bounded length, every value in range, no value twice (a repeated
// value would make one grid point two rows of the same job).
void check_grid(const std::string& field, const google::protobuf::RepeatedField<double>& values,
                double lo, bool lo_inclusive, double hi, Checker& check, bool hi_inclusive = true) {
  if (values.empty()) {
    check.fail(field, "must list at least one value");
    return;
  }
  if (values.size() > kMaxGridValues) {
    check.fail(field, "at most " + number(int64_t{kMaxGridValues}) + " values, got " +
                          number(int64_t{values.size()}));
    return;
  }
  std::set<double> seen;
  for (int i = 0; i < values.size(); ++i) {
    const std::string item = field + "[" + std::to_string(i) + "]";
    check.real(item, values[i], lo, lo_inclusive, hi, hi_inclusive);
    // +0.0 and -0.0 compare equal, so they count as one value.
    if (std::isfinite(values[i]) && !seen.insert(values[i]).second) {
      check.fail(item, "duplicate value " + number(values[i]));
    }
  }
}

// An axis list that may be empty (the protocol's single value then): the protocol's own
// field is left unset when it is given.
void check_axis(const std::string& field, const google::protobuf::RepeatedField<double>& values,
                bool protocol_has_it, double lo, double hi, bool hi_inclusive, Checker& check) {
  if (values.empty()) return;
  if (protocol_has_it) {
    check.fail(field,
               "give " + field + " either as this list or as protocol." + field + ", not both");
    return;
  }
  check_grid(field, values, lo, false, hi, check, hi_inclusive);
}

// The protocol and the omega and phi axes: the axis lists range-checked with the protocol
// fields' own bounds, then the protocol checked at every (omega, phi) of the grid (the cost
// bounds and phi_initial < phi depend on them). An error the same at several grid points is
// reported once (those that depend on omega or phi quote the value); one under protocol.omega
// or protocol.phi is named after its list entry.
void check_axes(const v1::SweepSpec& spec, std::vector<FieldError>& errors, Checker& check) {
  const size_t errors_before = check.count();
  check_axis("omega", spec.omega(), spec.protocol().has_omega(), 0.0, limits::kMaxOmega, true,
             check);
  check_axis("phi", spec.phi(), spec.protocol().has_phi(), limits::kMinPhiExclusive,
             limits::kMaxPhiExclusive, false, check);
  if (check.count() != errors_before || (spec.omega().empty() && spec.phi().empty())) {
    check_protocol(spec.protocol(), check);
    return;
  }
  const auto axis = [](const google::protobuf::RepeatedField<double>& list) {
    return list.empty() ? std::vector<double>{std::nan("")}
                        : std::vector<double>(list.begin(), list.end());
  };
  const std::vector<double> omegas = axis(spec.omega()), phis = axis(spec.phi());
  std::set<std::pair<std::string, std::string>> seen;
  for (size_t o = 0; o < omegas.size(); ++o) {
    for (size_t p = 0; p < phis.size(); ++p) {
      v1::Protocol protocol = spec.protocol();
      if (!std::isnan(omegas[o])) protocol.set_omega(omegas[o]);
      if (!std::isnan(phis[p])) protocol.set_phi(phis[p]);
      std::vector<FieldError> point;
      Checker point_check(&point, "spec.");
      check_protocol(protocol, point_check);
      for (FieldError& error : point) {
        if (error.field == "spec.protocol.omega" && !spec.omega().empty()) {
          error.field = "spec.omega[" + std::to_string(o) + "]";
        } else if (error.field == "spec.protocol.phi" && !spec.phi().empty()) {
          error.field = "spec.phi[" + std::to_string(p) + "]";
        }
        if (seen.insert({error.field, error.message}).second) errors.push_back(error);
      }
    }
  }
}

}  // namespace

std::vector<double> sweep_omegas(const v1::SweepSpec& spec) {
  if (!spec.omega().empty()) return {spec.omega().begin(), spec.omega().end()};
  return {canonical_protocol(spec.protocol()).omega()};
}

std::vector<double> sweep_phis(const v1::SweepSpec& spec) {
  if (!spec.phi().empty()) return {spec.phi().begin(), spec.phi().end()};
  return {canonical_protocol(spec.protocol()).phi()};
}

std::vector<ExpandedJob> expand_sweep(const v1::SweepSpec& spec) {
  std::vector<ExpandedJob> jobs;
  v1::JobParams params;
  for (double omega : sweep_omegas(spec)) {
    for (double phi : sweep_phis(spec)) {
      v1::Protocol protocol = spec.protocol();
      protocol.set_omega(omega);
      protocol.set_phi(phi);
      *params.mutable_protocol() = canonical_protocol(protocol);
      for (double mu : spec.mu()) {
        for (double gamma0 : spec.gamma0()) {
          for (int sample = 0; sample < spec.samples(); ++sample) {
            params.set_mu(mu + 0.0);  // -0.0 and 0.0 are one job
            params.set_gamma0(gamma0);
            params.set_seed(sample_seed(spec, sample));
            jobs.push_back({omega, phi, mu, gamma0, sample, params});
          }
        }
      }
    }
  }
  return jobs;
}

void find_unknown_fields(const google::protobuf::Message& message, const std::string& prefix,
                         std::vector<FieldError>* errors) {
  const google::protobuf::Reflection* reflection = message.GetReflection();
  const google::protobuf::UnknownFieldSet& unknown = reflection->GetUnknownFields(message);
  for (int i = 0; i < unknown.field_count(); ++i) {
    errors->push_back({prefix.empty() ? "request" : prefix,
                       "unknown field number " + std::to_string(unknown.field(i).number()) +
                           " (not in this server's granrheo.proto)"});
  }
  std::vector<const google::protobuf::FieldDescriptor*> fields;
  reflection->ListFields(message, &fields);
  for (const auto* field : fields) {
    if (field->cpp_type() != google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE) continue;
    const std::string name = prefix.empty() ? field->name() : prefix + "." + field->name();
    if (field->is_repeated()) {
      for (int j = 0; j < reflection->FieldSize(message, field); ++j) {
        find_unknown_fields(reflection->GetRepeatedMessage(message, field, j),
                            name + "[" + std::to_string(j) + "]", errors);
      }
    } else {
      find_unknown_fields(reflection->GetMessage(message, field), name, errors);
    }
  }
}

std::vector<FieldError> validate_submit(const v1::SubmitRequest& request) {
  std::vector<FieldError> errors;
  find_unknown_fields(request, "", &errors);
  if (!request.has_spec()) {
    errors.push_back({"spec", "is required"});
    return errors;
  }
  const v1::SweepSpec& spec = request.spec();
  Checker check(&errors, "spec.");
  // Names reach logs and terminals: no control characters, and the cap counts characters.
  if (const std::string problem = common::text_problem(spec.name(), kMaxNameLength);
      !problem.empty()) {
    check.fail("name", problem);
  }
  check_axes(spec, errors, check);
  check_grid("mu", spec.mu(), 0.0, true, limits::kMaxMu, check);
  check_grid("gamma0", spec.gamma0(), limits::kMinGamma0, true, limits::kMaxGamma0, check);
  // The box the engine will prepare must fit its neighbour list at every job's gamma0: the
  // engine's own bound (limits::box_problem), at the sweep's largest phi (the smallest box)
  // and largest gamma0, once every value passed its own check.
  if (errors.empty()) {
    const std::vector<double> phis = sweep_phis(spec);
    const double phi = *std::max_element(phis.begin(), phis.end());
    const double gamma0 = *std::max_element(spec.gamma0().begin(), spec.gamma0().end());
    const std::string box =
        limits::box_problem(canonical_protocol(spec.protocol()).n_particles(), phi, gamma0);
    if (!box.empty()) check.fail("protocol.n_particles", box);
  }
  check.integer("samples", spec.samples(), 1, kMaxSamples);
  const uint64_t base_seed = spec.base_seed() == 0 ? 1 : spec.base_seed();
  if (spec.samples() > 0 && base_seed > std::numeric_limits<uint64_t>::max() -
                                            static_cast<uint64_t>(spec.samples() - 1)) {
    check.fail("base_seed", "base_seed + samples - 1 must fit in 64 bits, got base_seed " +
                                std::to_string(base_seed));
  }
  const int64_t jobs = int64_t{std::max(1, spec.omega_size())} * std::max(1, spec.phi_size()) *
                       spec.mu_size() * spec.gamma0_size() * spec.samples();
  if (jobs > kMaxJobsPerSweep) {
    // Named after the lists that multiply (an axis that lists nothing has one value).
    check.fail(std::string(spec.omega().empty() ? "" : "omega x ") +
                   (spec.phi().empty() ? "" : "phi x ") + "mu x gamma0 x samples",
               "at most " + number(kMaxJobsPerSweep) + " jobs, got " + number(jobs));
  }
  return errors;
}

namespace {

// Every double (and float) anywhere in the message must be finite.
void find_non_finite(const google::protobuf::Message& message, const std::string& prefix,
                     std::vector<FieldError>* errors) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Reflection* reflection = message.GetReflection();
  std::vector<const FieldDescriptor*> fields;
  reflection->ListFields(message, &fields);
  for (const FieldDescriptor* field : fields) {
    const std::string name = prefix + "." + field->name();
    const int count = field->is_repeated() ? reflection->FieldSize(message, field) : 1;
    for (int i = 0; i < count; ++i) {
      const std::string item = field->is_repeated() ? name + "[" + std::to_string(i) + "]" : name;
      if (field->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
        find_non_finite(field->is_repeated() ? reflection->GetRepeatedMessage(message, field, i)
                                             : reflection->GetMessage(message, field),
                        item, errors);
      } else if (field->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE) {
        const double value = field->is_repeated() ? reflection->GetRepeatedDouble(message, field, i)
                                                  : reflection->GetDouble(message, field);
        if (!std::isfinite(value)) {
          errors->push_back({item, "must be finite, got " + number(value)});
        }
      }
    }
  }
}

}  // namespace

void check_id(const std::string& field, const std::string& id, std::vector<FieldError>* errors) {
  if (const std::string problem = common::id_problem(id); !problem.empty()) {
    errors->push_back({field, problem});
  }
}

void check_sweep_reference(const std::string& field, const std::string& reference,
                           std::vector<FieldError>* errors) {
  if (common::id_problem(reference).empty()) return;
  if (reference.empty()) {
    errors->push_back({field, "is required (a sweep id, an id prefix or a sweep name)"});
  } else if (const std::string problem = common::text_problem(reference, kMaxNameLength);
             !problem.empty()) {
    errors->push_back({field, "is neither a sweep id nor a sweep name: " + problem});
  }
}

std::vector<FieldError> validate_report(const v1::JobReport& report) {
  std::vector<FieldError> errors;
  find_unknown_fields(report, "report", &errors);
  check_id("report.job_id", report.job_id(), &errors);
  check_id("report.lease_id", report.lease_id(), &errors);
  find_non_finite(report, "report", &errors);
  switch (report.body_case()) {
    case v1::JobReport::BODY_NOT_SET:
      errors.push_back({"report.body",
                        "one of heartbeat, cycle, checkpoint, finished, failed, "
                        "release is required"});
      break;
    case v1::JobReport::kCheckpoint:
      if (report.checkpoint().state().empty()) {
        errors.push_back({"report.checkpoint.state", "is empty"});
      }
      break;
    case v1::JobReport::kFinished:
      // Printed in the results' and cycles' build_version column: text, not bytes.
      if (const std::string problem =
              common::text_problem(report.finished().build_version(), kMaxBuildVersionLength);
          !problem.empty()) {
        errors.push_back({"report.finished.build_version", problem});
      }
      break;
    case v1::JobReport::kFailed:
      if (report.failed().reason().empty()) {
        errors.push_back({"report.failed.reason", "is required"});
      }
      break;
    default:
      break;
  }
  return errors;
}

std::string describe(const std::vector<FieldError>& errors) {
  constexpr size_t kShown = 5;
  std::string text;
  for (size_t i = 0; i < errors.size() && i < kShown; ++i) {
    if (i) text += "; ";
    text += errors[i].to_string();
  }
  if (errors.size() > kShown) {
    text += "; and " + std::to_string(errors.size() - kShown) + " more";
  }
  return text;
}

v1::Protocol protocol_as_run(const v1::Protocol& canonical) {
  v1::Protocol protocol = canonical;
  if (!protocol.has_equations()) protocol.set_equations("sllod");
  return protocol;
}

v1::Protocol canonical_protocol(const v1::Protocol& given) {
  const engine::Params defaults;
  const engine::PreparationParams& prep = defaults.preparation;
  // x + 0.0 turns -0.0 into +0.0 and leaves every other value alone.
  auto normal = [](double value) { return value + 0.0; };
  v1::Protocol protocol = given;
  protocol.set_n_particles(given.has_n_particles() ? given.n_particles() : defaults.n_particles);
  protocol.set_phi(given.has_phi() ? given.phi() : defaults.phi);
  protocol.set_omega(given.has_omega() ? given.omega() : defaults.omega);
  protocol.set_dt(given.has_dt() ? given.dt() : defaults.dt);
  protocol.set_cycles(given.has_cycles() ? given.cycles() : defaults.cycles);
  protocol.set_kn(given.has_kn() ? given.kn() : defaults.kn);
  protocol.set_kt(normal(given.has_kt() ? given.kt() : defaults.kt));
  protocol.set_eta_n(normal(given.has_eta_n() ? given.eta_n() : defaults.eta_n));
  protocol.set_eta_t(normal(given.has_eta_t() ? given.eta_t() : defaults.eta_t));
  protocol.set_contact_law(given.has_contact_law() ? given.contact_law()
                                                   : contact_law_name(defaults.contact_law));
  // Equations: "sllod" (the default) is left unset so that hashes of jobs from before the
  // field existed do not change; anything else is kept for the check to judge.
  if (given.has_equations() && given.equations() == "sllod") protocol.clear_equations();
  v1::Preparation* p = protocol.mutable_preparation();
  const v1::Preparation& g = given.preparation();
  p->set_phi_initial(g.has_phi_initial() ? g.phi_initial() : prep.phi_initial);
  p->set_phi_step(g.has_phi_step() ? g.phi_step() : prep.phi_step);
  p->set_steps_per_compression(g.has_steps_per_compression() ? g.steps_per_compression()
                                                             : prep.steps_per_compression);
  p->set_relax_max_steps(g.has_relax_max_steps() ? g.relax_max_steps() : prep.relax_max_steps);
  p->set_relax_temperature(g.has_relax_temperature() ? g.relax_temperature()
                                                     : prep.relax_temperature);
  protocol.set_msd_reference_cycle(given.has_msd_reference_cycle() ? given.msd_reference_cycle()
                                                                   : defaults.msd_reference_cycle);
  protocol.set_trajectory_samples_per_cycle(given.has_trajectory_samples_per_cycle() &&
                                                    !given.trajectory_particles().empty()
                                                ? given.trajectory_samples_per_cycle()
                                                : defaults.trajectory_samples_per_cycle);
  v1::EarlyStop* stop = protocol.mutable_early_stop();
  const v1::EarlyStop& s = given.early_stop();
  const bool stop_given = s.enabled();
  stop->set_dr_tolerance(stop_given && s.has_dr_tolerance() ? s.dr_tolerance()
                                                            : defaults.early_stop.dr_tolerance);
  stop->set_modulus_tolerance(stop_given && s.has_modulus_tolerance()
                                  ? s.modulus_tolerance()
                                  : defaults.early_stop.modulus_tolerance);
  stop->set_consecutive_cycles(stop_given && s.has_consecutive_cycles()
                                   ? s.consecutive_cycles()
                                   : defaults.early_stop.consecutive_cycles);
  // area_tolerance is spelt out only for an early stop that is on: jobs without one keep the
  // hashes they had before the field existed, whatever a client sent in it.
  if (stop_given) {
    stop->set_area_tolerance(s.has_area_tolerance() ? s.area_tolerance()
                                                    : defaults.early_stop.area_tolerance);
  } else {
    stop->clear_area_tolerance();
  }
  // linear_response is spelt out only when on (jobs without it keep their hashes).
  if (!given.linear_response()) protocol.clear_linear_response();
  return protocol;
}

uint64_t sample_seed(const v1::SweepSpec& spec, int sample) {
  return (spec.base_seed() == 0 ? 1 : spec.base_seed()) + static_cast<uint64_t>(sample);
}

std::string canonical_hash(const v1::JobParams& params) {
  std::string bytes;
  {
    google::protobuf::io::StringOutputStream stream(&bytes);
    google::protobuf::io::CodedOutputStream coded(&stream);
    // Deterministic: map and unknown-field order can never change the hash of equal jobs.
    coded.SetSerializationDeterministic(true);
    params.SerializeToCodedStream(&coded);
  }
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_Digest(bytes.data(), bytes.size(), digest, &length, EVP_sha256(), nullptr) != 1) {
    throw std::runtime_error("SHA-256 of job parameters failed");
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex;
  hex.reserve(2 * length);
  for (unsigned int i = 0; i < length; ++i) {
    hex += kHex[digest[i] >> 4];
    hex += kHex[digest[i] & 15];
  }
  return hex;
}

}  // namespace granrheo::server
