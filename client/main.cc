// granrheo: the command line for people. Subcommands live in their own files; this file only
// wires them into one CLI::App and turns failures into one-line messages and exit codes.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "client/commands.h"
#include "client/did_you_mean.h"
#include "common/text.h"
#include "common/version.h"

namespace {

// The first name on the command line that the CLI does not know: a subcommand, or an option
// of the subcommand given, with the nearest known name. Empty when every name is known (the
// failure is of another kind, which CLI11's message explains). CLI11 alone reports such a typo
// as a symptom ("A subcommand is required", "--gamma0 is required", "The following arguments
// were not expected: 0.01 --gama0"), so this is looked for first.
std::string unknown_name(const CLI::App& app, int argc, char** argv) {
  if (argc < 2) return "";
  const std::string command_name = argv[1];
  if (command_name.empty() || command_name[0] == '-') return "";
  const CLI::App* command = nullptr;
  std::vector<std::string> commands;
  for (const CLI::App* subcommand : app.get_subcommands({})) {
    commands.push_back(subcommand->get_name());
    if (subcommand->check_name(command_name)) command = subcommand;
  }
  if (command == nullptr) {
    return "unknown command '" + command_name + "'" +
           granrheo::client::did_you_mean(command_name, commands) +
           " (granrheo --help lists the commands)";
  }
  std::vector<std::string> options;
  for (const CLI::Option* option : command->get_options()) {
    for (const std::string& name : option->get_lnames()) options.push_back("--" + name);
    for (const std::string& name : option->get_snames()) options.push_back("-" + name);
  }
  for (int i = 2; i < argc; ++i) {
    const std::string argument = argv[i];
    if (argument == "--") break;
    // Options, not values: negative numbers (-1, -1e-3) are values.
    const bool is_option =
        argument.size() > 1 && argument[0] == '-' &&
        !(std::isdigit(static_cast<unsigned char>(argument[1])) || argument[1] == '.');
    if (!is_option) continue;
    const std::string name = argument.substr(0, argument.find('='));
    if (command->get_option_no_throw(name) != nullptr) continue;
    return "unknown option " + name + " of '" + command_name + "'" +
           granrheo::client::did_you_mean(name, options) + " (granrheo " + command_name +
           " --help lists the options)";
  }
  return "";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "granrheo: storage and loss moduli G', G'' and loop area A of frictional granular "
      "packings under oscillatory shear"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("granrheo ") + granrheo::common::version());
  granrheo::client::add_run_command(app);
  granrheo::client::add_linear_response_command(app);
  granrheo::client::add_service_commands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    // --help and --version end here with code 0; usage errors become exit code 2.
    if (error.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(error);
    const std::string unknown = unknown_name(app, argc, argv);
    if (unknown.empty()) {
      app.exit(error);
    } else {
      std::fprintf(stderr, "granrheo: %s\n", granrheo::common::escape_text(unknown).c_str());
    }
    return granrheo::client::kExitUsage;
  } catch (const granrheo::client::CommandError& error) {
    // Messages may carry a server's or a worker's text: escaped, one line.
    std::fprintf(stderr, "granrheo: %s\n", granrheo::common::escape_text(error.what()).c_str());
    return error.exit_code();
  } catch (const std::exception& error) {
    std::fprintf(stderr, "granrheo: %s\n", granrheo::common::escape_text(error.what()).c_str());
    return granrheo::client::kExitFailed;
  }
  return granrheo::client::kExitOk;
}
