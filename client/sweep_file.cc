#include "client/sweep_file.h"

#include <yaml-cpp/yaml.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <sstream>

#include "client/commands.h"
#include "client/did_you_mean.h"
#include "client/table.h"

namespace granrheo::client {
namespace {

// The key of an option in a sweep file: its first long name ("--eta-n" -> "eta-n").
std::string key_of(const CLI::Option& option) { return option.get_lnames().front(); }

bool contains(const std::vector<const CLI::Option*>& options, const CLI::Option* option) {
  return std::find(options.begin(), options.end(), option) != options.end();
}

// A value's items when it is written as a list: comma separated, none for "".
std::vector<std::string> split_items(const std::string& text) {
  std::vector<std::string> items;
  std::size_t begin = 0;
  while (!text.empty()) {
    const std::size_t comma = text.find(',', begin);
    items.push_back(text.substr(begin, comma - begin));
    if (comma == std::string::npos) break;
    begin = comma + 1;
  }
  return items;
}

// The results `node` gives `option`: one text, or for a list, one text joined by commas (a
// grid) or one result per item (a multi-value option). Throws std::invalid_argument saying
// what the key needs.
std::vector<std::string> results_of(const YAML::Node& node, const CLI::Option& option,
                                    bool joined) {
  if (node.IsScalar()) return {node.Scalar()};
  if (!node.IsSequence()) {
    throw std::invalid_argument(node.IsNull() ? "has no value"
                                              : "must be a value or a list of values");
  }
  const bool many = joined || option.get_items_expected_max() > 1;
  if (!many) throw std::invalid_argument("takes one value, not a list");
  std::vector<std::string> items;
  for (const YAML::Node& item : node) {
    if (!item.IsScalar()) throw std::invalid_argument("a list of values, not of lists or keys");
    items.push_back(item.Scalar());
  }
  if (!joined) return items;
  std::string text;
  for (const std::string& item : items) text += (text.empty() ? "" : ",") + item;
  return {text};
}

}  // namespace

void read_sweep_file(const std::string& path, const std::vector<CLI::Option*>& options,
                     const std::vector<const CLI::Option*>& lists) {
  const std::string where = "--file " + path;
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    throw CommandError(kExitUsage, where + ": cannot be read (no such file, or no permission)");
  } catch (const YAML::ParserException& error) {
    throw CommandError(kExitUsage, where + ": line " + std::to_string(error.mark.line + 1) +
                                       ": not YAML: " + error.msg);
  }
  if (!root.IsMap()) {
    throw CommandError(kExitUsage, where +
                                       ": must be a mapping of sweep flags to values "
                                       "(mu: [0.1, 0.5] ...), not a list or a value");
  }
  std::vector<std::string> keys;
  for (const CLI::Option* option : options) keys.push_back(key_of(*option));
  for (const auto& entry : root) {
    const std::string key = entry.first.IsScalar() ? entry.first.Scalar() : "";
    const std::string line = "line " + std::to_string(entry.first.Mark().line + 1) + ": ";
    const auto found = std::find(keys.begin(), keys.end(), key);
    if (found == keys.end()) {
      throw CommandError(kExitUsage, where + ": " + line + "unknown key '" + key + "'" +
                                         did_you_mean(key, keys) +
                                         " (the keys are the sweep flags of `granrheo submit "
                                         "--help` without their dashes)");
    }
    CLI::Option* option = options[found - keys.begin()];
    if (option->count() > 0) continue;  // the command line's flag wins
    try {
      option->add_result(results_of(entry.second, *option, contains(lists, option)));
      option->run_callback();
    } catch (const std::invalid_argument& error) {
      throw CommandError(kExitUsage, where + ": " + line + key + ": " + error.what());
    } catch (const CLI::Error& error) {
      throw CommandError(kExitUsage, where + ": " + line + key + ": " + error.what());
    }
  }
}

std::string write_sweep_file(const std::vector<CLI::Option*>& options,
                             const std::vector<const CLI::Option*>& lists,
                             const std::string& comment, bool json) {
  if (json) {
    nlohmann::json object = nlohmann::json::object();
    for (CLI::Option* option : options) {
      option->capture_default_str();
      const std::string value = option->get_default_str();
      nlohmann::json& entry = object[key_of(*option)];
      if (contains(lists, option) || option->get_items_expected_max() > 1) {
        entry = nlohmann::json::array();
        for (const std::string& item : split_items(value)) entry.push_back(json_value(item));
      } else {
        entry = value.empty() ? nlohmann::json("") : json_value(value);
      }
    }
    return object.dump(2, ' ', true, nlohmann::json::error_handler_t::replace) + "\n";
  }
  YAML::Emitter out;
  out << YAML::BeginMap;
  for (CLI::Option* option : options) {
    option->capture_default_str();
    const std::string value = option->get_default_str();
    out << YAML::Key << key_of(*option) << YAML::Value;
    if (contains(lists, option) || option->get_items_expected_max() > 1) {
      out << YAML::Flow << YAML::BeginSeq;
      for (const std::string& item : split_items(value)) out << item;
      out << YAML::EndSeq;
    } else if (option->get_type_size_max() > 0 && value.empty()) {
      out << YAML::DoubleQuoted << value;  // an empty text, not a missing value
    } else {
      out << value;
    }
  }
  out << YAML::EndMap;
  std::ostringstream text;
  std::istringstream lines(comment);
  for (std::string line; std::getline(lines, line);) text << "# " << line << "\n";
  text << out.c_str() << "\n";
  return text.str();
}

}  // namespace granrheo::client
