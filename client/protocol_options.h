// The flags of a job's protocol, shared by `granrheo run` (one job here) and `granrheo
// submit` / `granrheo local` (a sweep through a server), so that both take the same flags
// with the same names, help and defaults: everything of engine::Params but mu, gamma0 and the
// seed, which each command reads its own way (one value, or a grid and a base seed).
#pragma once

#include <string>

#include "granrheo/engine/params.h"

namespace CLI {
class App;
}

namespace granrheo::client {

// The protocol flags that take a name rather than a number, as typed.
struct NamedChoices {
  std::string contact_law = "paper";  // --contact
  std::string equations = "sllod";    // --equations
};

// Registers the protocol flags on `command`, bound to `params` (whose values are the defaults
// shown in --help) and to `choices` (the text of --contact and --equations).
void add_protocol_options(CLI::App* command, engine::Params* params, NamedChoices* choices);

// `params` with the contact law and equations of motion that `choices` names. Throws
// CommandError(kExitUsage) naming the flag and its allowed values otherwise.
engine::Params with_choices(engine::Params params, const NamedChoices& choices);

// The flag that sets a field engine::validate() names ("n_particles" -> "--N"), so that an
// error reads as the user typed it.
std::string flag_for_field(const std::string& field);

// Throws CommandError(kExitUsage) listing every field engine::validate() rejects in
// `params`, one line each, under its flag; returns when there is none.
void check_params(const engine::Params& params);

}  // namespace granrheo::client
