// The flags of a job's protocol, shared by `granrheo run` (one job here) and `granrheo
// submit` / `granrheo local` (a sweep through a server), so that both take the same flags
// with the same names, help and defaults: everything of contract::Params but mu, gamma0 and the
// seed, which each command reads its own way (one value, or a grid and a base seed).
#pragma once

#include <cstdint>
#include <string>

#include "granrheo/contract/params.h"

namespace CLI {
class App;
class Option;
}  // namespace CLI

namespace granrheo::client {

// The protocol flags that take a name rather than a number, as typed.
struct NamedChoices {
  std::string contact_law = "paper";  // --contact
  std::string equations = "sllod";    // --equations
};

// The text of an option's value as a sweep file and --help show it: the shortest text that
// reads back as the same number (CLI11's own conversion keeps 6 digits), "true"/"false".
std::string option_text(double value);
std::string option_text(int64_t value);
std::string option_text(bool value);
inline std::string option_text(int value) { return option_text(int64_t{value}); }
inline std::string option_text(uint64_t value) { return std::to_string(value); }
inline std::string option_text(const std::string& value) { return value; }

// Registers an option bound to `variable` whose default (shown in --help, and what a sweep
// file writes back) is option_text(variable) at the time it is asked.
template <typename T>
CLI::Option* add_exact_option(CLI::App* command, const std::string& name, T& variable,
                              const std::string& help);
// A flag bound to `variable`, its value read back the same way ("true"/"false").
CLI::Option* add_exact_flag(CLI::App* command, const std::string& name, bool& variable,
                            const std::string& help);

// Registers the protocol flags on `command`, bound to `params` (whose values are the defaults
// shown in --help) and to `choices` (the text of --contact and --equations).
void add_protocol_options(CLI::App* command, contract::Params* params, NamedChoices* choices);

// `params` with the contact law and equations of motion that `choices` names. Throws
// CommandError(kExitUsage) naming the flag and its allowed values otherwise.
contract::Params with_choices(contract::Params params, const NamedChoices& choices);

// The flag that sets a field contract::validate() names ("n_particles" -> "--N"), so that an
// error reads as the user typed it.
std::string flag_for_field(const std::string& field);

// Throws CommandError(kExitUsage) listing every field contract::validate_prepared() (for a job
// whose packing the engine prepares: `prepared`) or contract::validate() rejects in `params`,
// one line each, under its flag; returns when there is none.
void check_params(const contract::Params& params, bool prepared = true);

}  // namespace granrheo::client
