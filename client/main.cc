// granrheo: the command line for people. Subcommands live in their own files; this file only
// wires them into one CLI::App and turns failures into one-line messages and exit codes.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "client/commands.h"
#include "common/text.h"

int main(int argc, char** argv) {
  CLI::App app{
      "granrheo: storage and loss moduli G', G'' and loop area A of frictional granular "
      "packings under oscillatory shear"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "granrheo 0.1.0");
  granrheo::client::add_run_command(app);
  granrheo::client::add_linear_response_command(app);
  granrheo::client::add_service_commands(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    // --help and --version end here with code 0; usage errors become exit code 2.
    return app.exit(error) == 0 ? granrheo::client::kExitOk : granrheo::client::kExitUsage;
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
