#include "server/validation.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <openssl/evp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <set>
#include <stdexcept>
#include <tuple>

#include "common/message_limits.h"
#include "common/text.h"
#include "granrheo/contract/job_params.h"

namespace granrheo::server {

namespace {

std::string number(double value) { return contract::format_number(value); }

std::string number(int64_t value) { return std::to_string(value); }

// Collects errors for one message, each field named under `prefix`.
class Checker {
 public:
  Checker(std::vector<FieldError>* errors, std::string prefix)
      : errors_(errors), prefix_(std::move(prefix)) {}

  void fail(const std::string& field, const std::string& message) {
    errors_->push_back({prefix_ + field, message});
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

// The trajectories a finished job's summary carries must fit one message: a cap of the
// service, not of the engine.
void check_trajectory_message(const v1::Protocol& protocol, Checker& check) {
  const int particles = protocol.trajectory_particles_size();
  if (particles == 0 || common::fits_in_a_message(common::trajectory_bytes(
                            particles, protocol.trajectory_samples_per_cycle()))) {
    return;
  }
  const double largest =
      ((common::kMaxMessageBytes - common::kMessageOverheadBytes) / static_cast<double>(particles) -
       16.0) /
      58.0;
  check.fail("protocol.trajectory_samples_per_cycle",
             "must be <= " + number(static_cast<int64_t>(largest)) + " with " +
                 number(int64_t{particles}) +
                 " trajectory particles (their two cycles of samples must fit the summary's " +
                 number(int64_t{common::kMaxMessageBytes}) + "-byte message), got " +
                 number(int64_t{protocol.trajectory_samples_per_cycle()}));
}

// A grid list: non-empty (unless `may_be_empty`), bounded length, no value twice (a repeated
// value would make one grid point two rows of the same job). Its values' ranges are the
// contract's, judged job by job (check_jobs).
bool check_list(const std::string& field, const google::protobuf::RepeatedField<double>& values,
                bool may_be_empty, Checker& check) {
  const size_t errors_before = check.count();
  if (values.empty()) {
    if (!may_be_empty) check.fail(field, "must list at least one value");
    return check.count() == errors_before;
  }
  if (values.size() > kMaxGridValues) {
    check.fail(field, "at most " + number(int64_t{kMaxGridValues}) + " values, got " +
                          number(int64_t{values.size()}));
    return false;
  }
  std::set<double> seen;
  for (int i = 0; i < values.size(); ++i) {
    // +0.0 and -0.0 compare equal, so they count as one value.
    if (std::isfinite(values[i]) && !seen.insert(values[i]).second) {
      check.fail(field + "[" + std::to_string(i) + "]", "duplicate value " + number(values[i]));
    }
  }
  return check.count() == errors_before;
}

// Where a sweep sets what the contract names `field` (Params' spelling, "gamma0",
// "preparation.phi_step"), for the job at list positions o, p, m, g.
std::string sweep_field(const v1::SweepSpec& spec, const std::string& field, int o, int p, int m,
                        int g) {
  if (field == "mu") return "spec.mu[" + std::to_string(m) + "]";
  if (field == "gamma0") return "spec.gamma0[" + std::to_string(g) + "]";
  if (field == "seed") return "spec.base_seed";
  if (field == "omega" && !spec.omega().empty()) return "spec.omega[" + std::to_string(o) + "]";
  if (field == "phi" && !spec.phi().empty()) return "spec.phi[" + std::to_string(p) + "]";
  return "spec.protocol." + field;
}

// Every job of the sweep through contract::validate_job(), the check a worker's job goes
// through, so that the server accepts exactly what the engine will run. The samples of a grid
// point differ in their seed only, which no bound reads, so one sample stands for all. An
// error is reported once, named where the sweep sets the field.
void check_jobs(const v1::SweepSpec& spec, std::vector<FieldError>& errors) {
  const std::vector<double> omegas = sweep_omegas(spec), phis = sweep_phis(spec);
  std::set<std::pair<std::string, std::string>> seen;
  for (size_t o = 0; o < omegas.size(); ++o) {
    for (size_t p = 0; p < phis.size(); ++p) {
      for (int m = 0; m < spec.mu_size(); ++m) {
        for (int g = 0; g < spec.gamma0_size(); ++g) {
          const v1::JobParams job =
              sweep_job(spec, omegas[o], phis[p], spec.mu(m), spec.gamma0(g), sample_seed(spec, 0));
          for (const contract::FieldError& error : contract::validate_job(job)) {
            FieldError named{
                sweep_field(spec, error.field, static_cast<int>(o), static_cast<int>(p), m, g),
                error.message};
            if (seen.insert({named.field, named.message}).second) errors.push_back(named);
          }
        }
      }
    }
  }
}

}  // namespace

std::vector<double> sweep_omegas(const v1::SweepSpec& spec) {
  if (!spec.omega().empty()) return {spec.omega().begin(), spec.omega().end()};
  return {contract::canonical_protocol(spec.protocol()).omega()};
}

std::vector<double> sweep_phis(const v1::SweepSpec& spec) {
  if (!spec.phi().empty()) return {spec.phi().begin(), spec.phi().end()};
  return {contract::canonical_protocol(spec.protocol()).phi()};
}

v1::JobParams sweep_job(const v1::SweepSpec& spec, double omega, double phi, double mu,
                        double gamma0, uint64_t seed) {
  contract::Params params;
  contract::apply_protocol(spec.protocol(), &params);
  params.omega = omega;
  params.phi = phi;
  params.mu = mu;
  params.gamma0 = gamma0;
  params.seed = seed;
  return contract::to_job_params(params);
}

std::vector<ExpandedJob> expand_sweep(const v1::SweepSpec& spec) {
  std::vector<ExpandedJob> jobs;
  for (double omega : sweep_omegas(spec)) {
    for (double phi : sweep_phis(spec)) {
      for (double mu : spec.mu()) {
        for (double gamma0 : spec.gamma0()) {
          for (int sample = 0; sample < spec.samples(); ++sample) {
            jobs.push_back({omega, phi, mu, gamma0, sample,
                            sweep_job(spec, omega, phi, mu, gamma0, sample_seed(spec, sample))});
          }
        }
      }
    }
  }
  return jobs;
}

std::vector<FieldError> validate_submit(const v1::SubmitRequest& request) {
  std::vector<FieldError> errors;
  contract::find_unknown_fields(request, "", "request", &errors);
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
  bool lists_ok = true;
  for (const auto& [field, values, has_protocol_value] :
       {std::tuple{"omega", &spec.omega(), spec.protocol().has_omega()},
        std::tuple{"phi", &spec.phi(), spec.protocol().has_phi()}}) {
    if (!values->empty() && has_protocol_value) {
      check.fail(field, std::string("give ") + field + " either as this list or as protocol." +
                            field + ", not both");
      lists_ok = false;
    }
    lists_ok = check_list(field, *values, true, check) && lists_ok;
  }
  lists_ok = check_list("mu", spec.mu(), false, check) && lists_ok;
  lists_ok = check_list("gamma0", spec.gamma0(), false, check) && lists_ok;
  // The contract's enum values first: a job cannot be formed from a protocol it cannot read.
  contract::Params scratch;
  std::vector<contract::FieldError> unread = contract::apply_protocol(spec.protocol(), &scratch);
  for (const contract::FieldError& error : unread)
    check.fail("protocol." + error.field, error.message);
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
  if (lists_ok && unread.empty() && jobs <= kMaxJobsPerSweep) {
    check_trajectory_message(contract::canonical_protocol(spec.protocol()), check);
    check_jobs(spec, errors);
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
  contract::find_unknown_fields(report, "report", "report", &errors);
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
