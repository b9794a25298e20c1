#include "client/protocol_options.h"

#include <CLI/CLI.hpp>
#include <map>
#include <vector>

#include "client/commands.h"
#include "client/table.h"

namespace granrheo::client {

std::string option_text(double value) { return format_exact(value); }
std::string option_text(int64_t value) { return std::to_string(value); }
std::string option_text(bool value) { return value ? "true" : "false"; }

template <typename T>
CLI::Option* add_exact_option(CLI::App* command, const std::string& name, T& variable,
                              const std::string& help) {
  return command->add_option(name, variable, help)
      ->default_function([&variable] { return option_text(variable); })
      ->capture_default_str();
}
template CLI::Option* add_exact_option(CLI::App*, const std::string&, double&, const std::string&);
template CLI::Option* add_exact_option(CLI::App*, const std::string&, int&, const std::string&);
template CLI::Option* add_exact_option(CLI::App*, const std::string&, int64_t&, const std::string&);
template CLI::Option* add_exact_option(CLI::App*, const std::string&, uint64_t&,
                                       const std::string&);
template CLI::Option* add_exact_option(CLI::App*, const std::string&, std::string&,
                                       const std::string&);

CLI::Option* add_exact_flag(CLI::App* command, const std::string& name, bool& variable,
                            const std::string& help) {
  return command->add_flag(name, variable, help)->default_function([&variable] {
    return option_text(variable);
  });
}

void add_protocol_options(CLI::App* command, contract::Params* params, NamedChoices* choices) {
  contract::Params& p = *params;
  // Every option shows its default in --help.
  auto option = [command](const std::string& name, auto& variable, const std::string& help) {
    return add_exact_option(command, name, variable, help);
  };
  option("--omega", p.omega,
         "Angular frequency omega in 1/t0, in (0, 1]; the paper's quasi-static "
         "value is 1e-4 (one cycle = 2 pi / omega)");
  option("--cycles", p.cycles, "Number of shear cycles N_c");
  option("--dt", p.dt,
         "Time step in t0; the engine uses T / ceil(T / dt) so that a cycle is a "
         "whole number of steps. Allowed up to 0.058 for the default kn, eta_n, eta_t "
         "(larger dt over-damps a small disk's spin in one step; limits.h has the formula)");
  option("--N", p.n_particles, "Number of disks");
  option("--phi", p.phi, "Packing fraction (area of the disks / L^2), in (0, 0.95)");
  option("--kn", p.kn, "Normal spring constant (the unit of stress)");
  option("--kt", p.kt, "Tangential spring constant");
  option("--eta-n", p.eta_n, "Normal dashpot coefficient (velocity damping)");
  option("--eta-t", p.eta_t, "Tangential dashpot coefficient");
  option("--contact", choices->contact_law,
         "Tangential contact law: 'paper' (Coulomb cap on the trial force, spring "
         "frozen while sliding) or 'lammps' (LAMMPS's linear_history, for "
         "cross-checking only)");
  option("--equations", choices->equations,
         "Equations of motion: 'sllod' (SPEC.md) or 'newton' (adds Newton's -gddot(t) y, "
         "what LAMMPS's fix deform with remap v integrates; for cross-checking)");
  option("--msd-reference", p.msd_reference_cycle,
         "Reference cycle n0 of the MSD (paper: 100); D needs 100 cycles past it");
  command
      ->add_option("--trajectory-particles", p.trajectory_particles,
                   "Particle ids (0-based, comma separated) whose non-affine trajectory x~, y~ "
                   "is sampled over the last two cycles")
      ->delimiter(',')
      ->default_function([&p] {
        std::string ids;
        for (int id : p.trajectory_particles) ids += (ids.empty() ? "" : ",") + option_text(id);
        return ids;
      });
  option("--trajectory-samples", p.trajectory_samples_per_cycle,
         "Samples per cycle of those trajectories");
  add_exact_flag(command, "--early-stop", p.early_stop.enabled,
                 "End the job early once it is periodic: the robust displacement "
                 "dr_robust/gamma0 and the cycle-to-cycle change of G', G'' and A below the "
                 "tolerances for --early-stop-cycles cycles");
  option("--early-stop-dr", p.early_stop.dr_tolerance,
         "dr_robust/gamma0 tolerance (d0): dr_robust is the median displacement per cycle with "
         "the rigid translation removed, which the few rattlers do not dominate");
  option("--early-stop-modulus", p.early_stop.modulus_tolerance,
         "Relative tolerance on the cycle-to-cycle change of G' and G''");
  option("--early-stop-area", p.early_stop.area_tolerance,
         "Relative tolerance on the cycle-to-cycle change of A/(gamma0 d0)^2");
  option("--early-stop-cycles", p.early_stop.consecutive_cycles,
         "Cycles in a row that must meet the tolerances");
  add_exact_flag(command, "--linear-response", p.linear_response,
                 "Before shearing, compute G'_0 of the packing from its stiffness matrix (as "
                 "`granrheo linear-response` does, seconds): the job reports it, and results "
                 "give G'/G'_0 with each packing's exact value next to the paper's estimate "
                 "from gamma0 = 1e-4");
  add_exact_flag(command, "--dissipation-channels", p.dissipation_channels,
                 "Book the four dissipation channels of every cycle (normal and tangential "
                 "dashpots, Coulomb sliding, springs lost when contacts open), to check the "
                 "energy balance; off, the columns are empty and a step costs less, and W - dE "
                 "still gives the total dissipation");
  option("--prep-phi-initial", p.preparation.phi_initial,
         "Preparation: packing fraction of the random start (overlaps allowed)");
  option("--prep-phi-step", p.preparation.phi_step,
         "Preparation: increase of phi per affine compression");
  option("--prep-steps", p.preparation.steps_per_compression,
         "Preparation: MD steps after each compression");
  option("--prep-relax-max-steps", p.preparation.relax_max_steps,
         "Preparation: step budget of the final relaxation; failing it is an error");
  option("--prep-relax-temperature", p.preparation.relax_temperature,
         "Preparation: relax until T_K = sum |p|^2 / (m N) is below this (kn d0^2)");
}

contract::Params with_choices(contract::Params params, const NamedChoices& choices) {
  if (!contract::parse_contact_law(choices.contact_law, &params.contact_law)) {
    throw CommandError(kExitUsage,
                       "--contact: contact_law must be \"paper\" or \"lammps\", got \"" +
                           choices.contact_law + "\"");
  }
  if (!contract::parse_equations(choices.equations, &params.equations)) {
    throw CommandError(kExitUsage,
                       "--equations: equations must be \"sllod\" or \"newton\", got \"" +
                           choices.equations + "\"");
  }
  return params;
}

// The flag that sets each field validate() can name, so that an error reads as the user typed
// it. A field missing here is shown as "--" + its name with '.' and '_' turned into '-'.
std::string flag_for_field(const std::string& field) {
  static const std::map<std::string, std::string> flags = {
      {"n_particles", "--N"},
      {"contact_law", "--contact"},
      {"equations", "--equations"},
      {"msd_reference_cycle", "--msd-reference"},
      {"trajectory_samples_per_cycle", "--trajectory-samples"},
      {"preparation.phi_initial", "--prep-phi-initial"},
      {"preparation.phi_step", "--prep-phi-step"},
      {"preparation.steps_per_compression", "--prep-steps"},
      {"preparation.relax_max_steps", "--prep-relax-max-steps"},
      {"preparation.relax_temperature", "--prep-relax-temperature"},
      {"early_stop.dr_tolerance", "--early-stop-dr"},
      {"early_stop.modulus_tolerance", "--early-stop-modulus"},
      {"early_stop.area_tolerance", "--early-stop-area"},
      {"early_stop.consecutive_cycles", "--early-stop-cycles"},
  };
  const auto found = flags.find(field);
  if (found != flags.end()) return found->second;
  std::string flag = "--" + field;
  for (char& c : flag) {
    if (c == '_' || c == '.') c = '-';
  }
  return flag;
}

// contract::validate's verdict on `params`: every rejected field, one line each, named by
// its flag. Throws CommandError(kExitUsage).
void check_params(const contract::Params& params, bool prepared) {
  const std::vector<contract::FieldError> errors =
      prepared ? contract::validate_prepared(params) : contract::validate(params);
  if (errors.empty()) return;
  // main() prefixes the first line with "granrheo: "; the others get the same prefix here so
  // that every rejected field is one line of the same shape.
  std::string message;
  for (const contract::FieldError& error : errors) {
    if (!message.empty()) message += "\ngranrheo: ";
    message += flag_for_field(error.field) + ": " + error.message;
  }
  throw CommandError(kExitUsage, message);
}

}  // namespace granrheo::client
