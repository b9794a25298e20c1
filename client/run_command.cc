// `granrheo run`: one job on this machine, no server. Prepares a packing (or reads one), shears
// it, and prints the per-cycle observables and the job's summary (client/run_report.h), with a
// progress bar on stderr. Bad input exits 2 naming the flag and its allowed range; a job that
// fails (blow-up, preparation that does not relax) exits 5 with the engine's named reason.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "client/commands.h"
#include "client/packing_source.h"
#include "client/progress_bar.h"
#include "client/protocol_options.h"
#include "client/run_report.h"
#include "client/table.h"
#include "client/xyz_writer.h"
#include "common/stop_signals.h"
#include "granrheo/contract/limits.h"
#include "granrheo/contract/params.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"
#include "granrheo/engine/simulation.h"

namespace granrheo::client {
namespace {

using engine::EngineError;
using engine::ErrorCode;

struct RunOptions {
  contract::Params params;
  NamedChoices choices;
  std::string packing_path;
  std::string write_packing_path;
  std::string trajectory_path;
  int frames_per_cycle = 0;
  std::string format = "table";
  bool quiet = false;
  int threads = 1;
};

void write_packing(const std::string& path, const engine::Packing& packing) {
  std::ofstream out(path);
  if (!out) throw CommandError(kExitUsage, "--write-packing: cannot open '" + path + "'");
  try {
    engine::write_lammps_data(out, packing);
  } catch (const EngineError& error) {
    throw command_error("--write-packing " + path, error);
  }
}

// What the shear gave: the whole job, or the cycles finished before Ctrl-C / SIGTERM.
struct ShearOutcome {
  engine::JobResult result;
  bool interrupted = false;
};

ShearOutcome shear(const RunOptions& options, const contract::Params& params,
                   const engine::Packing& packing, bool show_progress) {
  const double period = 2.0 * std::numbers::pi / params.omega;
  const double steps_per_cycle = contract::limits::steps_per_cycle(params.omega, params.dt);
  const double total_steps = steps_per_cycle * params.cycles;
  std::unique_ptr<XyzWriter> frames;
  if (!options.trajectory_path.empty()) {
    frames = std::make_unique<XyzWriter>(options.trajectory_path);
    frames->write_frame(packing, 0.0, 0.0, 0);
  }
  engine::Simulation simulation(params, packing);
  simulation.set_threads(options.threads);
  // A progress report every step when frames inside the cycles are asked for, so that each
  // is taken at the first step at or after its time (a report costs far less than a step).
  if (frames && options.frames_per_cycle > 1) simulation.set_progress_interval(1);
  ProgressBar bar("shear", total_steps, "steps", show_progress);
  // Frame k of the run (k = 1 .. cycles * frames_per_cycle) is due at fraction k / total; it is
  // written at the first progress report at or after that, with the report's own Time and
  // Strain, so a frame is never labelled with a phase it was not taken at.
  const double frames_total = double(options.frames_per_cycle) * params.cycles;
  double next_frame = 1.0;
  int64_t frames_inside_cycles = 0;
  auto on_cycle = [&](const engine::CycleObservables& cycle) {
    // Stroboscopic frame: gamma(nT) = 0.
    if (frames) frames->write_frame(simulation.packing(), cycle.cycle * period, 0.0, cycle.cycle);
  };
  // The bar's label changes once a cycle: built then, not at every report (with frames asked
  // for, a report comes every step).
  int labelled_cycle = -1;
  std::string label;
  auto on_progress = [&](double fraction) {
    if (simulation.cycles_done() != labelled_cycle) {
      labelled_cycle = simulation.cycles_done();
      label = "cycle " + std::to_string(labelled_cycle + 1) + "/" + std::to_string(params.cycles);
    }
    bar.update(fraction * total_steps, label);
    if (!frames || frames_total == 0.0) return;
    const double reached = std::floor(fraction * frames_total);
    if (reached < next_frame) return;
    next_frame = reached + 1.0;
    if (std::fmod(reached, options.frames_per_cycle) == 0.0) return;  // on_cycle writes it
    const double time = fraction * params.cycles * period;
    frames->write_frame(simulation.packing(), time, params.gamma0 * std::sin(params.omega * time),
                        simulation.cycles_done() + 1);
    ++frames_inside_cycles;
  };
  // Ctrl-C or SIGTERM stops the shear at the engine's next look at its stop flag (a partial
  // cycle is dropped); the cycles finished by then are still printed. Before the shear there
  // is nothing to keep, so the signals' default action (the process ends) stays until here;
  // `granrheo run` has no other thread, so blocking them now covers the whole process.
  common::StopWatcher interrupts(common::block_stop_signals(),
                                 [&simulation](int) { simulation.request_stop(); });
  engine::RunStatus status;
  try {
    status = simulation.run(on_cycle, on_progress);
  } catch (const EngineError& error) {
    throw command_error("job failed", error);
  }
  if (status == engine::RunStatus::kStopped) {
    bar.finish();
  } else {
    bar.complete();
  }
  // A cycle has fewer steps than the frames asked for inside it: say how many the file holds
  // rather than leave it short.
  const int64_t finished_cycles = static_cast<int64_t>(simulation.result().cycles.size());
  const int64_t frames_asked =
      std::max(options.frames_per_cycle - 1, 0) * finished_cycles;  // the last is the cycle end
  if (frames && frames_inside_cycles < frames_asked) {
    std::fprintf(stderr,
                 "granrheo: warning: --trajectory holds %lld of the %lld frames inside cycles "
                 "that --frames-per-cycle %d asks for: a frame is taken at a step, and a cycle "
                 "here has %.0f steps\n",
                 static_cast<long long>(frames_inside_cycles), static_cast<long long>(frames_asked),
                 options.frames_per_cycle, steps_per_cycle);
  }
  return {simulation.result(), status == engine::RunStatus::kStopped};
}

void run_command(const RunOptions& options, const CLI::App& command) {
  contract::Params params = with_choices(options.params, options.choices);
  const bool have_packing = !options.packing_path.empty();
  engine::Packing packing;
  if (have_packing) packing = read_packing(options.packing_path, command, &params);
  check_params(params, /*prepared=*/!have_packing);
  const bool show_progress = !options.quiet;
  if (!have_packing) packing = prepare(params, show_progress);
  if (!options.write_packing_path.empty()) write_packing(options.write_packing_path, packing);

  const auto [result, interrupted] = shear(options, params, packing, show_progress);
  // An interrupted run prints the same output over the cycles it finished, marked as such in
  // JSON ("interrupted": true) and in the table; a CSV holds only the finished rows, and the
  // exit code and the message on stderr say it is incomplete.
  const std::string interruption = "interrupted after " + std::to_string(result.cycles.size()) +
                                   " of " + std::to_string(params.cycles) + " cycles";
  if (options.format == "json") {
    nlohmann::json json = result_to_json(params, result);
    json["interrupted"] = interrupted;
    std::cout << json.dump(2) << '\n';
  } else if (options.format == "csv") {
    write_result_csv(std::cout, params, result);
  } else {
    write_result_text(std::cout, params, result);
    if (interrupted) std::cout << interruption << ": the summary is of the finished cycles\n";
  }
  std::cout.flush();
  if (!std::cout) throw CommandError(kExitFailed, "writing the results to stdout failed");
  if (interrupted) {
    throw CommandError(kExitFailed, interruption + "; stdout holds the finished cycles");
  }
}

}  // namespace

void add_run_command(CLI::App& app) {
  auto options = std::make_shared<RunOptions>();
  contract::Params& p = options->params;
  CLI::App* command = app.add_subcommand(
      "run",
      "Run one oscillatory-shear job on this machine (no server). Prepares a packing of N "
      "bidisperse frictional disks (half of diameter d0, half d0/1.4) at packing fraction phi, "
      "then shears it with gamma(t) = gamma0 sin(omega t) for a number of cycles under "
      "Lees-Edwards boundaries, and prints per cycle the storage and loss moduli G', G'' "
      "(units of kn), the loop area A/(gamma0 d0)^2, dr, MSD and the energy balance. Units: "
      "d0 = m = kn = 1, so time is in t0 = sqrt(m/kn).");
  // Every option shows its default in --help.
  auto option = [command](const std::string& name, auto& variable, const std::string& help) {
    return command->add_option(name, variable, help)->capture_default_str();
  };
  option("--mu", p.mu, "Coulomb friction coefficient mu (>= 0)");
  option("--gamma0", p.gamma0, "Strain amplitude gamma0, in (0, 1]");
  option("--seed", p.seed, "Random seed of the preparation (the job's sample)");
  add_protocol_options(command, &p, &options->choices);
  command
      ->add_option("--packing", options->packing_path,
                   "Shear this packing instead of preparing one: a LAMMPS data file "
                   "(atom_style sphere, 2D, square box); it fixes N and phi")
      ->check(CLI::ExistingFile);
  command->add_option("--write-packing", options->write_packing_path,
                      "Write the packing the shear starts from as a LAMMPS data file "
                      "(LAMMPS read_data reads it)");
  command->add_option("--trajectory", options->trajectory_path,
                      "Write extended XYZ frames (OVITO) of the whole packing: at t = 0, at "
                      "every cycle end, and inside the cycles as --frames-per-cycle asks");
  option("--frames-per-cycle", options->frames_per_cycle,
         "Frames per cycle in --trajectory, the cycle end included (0 or 1: cycle ends only); "
         "frames inside a cycle are taken at the engine's progress reports, every few thousand "
         "steps, so a short cycle holds fewer (a warning says how many were written)")
      ->check(CLI::Range(0, 10000));
  option("--format", options->format,
         "Output on stdout: 'table' (for people), 'json' (one object, full "
         "precision), 'csv' (one row per cycle)")
      ->check(CLI::IsMember({"table", "json", "csv"}));
  option("--threads", options->threads,
         "Threads for the shear (the preparation stays on one); the results are the same "
         "bits for every count")
      ->check(CLI::Range(1, contract::limits::kMaxThreads));
  command->add_flag("--quiet,-q", options->quiet, "No progress bar on stderr");
  command->callback([options, command] { run_command(*options, *command); });
}

}  // namespace granrheo::client
