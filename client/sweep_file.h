// A sweep as a file: YAML (or JSON, which YAML reads) whose keys are the sweep flags of
// `granrheo submit` without their dashes, and whose values are what the flags take:
//
//   name: friction-scan
//   mu: [0.1, 0.5, 1]          # a grid is a list, or a string "1e-4:1e-1:4"
//   gamma0: "1e-4:1e-1:4"
//   samples: 4
//   N: 1000
//   omega: 1e-4
//   early-stop: true
//   trajectory-particles: [0, 1, 2]
//
// One definition: the keys are the flags' own names, read and written through the options the
// flags registered, so a new flag is a new key with nothing written here.
#pragma once

#include <string>
#include <vector>

namespace CLI {
class Option;
}  // namespace CLI

namespace granrheo::client {

// Sets each of `options` that the command line left unset (count() == 0) from the file at
// `path`: flags override the file. `lists` are the options whose value is one comma-separated
// text (the grids), which a YAML list fills joined by commas. Throws CommandError(kExitUsage)
// naming the file and the key (with the nearest known key for a typo, the line for a YAML
// syntax error) when the file cannot be read, is not a mapping, has a key that is none of
// `options`, or a value its option refuses.
void read_sweep_file(const std::string& path, const std::vector<CLI::Option*>& options,
                     const std::vector<const CLI::Option*>& lists);

// The text of `options`' current values (each option's default_function): YAML with the keys
// in order and `comment` (lines without '#') at its head, or, for `json`, one JSON object
// (which has no comments). Comma-separated values of `lists` (and of multi-value options) are
// written as lists.
std::string write_sweep_file(const std::vector<CLI::Option*>& options,
                             const std::vector<const CLI::Option*>& lists,
                             const std::string& comment, bool json = false);

}  // namespace granrheo::client
