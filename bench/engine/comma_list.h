// The items of a comma-separated flag value ("1000,4000,16000"), for the benchmarks' flags.
#pragma once

#include <algorithm>
#include <string>
#include <vector>

namespace granrheo::bench {

inline std::vector<std::string> comma_list(const std::string& value) {
  std::vector<std::string> parts;
  size_t start = 0;
  while (start <= value.size()) {
    const size_t comma = std::min(value.find(',', start), value.size());
    parts.push_back(value.substr(start, comma - start));
    start = comma + 1;
  }
  return parts;
}

}  // namespace granrheo::bench
