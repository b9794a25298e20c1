// Tables for people and for scripts: one Table, written as aligned text (numbers right
// aligned, a header rule), as CSV (RFC 4180 quoting), or as a JSON array of objects.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace granrheo::client {

class Table {
 public:
  explicit Table(std::vector<std::string> columns) : columns_(std::move(columns)) {}
  // REQUIRES: cells.size() == number of columns. Cells are already formatted text; a cell
  // that is empty means "no value" (null in JSON).
  void add_row(std::vector<std::string> cells);

  void write_text(std::ostream& out) const;
  void write_csv(std::ostream& out) const;
  // Each cell as json_value(): numbers as JSON numbers (whole numbers as integers: "cycle": 1,
  // not 1.0), "true" / "false" as booleans, empty cells as null, others as strings; a cell of a
  // text column (is_text_column) is always a string (or null), so that an id or a name that
  // happens to read as a number ("8123456789012345", a sweep named "2024") keeps its type.
  void write_json(std::ostream& out) const;
  // The array write_json writes.
  nlohmann::json to_json() const;

  const std::vector<std::string>& columns() const { return columns_; }
  const std::vector<std::vector<std::string>>& rows() const { return rows_; }

 private:
  std::vector<std::string> columns_;
  std::vector<std::vector<std::string>> rows_;
};

// A cell as JSON: null when empty, an integer or number when it parses fully as one,
// true/false, else the text.
nlohmann::json json_value(const std::string& cell);

// The columns of the CLI's tables that hold ids, names and other free text, whatever their
// characters: sweep_id, name, worker, job_ids, state, phase, error, build_version.
bool is_text_column(const std::string& column);

// The shortest text that reads back as the same double (std::to_chars: 0.1, not
// 0.10000000000000001), for CSV/JSON.
std::string format_exact(double value);
// A readable fixed number of significant digits, for text tables.
std::string format_readable(double value, int significant = 5);
// UTC ISO-8601 with milliseconds ("2026-12-16T20:37:22.123Z") of a Unix time in ms; "" for 0
// (no time stored).
std::string format_utc_time(int64_t unix_ms);

}  // namespace granrheo::client
