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

// Registers the protocol flags on `command`, bound to `params` (whose values are the defaults
// shown in --help) and to `contact_law` (the text of --contact).
void add_protocol_options(CLI::App* command, engine::Params* params, std::string* contact_law);

// `params` with the contact law that `contact_law` names. Throws CommandError(kExitUsage)
// naming --contact and the allowed values otherwise.
engine::Params with_contact_law(engine::Params params, const std::string& contact_law);

}  // namespace granrheo::client
