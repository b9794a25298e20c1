// The granrheo CLI's subcommands. Each part of the CLI registers its subcommands on the one
// CLI::App that main.cc owns; a subcommand's callback does the work and reports failure by
// throwing CommandError with the exit code a script can trust.
#pragma once

#include <stdexcept>
#include <string>

namespace CLI {
class App;
}

namespace granrheo::client {

// Exit codes (README "Exit codes"): 0 success; 2 bad usage or input; 3 the server refused or
// failed the call; 4 the server could not be reached; 5 a job or sweep failed.
enum ExitCode : int {
  kExitOk = 0,
  kExitUsage = 2,
  kExitServer = 3,
  kExitUnavailable = 4,
  kExitFailed = 5,
};

class CommandError : public std::runtime_error {
 public:
  CommandError(int exit_code, const std::string& message)
      : std::runtime_error(message), exit_code_(exit_code) {}
  int exit_code() const { return exit_code_; }

 private:
  int exit_code_;
};

// `granrheo run`: one job locally, no server (client/run_command.cc).
void add_run_command(CLI::App& app);
// `granrheo linear-response`: G'_0 of one packing from its stiffness matrix
// (client/linear_response_command.cc).
void add_linear_response_command(CLI::App& app);
// `granrheo submit|status|watch|results|cycles|cancel|local` (client/service_commands.cc,
// client/embedded.cc).
void add_service_commands(CLI::App& app);

}  // namespace granrheo::client
