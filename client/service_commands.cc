// Scaffolding: replaced by the real service subcommands (owner: service CLI).
#include <CLI/CLI.hpp>

#include "client/commands.h"

namespace granrheo::client {
void add_service_commands(CLI::App&) {}
}  // namespace granrheo::client
