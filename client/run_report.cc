#include "client/run_report.h"

#include <cctype>
#include <cmath>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "client/cycle_table.h"
#include "client/table.h"
#include "common/version.h"
#include "granrheo/contract/job_params.h"
#include "worker/job_report.h"

namespace granrheo::client {
namespace {

using engine::CycleObservables;

// The job's cycles as the service stores them: through the worker's own translation, so that
// `granrheo run` and `granrheo cycles` write one record with one writer (client/cycle_table.h).
google::protobuf::RepeatedPtrField<v1::CycleRow> cycle_rows(const engine::JobResult& result) {
  google::protobuf::RepeatedPtrField<v1::CycleRow> rows;
  for (const CycleObservables& cycle : result.cycles) *rows.Add() = worker::to_cycle_row(cycle);
  return rows;
}

nlohmann::json optional_number(const std::optional<double>& value) {
  return value ? nlohmann::json(*value) : nlohmann::json(nullptr);
}

double particle_steps_per_second(const contract::Params& params, const engine::JobResult& result) {
  return result.steps_per_second * params.n_particles;
}

}  // namespace

namespace {

// An enum value as the CLI spells it: its name without the enum's prefix, in lower case
// (CONTACT_LAW_PAPER of ContactLaw is "paper").
std::string enum_text(const google::protobuf::EnumValueDescriptor* value) {
  std::string prefix;
  for (char c : value->type()->name()) {
    if (std::isupper(static_cast<unsigned char>(c)) && !prefix.empty()) prefix += '_';
    prefix += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  }
  std::string name = value->name();
  if (name.rfind(prefix + "_", 0) == 0) name = name.substr(prefix.size() + 1);
  for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return name;
}

// Every field of `message` through its descriptor (numbers as numbers, enums as the CLI spells
// them, messages as objects), so that a new protocol field appears here with nothing to add.
nlohmann::json message_json(const google::protobuf::Message& message) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Descriptor* descriptor = message.GetDescriptor();
  const google::protobuf::Reflection* reflection = message.GetReflection();
  nlohmann::json object = nlohmann::json::object();
  for (int f = 0; f < descriptor->field_count(); ++f) {
    const FieldDescriptor* field = descriptor->field(f);
    const auto value = [&](int index) -> nlohmann::json {
      const bool repeated = index >= 0;
      switch (field->cpp_type()) {
        case FieldDescriptor::CPPTYPE_INT32:
          return repeated ? reflection->GetRepeatedInt32(message, field, index)
                          : reflection->GetInt32(message, field);
        case FieldDescriptor::CPPTYPE_INT64:
          return repeated ? reflection->GetRepeatedInt64(message, field, index)
                          : reflection->GetInt64(message, field);
        case FieldDescriptor::CPPTYPE_UINT32:
          return repeated ? reflection->GetRepeatedUInt32(message, field, index)
                          : reflection->GetUInt32(message, field);
        case FieldDescriptor::CPPTYPE_UINT64:
          return repeated ? reflection->GetRepeatedUInt64(message, field, index)
                          : reflection->GetUInt64(message, field);
        case FieldDescriptor::CPPTYPE_DOUBLE:
          return repeated ? reflection->GetRepeatedDouble(message, field, index)
                          : reflection->GetDouble(message, field);
        case FieldDescriptor::CPPTYPE_FLOAT:
          return repeated ? reflection->GetRepeatedFloat(message, field, index)
                          : reflection->GetFloat(message, field);
        case FieldDescriptor::CPPTYPE_BOOL:
          return repeated ? reflection->GetRepeatedBool(message, field, index)
                          : reflection->GetBool(message, field);
        case FieldDescriptor::CPPTYPE_ENUM:
          return enum_text(repeated ? reflection->GetRepeatedEnum(message, field, index)
                                    : reflection->GetEnum(message, field));
        case FieldDescriptor::CPPTYPE_STRING:
          return repeated ? reflection->GetRepeatedString(message, field, index)
                          : reflection->GetString(message, field);
        case FieldDescriptor::CPPTYPE_MESSAGE:
          return message_json(repeated ? reflection->GetRepeatedMessage(message, field, index)
                                       : reflection->GetMessage(message, field));
      }
      return nullptr;
    };
    if (field->is_repeated()) {
      nlohmann::json list = nlohmann::json::array();
      for (int i = 0; i < reflection->FieldSize(message, field); ++i) list.push_back(value(i));
      object[field->name()] = std::move(list);
    } else {
      object[field->name()] = value(-1);
    }
  }
  return object;
}

}  // namespace

nlohmann::json params_to_json(const contract::Params& params) {
  // The job as the service stores it, with the protocol's fields at the top level beside mu,
  // gamma0 and the seed.
  const v1::JobParams job = contract::to_job_params(params);
  nlohmann::json json = message_json(job.protocol());
  json["mu"] = job.mu();
  json["gamma0"] = job.gamma0();
  json["seed"] = job.seed();
  return json;
}

nlohmann::json linear_response_to_json(const engine::LinearResponse& r) {
  return {{"storage_modulus", r.storage_modulus},
          {"affine_modulus", r.affine_modulus},
          {"nonaffine_correction", r.nonaffine_correction},
          {"pressure", r.pressure},
          {"contacts", r.contacts},
          {"sliding_contacts", r.sliding_contacts},
          {"rattlers", r.rattlers},
          {"removed_translations", r.removed_translations},
          {"degrees_of_freedom", r.degrees_of_freedom},
          {"symmetric", r.symmetric},
          {"solver_residual", r.solver_residual},
          {"wall_seconds", r.wall_seconds},
          {"relaxation",
           {{"ran", r.relaxation.ran},
            {"residual_before", r.relaxation.residual_before},
            {"residual_after", r.relaxation.residual_after},
            {"max_displacement", r.relaxation.max_displacement},
            {"steps", r.relaxation.steps},
            {"wall_seconds", r.relaxation.wall_seconds}}}};
}

nlohmann::json result_to_json(const contract::Params& params, const engine::JobResult& result) {
  nlohmann::json trajectories = nlohmann::json::array();
  for (const engine::Trajectory& trajectory : result.trajectories) {
    nlohmann::json t = nlohmann::json::array(), x = nlohmann::json::array(),
                   y = nlohmann::json::array();
    for (const engine::TrajectorySample& sample : trajectory.samples) {
      t.push_back(sample.t);
      x.push_back(sample.x);
      y.push_back(sample.y);
    }
    trajectories.push_back({{"particle", trajectory.particle}, {"t", t}, {"x", x}, {"y", y}});
  }
  nlohmann::json out = {
      {"params", params_to_json(params)},
      // The build that computed it, as the service's results and cycles name theirs.
      {"build_version", common::version()},
      {"cycles", cycle_json(cycle_rows(result))},
      {"storage_modulus", result.storage_modulus},
      {"loss_modulus", result.loss_modulus},
      {"loop_area", result.loop_area},
      {"diffusion", optional_number(result.diffusion)},
      {"reversible", result.reversible},
      {"phase", contract::to_string(engine::phase_verdict(result))},
      {"dr_over_gamma0", result.dr_over_gamma0},
      {"early_stopped", result.early_stopped},
      {"cycles_saved", result.cycles_saved},
      {"steps", result.steps},
      {"wall_seconds", result.wall_seconds},
      {"steps_per_second", result.steps_per_second},
      {"particle_steps_per_second", particle_steps_per_second(params, result)},
      {"dt_effective", result.dt_effective},
      {"trajectories", trajectories},
  };
  if (result.linear_response) {
    nlohmann::json& linear = out["linear_response"] =
        linear_response_to_json(*result.linear_response);
    // G' of the last cycle over the packing's exact G'_0.
    linear["storage_ratio"] = result.storage_modulus / result.linear_response->storage_modulus;
  }
  return out;
}

void write_result_text(std::ostream& out, const contract::Params& params,
                       const engine::JobResult& result) {
  const Table table = cycle_table(cycle_rows(result), /*readable=*/true);
  table.write_text(out);

  auto line = [&](const std::string& name, const std::string& value) {
    out << name << std::string(name.size() < 26 ? 26 - name.size() : 1, ' ') << value << '\n';
  };
  out << '\n';
  line("G' (last cycle)", format_readable(result.storage_modulus, 7) + " kn");
  line("G'' (last cycle)", format_readable(result.loss_modulus, 7) + " kn");
  line("A/(gamma0 d0)^2", format_readable(result.loop_area, 7));
  if (result.linear_response) {
    const engine::LinearResponse& linear = *result.linear_response;
    line("G'_0 (linear response)", format_readable(linear.storage_modulus, 7) + " kn (" +
                                       std::to_string(linear.contacts) + " contacts, " +
                                       std::to_string(linear.sliding_contacts) + " sliding, " +
                                       std::to_string(linear.rattlers) + " rattlers removed)");
    line("G'/G'_0 (last cycle)",
         format_readable(result.storage_modulus / linear.storage_modulus, 7));
  }
  line("dr/gamma0 (last cycle)", format_readable(result.dr_over_gamma0) + " d0");
  line("D", result.diffusion ? format_readable(*result.diffusion) + " d0^2 per cycle"
                             : std::string("- (needs MSD up to 100 cycles past --msd-reference)"));
  const contract::Verdict verdict = engine::phase_verdict(result);
  line("phase", std::string(contract::to_string(verdict)) +
                    (verdict == contract::Verdict::kUnknown
                         ? " (D needs --cycles >= --msd-reference + 100; dr alone cannot tell a "
                           "periodic state from a transient)"
                         : " (reversible: dr/gamma0 < 0.01 d0 and D < 1e-5)"));
  if (result.early_stopped) {
    line("early stop",
         "periodic state reached; " + std::to_string(result.cycles_saved) + " cycles not run");
  }
  line("steps",
       std::to_string(result.steps) + " (dt_eff " + format_readable(result.dt_effective, 10) + ")");
  line("wall time", format_readable(result.wall_seconds, 4) + " s");
  line("speed", format_readable(result.steps_per_second, 4) + " steps/s, " +
                    format_readable(particle_steps_per_second(params, result), 4) +
                    " particle-steps/s");
  for (const engine::Trajectory& trajectory : result.trajectories) {
    line("trajectory of particle " + std::to_string(trajectory.particle),
         std::to_string(trajectory.samples.size()) + " samples (x~, y~ in --format json)");
  }
}

void write_result_csv(std::ostream& out, const contract::Params& params,
                      const engine::JobResult& result) {
  const v1::JobParams job = contract::to_job_params(params);
  // No sample: a run is one job, not a sweep's.
  with_provenance(cycle_table(cycle_rows(result), /*readable=*/false), job, "", common::version())
      .write_csv(out);
}

}  // namespace granrheo::client
