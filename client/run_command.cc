// Scaffolding: replaced by the real `granrheo run` (owner: engine CLI).
#include <CLI/CLI.hpp>

#include "client/commands.h"

namespace granrheo::client {
void add_run_command(CLI::App&) {}
}  // namespace granrheo::client
