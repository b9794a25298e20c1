// The per-cycle record as people and scripts read it, written once for `granrheo run`,
// `granrheo cycles` and the dashboard: every field of v1::CycleRow in its declared order
// (proto/granrheo.proto; the store's `cycles` columns come from the same descriptor, and the
// worker and `granrheo run` fill the record through the one worker::to_cycle_row), so a field
// added to CycleRow reaches every CSV and JSON with no edit here. The text table shows the
// fields a reader needs first, under short headings.
#pragma once

#include <google/protobuf/repeated_ptr_field.h>

#include <nlohmann/json.hpp>
#include <string>

#include "client/table.h"
#include "granrheo.pb.h"

namespace granrheo::client {

// One row per cycle. `readable`: the text table's columns (short headings, readable
// numbers); else every field under its own name, numbers in shortest round-trip text, an
// unset optional field (msd before the reference cycle) empty.
Table cycle_table(const google::protobuf::RepeatedPtrField<v1::CycleRow>& rows, bool readable);

// `table` (cycle_table's CSV/JSON form) with the job's provenance after its columns, the same
// in every row: mu, gamma0, sample, seed, n_particles, phi, omega, dt, cycles, contact_law,
// equations, build_version (`sample` and `build_version` as given: empty when the job has
// none, as `granrheo run` has no sample).
Table with_provenance(const Table& table, const v1::JobParams& job, const std::string& sample,
                      const std::string& build_version);

// The rows as a JSON array of objects, typed as the tables type their cells.
nlohmann::json cycle_json(const google::protobuf::RepeatedPtrField<v1::CycleRow>& rows);

}  // namespace granrheo::client
