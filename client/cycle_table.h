// The per-cycle record as people and scripts read it, written once for `granrheo run`,
// `granrheo cycles` and the dashboard: every field of v1::CycleRow in its declared order
// (proto/granrheo.proto; the store's `cycles` columns come from the same descriptor, and the
// worker and `granrheo run` fill the record through the one worker::to_cycle_row), so a field
// added to CycleRow reaches every CSV and JSON with no edit here. The text table shows the
// fields a reader needs first, under short headings.
#pragma once

#include <google/protobuf/repeated_ptr_field.h>

#include <nlohmann/json.hpp>

#include "client/table.h"
#include "granrheo.pb.h"

namespace granrheo::client {

// One row per cycle. `readable`: the text table's columns (short headings, readable
// numbers); else every field under its own name, numbers in shortest round-trip text, an
// unset optional field (msd before the reference cycle) empty.
Table cycle_table(const google::protobuf::RepeatedPtrField<v1::CycleRow>& rows, bool readable);

// The rows as a JSON array of objects, typed as the tables type their cells.
nlohmann::json cycle_json(const google::protobuf::RepeatedPtrField<v1::CycleRow>& rows);

}  // namespace granrheo::client
