// `granrheo linear-response`: G'_0 of one packing from its stiffness matrix, without shearing
// (granrheo/engine/linear_response.h). The packing is prepared from the job's parameters or
// read from a file (client/packing_source.h, the same code as `granrheo run`); one off
// mechanical equilibrium is relaxed first (damped MD or FIRE with the job's law and mu), or refused
// with
// --no-relax. Bad input exits 2 naming the flag; a relaxation that does not converge exits 5.
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "client/commands.h"
#include "client/packing_source.h"
#include "client/protocol_options.h"
#include "client/run_report.h"
#include "client/table.h"
#include "client/xyz_writer.h"
#include "granrheo/contract/params.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/linear_response.h"
#include "granrheo/engine/packing.h"

namespace granrheo::client {
namespace {

struct LinearResponseCommandOptions {
  contract::Params params;
  NamedChoices choices;
  engine::LinearResponseOptions engine_options;
  bool no_relax = false;
  std::string relax_method = "damped-md";
  std::string packing_path;
  std::string displacements_path;
  std::string format = "table";
  bool quiet = false;
};

nlohmann::json to_json(const contract::Params& params, const std::string& packing_path,
                       const std::string& method, const engine::LinearResponse& r) {
  nlohmann::json out;
  out["n_particles"] = params.n_particles;
  out["phi"] = params.phi;
  out["mu"] = params.mu;
  out["kn"] = params.kn;
  out["kt"] = params.kt;
  if (packing_path.empty()) {
    out["seed"] = params.seed;
  } else {
    out["packing"] = packing_path;
  }
  out.update(linear_response_to_json(r));
  out["relaxation"]["method"] = method;
  return out;
}

void write_table(std::ostream& out, const std::string& method, const engine::LinearResponse& r) {
  Table table({"quantity", "value", "meaning"});
  auto row = [&](const std::string& name, const std::string& value, const std::string& meaning) {
    table.add_row({name, value, meaning});
  };
  row("storage_modulus", format_readable(r.storage_modulus, 7), "G'_0 (kn)");
  row("affine_modulus", format_readable(r.affine_modulus, 7), "every particle sheared affinely");
  row("nonaffine_correction", format_readable(r.nonaffine_correction, 7),
      "relaxation of the non-affine displacements");
  row("pressure", format_readable(r.pressure, 7), "contact pressure (kn/d0)");
  row("contacts", std::to_string(r.contacts), "in the stiffness matrix");
  row("sliding_contacts", std::to_string(r.sliding_contacts),
      "at the Coulomb limit: F_t = mu F_el, u_t frozen");
  row("rattlers", std::to_string(r.rattlers), "particles removed");
  row("removed_translations", std::to_string(r.removed_translations), "global zero modes");
  row("degrees_of_freedom", std::to_string(r.degrees_of_freedom), "size of the solved system");
  row("symmetric", r.symmetric ? "yes" : "no", "K symmetric (no tangential prestress)");
  row("solver_residual", format_readable(r.solver_residual, 3), "|K dq - F_gamma| / |F_gamma|");
  row("wall_seconds", format_readable(r.wall_seconds, 3), "assembly and solve");
  row("relaxed", r.relaxation.ran ? "yes (" + method + ")" : "no", "");
  row("residual_before", format_readable(r.relaxation.residual_before, 3),
      "largest |F|, |T|/(d/2) as given (kn d0)");
  row("residual_after", format_readable(r.relaxation.residual_after, 3), "after relaxation");
  row("max_displacement", format_readable(r.relaxation.max_displacement, 3),
      "largest move in the relaxation (d0)");
  row("relax_steps", std::to_string(r.relaxation.steps), "");
  row("relax_seconds", format_readable(r.relaxation.wall_seconds, 3), "");
  table.write_text(out);
}

void linear_response_command(const LinearResponseCommandOptions& options, const CLI::App& command) {
  contract::Params params = with_choices(options.params, options.choices);
  const bool have_packing = !options.packing_path.empty();
  engine::Packing packing;
  if (have_packing) packing = read_packing(options.packing_path, command, &params);
  check_params(params, /*prepared=*/!have_packing);
  if (params.contact_law != contract::ContactLaw::kPaper) {
    throw CommandError(kExitUsage,
                       "--contact: the linear response models the paper's law only (\"paper\")");
  }
  if (!have_packing) packing = prepare(params, !options.quiet);
  engine::LinearResponseOptions engine_options = options.engine_options;
  engine_options.relax = !options.no_relax;
  engine_options.relaxation = options.relax_method == "fire" ? engine::RelaxationMethod::kFire
                                                             : engine::RelaxationMethod::kDampedMd;
  engine_options.want_displacements = !options.displacements_path.empty();
  engine::LinearResponse response;
  try {
    response = engine::linear_response(params, packing, engine_options);
  } catch (const engine::EngineError& error) {
    throw command_error("linear response failed", error);
  }
  if (engine_options.want_displacements) {
    // One frame of the analysed state whose velo column is the non-affine displacement per
    // unit strain and spin the rotation per unit strain (OVITO draws velo as arrows).
    engine::Packing field = response.state;
    field.vx = response.dx;
    field.vy = response.dy;
    field.spin = response.dtheta;
    XyzWriter writer(options.displacements_path);
    writer.write_frame(field, 0.0, 0.0, 0);
  }
  if (options.format == "json") {
    std::cout << to_json(params, options.packing_path, options.relax_method, response).dump(2)
              << '\n';
  } else {
    write_table(std::cout, options.relax_method, response);
  }
  std::cout.flush();
  if (!std::cout) throw CommandError(kExitFailed, "writing the results to stdout failed");
}

}  // namespace

void add_linear_response_command(CLI::App& app) {
  auto options = std::make_shared<LinearResponseCommandOptions>();
  contract::Params& p = options->params;
  CLI::App* command = app.add_subcommand(
      "linear-response",
      "G'_0 = lim G' (gamma0 -> 0) of one packing from its stiffness matrix, without "
      "shearing: contacts sticking (or, at the Coulomb limit, sliding with the paper's frozen "
      "spring), the non-affine relaxation solved exactly (sparse LU). "
      "Prepares a packing like `granrheo run` (or reads one); a packing off mechanical "
      "equilibrium (a file carries no tangential histories) is relaxed first under the job's "
      "contact law and mu. The shear-protocol flags (--omega, --cycles, ...) are "
      "accepted and ignored.");
  auto option = [command](const std::string& name, auto& variable, const std::string& help) {
    return command->add_option(name, variable, help)->capture_default_str();
  };
  option("--mu", p.mu, "Coulomb friction coefficient mu (>= 0); 0: no tangential springs");
  option("--seed", p.seed, "Random seed of the preparation (the sample)");
  add_protocol_options(command, &p, &options->choices);
  command
      ->add_option("--packing", options->packing_path,
                   "Use this packing instead of preparing one: a LAMMPS data file "
                   "(atom_style sphere, 2D, square box); it fixes N and phi")
      ->check(CLI::ExistingFile);
  command
      ->add_option("--relax-method", options->relax_method,
                   "How a packing off equilibrium is relaxed: 'damped-md' (the engine's damped "
                   "dynamics from the packing's velocities, the path `granrheo run` takes, so "
                   "G'_0 is the limit of its G') or 'fire' (FIRE on the same dynamics: several "
                   "times faster, another equilibrium)")
      ->capture_default_str()
      ->check(CLI::IsMember({"fire", "damped-md"}));
  command->add_flag("--no-relax", options->no_relax,
                    "Refuse a packing off mechanical equilibrium instead of relaxing it");
  option("--force-tolerance", options->engine_options.force_tolerance,
         "Largest residual force (and torque over d/2) accepted as equilibrium, kn d0")
      ->check(CLI::Range(1e-14, 1e-3));
  option("--relax-max-steps", options->engine_options.max_relax_steps,
         "Step budget of the FIRE relaxation; failing it is an error")
      ->check(CLI::Range(int64_t{1}, int64_t{100'000'000}));
  command->add_option("--displacements", options->displacements_path,
                      "Write the non-affine displacement field per unit strain as one extended "
                      "XYZ frame (OVITO): velo = (dx, dy) in d0, spin = dtheta");
  option("--format", options->format,
         "Output on stdout: 'table' (for people) or 'json' (one object, full precision)")
      ->check(CLI::IsMember({"table", "json"}));
  command->add_flag("--quiet,-q", options->quiet, "No progress bar on stderr");
  command->callback([options, command] { linear_response_command(*options, *command); });
}

}  // namespace granrheo::client
