// A benchmark's command line: the items of a comma-separated flag value ("1000,4000,16000"),
// and the two ways out of parsing with the usage line, a mistake (stderr, exit status 2) and
// --help (stdout, exit status 0).
#pragma once

#include <algorithm>
#include <cstdio>
#include <cstdlib>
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

struct Usage {
  const char* program;
  const char* synopsis;     // the flags with their defaults, one line
  const char* description;  // what --help adds under the usage line
};

[[noreturn]] inline void flag_error(const Usage& usage, const std::string& problem) {
  std::fprintf(stderr, "%s: %s\nusage: %s %s\n", usage.program, problem.c_str(), usage.program,
               usage.synopsis);
  std::exit(2);
}

[[noreturn]] inline void print_help(const Usage& usage) {
  std::printf("usage: %s %s\n%s", usage.program, usage.synopsis, usage.description);
  std::exit(0);
}

}  // namespace granrheo::bench
