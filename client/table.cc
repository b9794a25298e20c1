#include "client/table.h"

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <nlohmann/json.hpp>
#include <ostream>
#include <set>
#include <stdexcept>

#include "common/text.h"

namespace granrheo::client {
namespace {

bool parse_number(const std::string& text, double* value) {
  if (text.empty()) return false;
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, *value);
  return ec == std::errc() && ptr == end;
}

// Whole numbers as JSON integers ("cycle": 1, not 1.0): an optional '-' and digits that fit
// in 64 bits. "-0" stays a double (it is how format_exact writes -0.0).
bool parse_integer(const std::string& text, int64_t* value) {
  if (text.empty() || text == "-0") return false;
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, *value);
  return ec == std::errc() && ptr == end;
}

bool looks_numeric(const std::string& text) {
  double value;
  return parse_number(text, &value);
}

// RFC 4180 quoting of the escaped cell (common::escape_text: no control character reaches
// the terminal or the file).
std::string csv_quote(const std::string& text) {
  const std::string cell = common::escape_text(text);
  if (cell.find_first_of(",\"\n\r") == std::string::npos) return cell;
  std::string quoted = "\"";
  for (char c : cell) {
    if (c == '"') quoted += '"';
    quoted += c;
  }
  return quoted + "\"";
}

}  // namespace

void Table::add_row(std::vector<std::string> cells) {
  if (cells.size() != columns_.size()) {
    throw std::invalid_argument("table row has " + std::to_string(cells.size()) +
                                " cells, expected " + std::to_string(columns_.size()));
  }
  rows_.push_back(std::move(cells));
}

void Table::write_text(std::ostream& out) const {
  // Cells come from the server (a sweep's name, a worker's error): escaped, so that a stored
  // control character cannot move the cursor or start a line; widths count characters.
  std::vector<std::vector<std::string>> rows;
  for (const auto& row : rows_) {
    std::vector<std::string>& escaped = rows.emplace_back();
    for (const std::string& cell : row) escaped.push_back(common::escape_text(cell));
  }
  const auto characters = [](const std::string& text) {
    return common::utf8_length(text).value_or(text.size());
  };
  std::vector<size_t> width(columns_.size());
  for (size_t c = 0; c < columns_.size(); ++c) {
    width[c] = characters(columns_[c]);
    for (const auto& row : rows) width[c] = std::max(width[c], characters(row[c]));
  }
  auto write_cells = [&](const std::vector<std::string>& cells, bool header) {
    for (size_t c = 0; c < cells.size(); ++c) {
      const std::string& cell = cells[c].empty() && !header ? std::string("-") : cells[c];
      const size_t pad = width[c] - std::min(width[c], characters(cell));
      if (c > 0) out << "  ";
      if (!header && looks_numeric(cell)) {
        out << std::string(pad, ' ') << cell;
      } else {
        out << cell << std::string(c + 1 == cells.size() ? 0 : pad, ' ');
      }
    }
    out << '\n';
  };
  write_cells(columns_, true);
  size_t total = 0;
  for (size_t c = 0; c < width.size(); ++c) total += width[c] + (c > 0 ? 2 : 0);
  out << std::string(total, '-') << '\n';
  for (const auto& row : rows) write_cells(row, false);
}

void Table::write_csv(std::ostream& out) const {
  for (size_t c = 0; c < columns_.size(); ++c) out << (c ? "," : "") << csv_quote(columns_[c]);
  out << '\n';
  for (const auto& row : rows_) {
    for (size_t c = 0; c < row.size(); ++c) out << (c ? "," : "") << csv_quote(row[c]);
    out << '\n';
  }
}

nlohmann::json json_value(const std::string& cell) {
  int64_t integer;
  double number;
  if (cell.empty()) return nullptr;
  if (parse_integer(cell, &integer)) return integer;
  if (parse_number(cell, &number)) return number;
  if (cell == "true" || cell == "false") return cell == "true";
  return cell;
}

bool is_text_column(const std::string& column) {
  static const std::set<std::string> kText = {"sweep_id", "name",  "worker", "job_ids",
                                              "state",    "phase", "error",  "build_version"};
  return kText.count(column) > 0;
}

nlohmann::json Table::to_json() const {
  nlohmann::json array = nlohmann::json::array();
  std::vector<bool> text(columns_.size());
  for (size_t c = 0; c < columns_.size(); ++c) text[c] = is_text_column(columns_[c]);
  for (const auto& row : rows_) {
    nlohmann::json object = nlohmann::json::object();
    for (size_t c = 0; c < row.size(); ++c) {
      object[columns_[c]] =
          text[c] && !row[c].empty() ? nlohmann::json(row[c]) : json_value(row[c]);
    }
    array.push_back(std::move(object));
  }
  return array;
}

void Table::write_json(std::ostream& out) const {
  const nlohmann::json array = to_json();
  // ASCII only (\uXXXX for the rest, exact for any JSON reader): no control character of a
  // stored name reaches the terminal; bytes that are not UTF-8 become U+FFFD, not an abort.
  out << array.dump(2, ' ', true, nlohmann::json::error_handler_t::replace) << '\n';
}

std::string format_exact(double value) { return common::shortest_round_trip(value); }

std::string format_readable(double value, int significant) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*g", significant, value);
  return buffer;
}

std::string format_utc_time(int64_t unix_ms) {
  if (unix_ms == 0) return "";
  const int64_t seconds = unix_ms >= 0 ? unix_ms / 1000 : (unix_ms - 999) / 1000;
  const std::time_t time = static_cast<std::time_t>(seconds);
  std::tm utc{};
  if (!gmtime_r(&time, &utc)) return "";
  char buffer[64];
  const size_t length = std::strftime(buffer, sizeof buffer, "%Y-%m-%dT%H:%M:%S", &utc);
  std::snprintf(buffer + length, sizeof buffer - length, ".%03dZ",
                static_cast<int>(unix_ms - seconds * 1000));
  return buffer;
}

}  // namespace granrheo::client
