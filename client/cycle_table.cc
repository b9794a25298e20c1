#include "client/cycle_table.h"

#include <google/protobuf/descriptor.h>

#include <string>
#include <vector>

#include "granrheo/contract/job_params.h"

namespace granrheo::client {
namespace {

using google::protobuf::FieldDescriptor;

// The text table's columns: a CycleRow field and its heading, in the order shown.
struct TextColumn {
  const char* field;
  const char* heading;
};
constexpr TextColumn kTextColumns[] = {
    {"cycle", "cycle"},
    {"storage_modulus", "G'"},
    {"loss_modulus", "G''"},
    {"loop_area", "A/(g0 d0)^2"},
    {"dr", "dr"},
    {"msd", "MSD"},
    {"work", "work"},
    {"dissipation", "dissipated"},
    {"contacts", "Z"},
    {"sliding_fraction", "sliding"},
    {"pressure", "P"},
    {"kinetic_temperature", "T_K"},
    {"steps", "steps"},
    {"wall_seconds", "wall s"},
};

std::vector<const FieldDescriptor*> all_fields() {
  std::vector<const FieldDescriptor*> fields;
  const auto* descriptor = v1::CycleRow::descriptor();
  for (int i = 0; i < descriptor->field_count(); ++i) fields.push_back(descriptor->field(i));
  return fields;
}

std::string cell(const v1::CycleRow& row, const FieldDescriptor& field, bool readable) {
  const auto* reflection = row.GetReflection();
  if (field.has_presence() && !reflection->HasField(row, &field)) return "";
  switch (field.cpp_type()) {
    case FieldDescriptor::CPPTYPE_INT32:
      return std::to_string(reflection->GetInt32(row, &field));
    case FieldDescriptor::CPPTYPE_INT64:
      return std::to_string(reflection->GetInt64(row, &field));
    case FieldDescriptor::CPPTYPE_DOUBLE: {
      const double value = reflection->GetDouble(row, &field);
      return readable ? format_readable(value) : format_exact(value);
    }
    default:
      return reflection->GetString(row, &field);
  }
}

}  // namespace

Table cycle_table(const google::protobuf::RepeatedPtrField<v1::CycleRow>& rows, bool readable) {
  std::vector<const FieldDescriptor*> fields;
  std::vector<std::string> headings;
  if (readable) {
    for (const TextColumn& column : kTextColumns) {
      fields.push_back(v1::CycleRow::descriptor()->FindFieldByName(column.field));
      headings.push_back(column.heading);
    }
  } else {
    fields = all_fields();
    for (const FieldDescriptor* field : fields) headings.push_back(field->name());
  }
  Table table(headings);
  for (const v1::CycleRow& row : rows) {
    std::vector<std::string> cells;
    for (const FieldDescriptor* field : fields) cells.push_back(cell(row, *field, readable));
    table.add_row(std::move(cells));
  }
  return table;
}

Table with_provenance(const Table& table, const v1::JobParams& job, const std::string& sample,
                      const std::string& build_version) {
  const v1::Protocol& protocol = job.protocol();
  const std::vector<std::pair<const char*, std::string>> provenance{
      {"mu", format_exact(job.mu())},
      {"gamma0", format_exact(job.gamma0())},
      {"sample", sample},
      {"seed", std::to_string(job.seed())},
      {"n_particles", std::to_string(protocol.n_particles())},
      {"phi", format_exact(protocol.phi())},
      {"omega", format_exact(protocol.omega())},
      {"dt", format_exact(protocol.dt())},
      {"cycles", std::to_string(protocol.cycles())},
      {"contact_law", contract::to_string(protocol.contact_law())},
      {"equations", contract::to_string(protocol.equations())},
      {"build_version", build_version},
  };
  std::vector<std::string> columns = table.columns();
  for (const auto& [name, value] : provenance) columns.push_back(name);
  Table out(columns);
  for (std::vector<std::string> cells : table.rows()) {
    for (const auto& [name, value] : provenance) cells.push_back(value);
    out.add_row(std::move(cells));
  }
  return out;
}

nlohmann::json cycle_json(const google::protobuf::RepeatedPtrField<v1::CycleRow>& rows) {
  return cycle_table(rows, /*readable=*/false).to_json();
}

}  // namespace granrheo::client
