// granrheo submit | status | watch | results | cycles | trajectories | jobs | cancel: thin wrappers
// around one call of SweepService each, printing tables for people (text) and for scripts (CSV,
// JSON).
#include "client/service_commands.h"

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <ostream>
#include <stdexcept>

#include "client/commands.h"
#include "client/cycle_table.h"
#include "client/progress_bar.h"
#include "client/protocol_options.h"
#include "client/service_sweep.h"
#include "common/text.h"
#include "common/version.h"
#include "granrheo/contract/job_params.h"
#include "granrheo/contract/limits.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"
#include "granrheo/engine/simulation.h"
#include "server/validation.h"

namespace granrheo::client {
namespace {

std::string format_number(double value, bool readable) {
  return readable ? format_readable(value) : format_exact(value);
}

void add_estimate(std::vector<std::string>* cells, const v1::Estimate* estimate, bool readable) {
  cells->push_back(estimate ? format_number(estimate->mean(), readable) : "");
  cells->push_back(estimate && estimate->has_standard_error()
                       ? format_number(estimate->standard_error(), readable)
                       : "");
}

const char* state_name(const v1::SweepStatus& sweep) {
  if (!sweep.finished()) return "running";
  if (sweep.jobs_failed() > 0) return "failed";
  if (sweep.jobs_cancelled() > 0) return "cancelled";
  return "done";
}

// The ids of the workers, space-separated.
std::string worker_ids(const google::protobuf::RepeatedPtrField<v1::WorkerInfo>& workers) {
  std::string ids;
  for (const v1::WorkerInfo& worker : workers) ids += (ids.empty() ? "" : " ") + worker.worker_id();
  return ids;
}

// The latest last contact of the workers; 0 with none.
int64_t last_contact(const google::protobuf::RepeatedPtrField<v1::WorkerInfo>& workers) {
  int64_t latest = 0;
  for (const v1::WorkerInfo& worker : workers) {
    latest = std::max(latest, worker.last_contact_unix_ms());
  }
  return latest;
}

}  // namespace

// One row per sweep; `workers` are those holding its jobs now, `last_contact` the latest
// contact (UTC) of any of them: both empty when no worker holds one of its jobs.
// "3s ago", "2m05s ago" for a time in the past; "" for 0 (none).
std::string time_ago(int64_t unix_ms) {
  if (unix_ms == 0) return "";
  const int64_t now = std::chrono::duration_cast<std::chrono::milliseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  return ProgressBar::format_duration(std::max<int64_t>(0, now - unix_ms) / 1000.0) + " ago";
}

// "done/total".
std::string fraction_text(int64_t done, int64_t total) {
  return std::to_string(done) + "/" + std::to_string(total);
}

// At most `limit` characters of `text`, "..." marking a cut (the whole text is in CSV/JSON).
std::string clipped(const std::string& text, size_t limit) {
  return text.size() <= limit ? text : text.substr(0, limit - 3) + "...";
}

Table status_table(const std::vector<const v1::SweepStatus*>& sweeps, bool readable) {
  if (readable) {
    // For a terminal, within 100 columns: counts as done/total, times as how long ago.
    Table table({"sweep_id", "name", "state", "jobs_done", "failed", "cycles", "eta", "workers",
                 "last_contact"});
    for (const v1::SweepStatus* sweep : sweeps) {
      const bool eta_known = sweep->eta_seconds() >= 0 && !sweep->finished();
      table.add_row({sweep->sweep_id(), clipped(sweep->name(), 20), state_name(*sweep),
                     fraction_text(sweep->jobs_done(), sweep->jobs_total()),
                     std::to_string(sweep->jobs_failed()),
                     fraction_text(sweep->cycles_done(), sweep->cycles_total()),
                     eta_known ? ProgressBar::format_duration(sweep->eta_seconds()) : "",
                     std::to_string(sweep->workers_size()),
                     time_ago(last_contact(sweep->workers()))});
    }
    return table;
  }
  Table table({"sweep_id", "name", "priority", "state", "jobs", "queued", "leased", "done",
               "failed", "cancelled", "cycles_done", "cycles_total", "eta_seconds", "workers",
               "last_contact"});
  for (const v1::SweepStatus* sweep : sweeps) {
    std::string eta;
    if (sweep->eta_seconds() >= 0 && !sweep->finished()) eta = format_exact(sweep->eta_seconds());
    table.add_row({sweep->sweep_id(), sweep->name(), std::to_string(sweep->priority()),
                   state_name(*sweep), std::to_string(sweep->jobs_total()),
                   std::to_string(sweep->jobs_queued()), std::to_string(sweep->jobs_leased()),
                   std::to_string(sweep->jobs_done()), std::to_string(sweep->jobs_failed()),
                   std::to_string(sweep->jobs_cancelled()), std::to_string(sweep->cycles_done()),
                   std::to_string(sweep->cycles_total()), eta, worker_ids(sweep->workers()),
                   format_utc_time(last_contact(sweep->workers()))});
  }
  return table;
}

// The workers' last contact, UTC, and how long ago it was.
std::string contact_text(int64_t unix_ms, int64_t now_unix_ms) {
  if (unix_ms == 0) return "";
  return format_utc_time(unix_ms) + " (" +
         ProgressBar::format_duration(std::max<int64_t>(0, now_unix_ms - unix_ms) / 1000.0) +
         " ago)";
}

// One row per worker: its id, how many jobs it holds and which, its last contact.
Table workers_table(const google::protobuf::RepeatedPtrField<v1::WorkerInfo>& workers) {
  const int64_t now = std::chrono::duration_cast<std::chrono::milliseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  Table table({"worker", "jobs", "job_ids", "last_contact"});
  for (const v1::WorkerInfo& worker : workers) {
    std::string jobs;
    for (const std::string& job : worker.job_ids()) jobs += (jobs.empty() ? "" : " ") + job;
    table.add_row({worker.worker_id(), std::to_string(worker.job_ids_size()), jobs,
                   contact_text(worker.last_contact_unix_ms(), now)});
  }
  return table;
}

// The readable form of `status`: after the sweeps, the workers (or why there are none).
void write_workers(const google::protobuf::RepeatedPtrField<v1::WorkerInfo>& workers,
                   const std::string& which) {
  if (workers.empty()) {
    std::cout << "\nworkers: none " << which << std::endl;
    return;
  }
  std::cout << "\nworkers:\n";
  workers_table(workers).write_text(std::cout);
  std::cout.flush();
}

Table cycles_table(const v1::CyclesResponse& response, bool readable) {
  const Table table = cycle_table(response.cycles(), readable);
  if (readable) return table;
  return with_provenance(table, response.params(), std::to_string(response.sample()),
                         response.build_version());
}

namespace {

// Flags that the service subcommands share (each uses those it registers).
struct CommonFlags {
  ConnectionFlags connection;
  OutputFormat format = OutputFormat::kTable;
  std::string sweep_id;
  // `cycles` only: which job of the sweep.
  double mu = 0.0, gamma0 = 0.0;
  std::optional<double> omega, phi;  // needed when the sweep lists several
  int sample = 0;
  // `watch` only: how long jobs may wait unleased before it says that no worker takes them.
  double idle_warning_seconds = 60.0;
};

// The SWEEP argument: the server resolves a sweep's id, a unique prefix of it, or its name
// (JobQueue::resolve_sweep_locked), so every command takes all three.
void add_sweep_argument(CLI::App* command, CommonFlags* flags, bool required = true) {
  CLI::Option* option =
      command->add_option("sweep", flags->sweep_id,
                          required ? "sweep id, a unique prefix of it, or the sweep's --name"
                                   : "sweep id, a unique prefix of it, or the sweep's --name "
                                     "(default: all sweeps)");
  if (required) option->required();
}

// `submit --dry-run`: the sweep checked as the server checks a submit and expanded into its
// jobs as the server expands it (server/validation.h), each job checked as the engine checks it
// on a worker (contract::validate_prepared), and listed with its shear cost; then the total with
// the core-hours it takes at `rate` particle-steps per second. No server is asked, so jobs that
// other sweeps have already computed are counted too.
// REQUIRES: server::validate_submit(request) is empty.
void print_dry_run(const v1::SubmitRequest& request, OutputFormat format, double rate) {
  Table table({"omega", "phi", "mu", "gamma0", "sample", "seed", "n_particles", "cycles",
               "steps_per_cycle", "shear_particle_steps"});
  const bool readable = format == OutputFormat::kTable;
  double total = 0.0;
  const std::vector<server::ExpandedJob> jobs = server::expand_sweep(request.spec());
  for (const server::ExpandedJob& job : jobs) {
    check_params(contract::to_params(job.params));
    const v1::Protocol& protocol = job.params.protocol();
    const double cycle_steps = contract::limits::steps_per_cycle(protocol.omega(), protocol.dt());
    const double particle_steps =
        static_cast<double>(protocol.n_particles()) * protocol.cycles() * cycle_steps;
    total += particle_steps;
    table.add_row({format_number(job.omega, readable), format_number(job.phi, readable),
                   format_number(job.mu, readable), format_number(job.gamma0, readable),
                   std::to_string(job.sample), std::to_string(job.params.seed()),
                   std::to_string(protocol.n_particles()), std::to_string(protocol.cycles()),
                   format_exact(cycle_steps), format_number(particle_steps, readable)});
  }
  write_table(table, format);
  std::fprintf(stderr,
               "dry run: %zu jobs, %.3g shear particle-steps, about %.3g core-hours at %.3g "
               "particle-steps per second and core (--rate or --measure-rate; preparations not "
               "counted); nothing submitted\n",
               jobs.size(), total, total / rate / 3600.0, rate);
}

// The rate `--rate` defaults to: this build's on one quiet core at N = 1000-16000
// (docs/speed.md, "Steps per second against N"), for the default form and for a sweep that books
// the dissipation channels.
constexpr double kDefaultFormRate = 4e7, kChannelsRate = 2.3e7;

double default_rate(const v1::SubmitRequest& request) {
  return contract::canonical_protocol(request.spec().protocol()).dissipation_channels()
             ? kChannelsRate
             : kDefaultFormRate;
}

// This build's shear rate on this machine, in particle-steps per second on one core: the
// sweep's first job's protocol on a packing of at most kRateParticles disks, sheared for
// kRateCycles cycles at omega = kRateOmega (a few seconds, preparation included). Printed on
// stderr.
double measure_rate(const v1::SubmitRequest& request) {
  constexpr int kRateParticles = 1000, kRateCycles = 16;
  constexpr double kRateOmega = 0.1;
  const std::vector<server::ExpandedJob> jobs = server::expand_sweep(request.spec());
  contract::Params params = contract::to_params(jobs.front().params);
  params.n_particles = std::min(params.n_particles, kRateParticles);
  params.omega = kRateOmega;
  params.cycles = kRateCycles;
  params.early_stop.enabled = false;
  params.linear_response = false;
  params.trajectory_particles.clear();
  params.msd_reference_cycle = 0;
  check_params(params);
  std::fprintf(stderr, "measuring this build's rate: N %d, %d cycles at omega %g ...\n",
               params.n_particles, kRateCycles, kRateOmega);
  engine::JobResult result;
  try {
    engine::Simulation simulation(params, engine::prepare_packing(params));
    simulation.run();
    result = simulation.result();
  } catch (const engine::EngineError& error) {
    throw CommandError(kExitFailed, std::string("--measure-rate: ") + error.what());
  }
  const double rate = result.steps_per_second * params.n_particles;
  std::fprintf(stderr, "measured %.3g particle-steps per second (%lld steps in %.2f s, %s)\n", rate,
               static_cast<long long>(result.steps), result.wall_seconds, common::version());
  return rate;
}

void add_submit(CLI::App& app) {
  auto flags = std::make_shared<CommonFlags>();
  auto sweep = std::make_shared<SweepFlags>();
  auto dry_run = std::make_shared<bool>(false);
  auto rate = std::make_shared<double>(0.0);  // 0: default_rate()
  CLI::App* command = app.add_subcommand(
      "submit", "submit a sweep over (omega x phi x) mu x gamma0 x samples; prints its id");
  sweep->add_to(command);
  flags->connection.add_to(command);
  command->add_flag("--dry-run", *dry_run,
                    "Print the sweep's jobs and their cost without submitting: checked and "
                    "expanded as the server does, no server needed");
  command
      ->add_option("--rate", *rate,
                   "With --dry-run: particle-steps per second and core for the time estimate "
                   "(default: this build's on one quiet core at N = 1000-16000, docs/speed.md: " +
                       contract::format_number(kDefaultFormRate) + ", or " +
                       contract::format_number(kChannelsRate) + " with --dissipation-channels)")
      ->check(CLI::PositiveNumber);
  auto measure = std::make_shared<bool>(false);
  command->add_flag("--measure-rate", *measure,
                    "With --dry-run: measure this build's rate on this machine first (the "
                    "sweep's protocol on a packing of at most 1000 disks, 16 cycles at omega "
                    "0.1: seconds) and estimate with it instead of --rate");
  add_format_option(command, &flags->format);
  command->callback([flags, sweep, dry_run, rate, measure] {
    v1::SubmitRequest request;
    *request.mutable_spec() = sweep->to_spec();
    if (*measure && !*dry_run) {
      throw CommandError(kExitUsage, "--measure-rate: goes with --dry-run (it sizes a sweep)");
    }
    if (*dry_run) {
      const std::vector<server::FieldError> errors = server::validate_submit(request);
      if (!errors.empty()) throw CommandError(kExitUsage, "submit: " + server::describe(errors));
      print_dry_run(request, flags->format,
                    *measure      ? measure_rate(request)
                    : *rate > 0.0 ? *rate
                                  : default_rate(request));
      return;
    }
    ServiceConnection connection(flags->connection);
    v1::SubmitResponse response;
    check_rpc(connection.stub().Submit(connection.unary_context().get(), request, &response),
              "submit");
    std::cout << response.sweep_id() << std::endl;
    std::fprintf(stderr, "%d jobs (%d already computed or queued by other sweeps)\n",
                 response.jobs(), response.jobs_shared());
  });
}

void add_status(CLI::App& app) {
  auto flags = std::make_shared<CommonFlags>();
  CLI::App* command = app.add_subcommand(
      "status",
      "list sweeps, or one sweep's jobs by state, cycles done and ETA, and the workers: which "
      "jobs each holds and when it was last heard from");
  add_sweep_argument(command, flags.get(), /*required=*/false);
  flags->connection.add_to(command);
  add_format_option(command, &flags->format,
                    {{OutputFormat::kYaml, "yaml",
                      "the sweep as the server stored it, as a file that `granrheo submit "
                      "--file` submits again (--sweep-file)"}});
  auto sweep_file = std::make_shared<bool>(false);
  command->add_flag("--sweep-file", *sweep_file,
                    "Write the sweep as the server stored it, as a sweep file that `granrheo "
                    "submit --file` submits again: YAML (--format yaml, the default here) or "
                    "JSON (--format json)");
  command->callback([flags, sweep_file] {
    if (flags->format == OutputFormat::kYaml) *sweep_file = true;
    if (*sweep_file && flags->sweep_id.empty()) {
      throw CommandError(kExitUsage,
                         "--format yaml and --sweep-file write one sweep's file: name the sweep "
                         "(granrheo status SWEEP --format yaml > sweep.yaml)");
    }
    if (*sweep_file && flags->format == OutputFormat::kCsv) {
      throw CommandError(kExitUsage,
                         "--sweep-file: a sweep file is YAML or JSON (--format yaml or json), "
                         "not csv");
    }
    ServiceConnection connection(flags->connection);
    const bool readable = flags->format == OutputFormat::kTable;
    if (flags->sweep_id.empty()) {
      v1::ListSweepsResponse response;
      check_rpc(connection.stub().ListSweeps(connection.unary_context().get(), {}, &response),
                "status");
      std::vector<const v1::SweepStatus*> sweeps;
      for (const v1::SweepStatus& sweep : response.sweeps()) sweeps.push_back(&sweep);
      write_table(status_table(sweeps, readable), flags->format);
      if (readable) write_workers(response.workers(), "has called this server since it started");
      return;
    }
    v1::GetSweepRequest request;
    request.set_sweep_id(flags->sweep_id);
    v1::SweepStatus sweep;
    check_rpc(connection.stub().GetSweep(connection.unary_context().get(), request, &sweep),
              "status " + flags->sweep_id);
    if (*sweep_file) {
      std::cout << SweepFlags::to_file(
          sweep.spec(),
          "granrheo sweep " + sweep.sweep_id() +
              (sweep.name().empty() ? "" : " (" + common::escape_text(sweep.name()) + ")") +
              " as the server stored it.\n`granrheo submit --file FILE` "
              "submits the same jobs again (those already computed are shared).",
          /*json=*/flags->format == OutputFormat::kJson);
      return;
    }
    write_table(status_table({&sweep}, readable), flags->format);
    if (readable) {
      write_workers(sweep.workers(), sweep.finished() ? "holds a job of this sweep (it is finished)"
                                                      : "holds a job of this sweep");
    }
    for (const std::string& error : sweep.errors()) {
      std::fprintf(stderr, "failed job: %s\n", common::escape_text(error).c_str());
    }
  });
}

void add_watch(CLI::App& app) {
  auto flags = std::make_shared<CommonFlags>();
  CLI::App* command = app.add_subcommand(
      "watch", "show a sweep's progress until it ends (exit 0: all done, 5: a job failed)");
  add_sweep_argument(command, flags.get());
  command
      ->add_option("--idle-warning-seconds", flags->idle_warning_seconds,
                   "say so when jobs have waited this long with none leased (no worker)")
      ->check(CLI::Range(1.0, 86400.0))
      ->capture_default_str();
  flags->connection.add_to(command);
  command->callback([flags] {
    ServiceConnection connection(flags->connection);
    const auto context = connection.stream_context();
    const int exit_code =
        watch_sweep(connection, context.get(), flags->sweep_id, flags->idle_warning_seconds);
    if (exit_code != kExitOk) {
      throw CommandError(exit_code,
                         "sweep " + flags->sweep_id + " ended with failed or cancelled jobs");
    }
  });
}

void add_results(CLI::App& app) {
  auto flags = std::make_shared<CommonFlags>();
  CLI::App* command = app.add_subcommand(
      "results",
      "one row per (omega, phi, mu, gamma0): G', G'', A/(gamma0 d0)^2 with standard errors");
  add_sweep_argument(command, flags.get());
  flags->connection.add_to(command);
  add_format_option(command, &flags->format);
  command->callback([flags] {
    ServiceConnection connection(flags->connection);
    v1::ResultsRequest request;
    request.set_sweep_id(flags->sweep_id);
    v1::ResultsResponse response;
    check_rpc(connection.stub().Results(connection.unary_context().get(), request, &response),
              "results " + flags->sweep_id);
    write_table(results_table(response, flags->format == OutputFormat::kTable), flags->format);
    if (!response.complete()) {
      std::fprintf(stderr, "sweep %s is not finished: rows hold the samples done so far\n",
                   flags->sweep_id.c_str());
    }
  });
}

// The sweep and the grid point of one of its jobs, and the connection (cycles, trajectories).
void add_job_options(CLI::App* command, CommonFlags* flags) {
  add_sweep_argument(command, flags);
  command->add_option("--mu", flags->mu, "the job's mu")->required();
  command->add_option("--gamma0", flags->gamma0, "the job's gamma0")->required();
  command->add_option("--omega", flags->omega,
                      "the job's omega (needed when the sweep lists several)");
  command->add_option("--phi", flags->phi, "the job's phi (needed when the sweep lists several)");
  command->add_option("--sample", flags->sample, "0-based sample index")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  flags->connection.add_to(command);
}

// The request naming the job that add_job_options selected (CyclesRequest, TrajectoriesRequest).
template <class Request>
Request job_request(const CommonFlags& flags) {
  Request request;
  request.set_sweep_id(flags.sweep_id);
  request.set_mu(flags.mu);
  request.set_gamma0(flags.gamma0);
  if (flags.omega) request.set_omega(*flags.omega);
  if (flags.phi) request.set_phi(*flags.phi);
  request.set_sample(flags.sample);
  return request;
}

void add_cycles(CLI::App& app) {
  auto flags = std::make_shared<CommonFlags>();
  CLI::App* command = app.add_subcommand("cycles", "per-cycle observables of one job of a sweep");
  add_job_options(command, flags.get());
  add_format_option(command, &flags->format);
  command->callback([flags] {
    const auto request = job_request<v1::CyclesRequest>(*flags);
    ServiceConnection connection(flags->connection);
    v1::CyclesResponse response;
    check_rpc(connection.stub().Cycles(connection.unary_context().get(), request, &response),
              "cycles " + flags->sweep_id);
    write_table(cycles_table(response, flags->format == OutputFormat::kTable), flags->format);
  });
}

}  // namespace

// One row per sample of a traced particle: its non-affine trajectory x~ = x - gamma y, y~ = y
// (unwrapped, d0) at time t (t0), over the job's last two cycles.
Table trajectories_table(const v1::TrajectoriesResponse& response, bool readable) {
  Table table({"particle", "t", "x", "y"});
  for (const v1::Trajectory& trajectory : response.trajectories()) {
    for (const v1::TrajectorySample& sample : trajectory.samples()) {
      table.add_row({std::to_string(trajectory.particle()), format_number(sample.t(), readable),
                     format_number(sample.x(), readable), format_number(sample.y(), readable)});
    }
  }
  return table;
}

namespace {

// The trajectories as extended XYZ (OVITO, ASE): one frame per sample time, each frame the
// particle count, a comment line naming the columns and the time, and one row per traced
// particle: its index and non-affine position x~, y~ (d0), z = 0. The positions are unwrapped,
// so the frames have no cell (pbc all false). Throws CommandError when the particles were not
// sampled at the same times (a frame needs them all).
void write_trajectories_xyz(const v1::TrajectoriesResponse& response, std::ostream& out) {
  if (response.trajectories().empty()) return;
  const v1::Trajectory& first = response.trajectories(0);
  for (const v1::Trajectory& trajectory : response.trajectories()) {
    bool same = trajectory.samples_size() == first.samples_size();
    for (int i = 0; same && i < first.samples_size(); ++i) {
      same = trajectory.samples(i).t() == first.samples(i).t();
    }
    if (!same) {
      throw CommandError(kExitServer, "trajectories: particle " +
                                          std::to_string(trajectory.particle()) +
                                          " was sampled at other times than particle " +
                                          std::to_string(first.particle()) +
                                          ": no XYZ frame holds both (use --format csv)");
    }
  }
  for (int i = 0; i < first.samples_size(); ++i) {
    out << response.trajectories_size() << "\n"
        << "Properties=id:I:1:pos:R:3 Time=" << format_exact(first.samples(i).t())
        << " pbc=\"F F F\" Positions=non-affine\n";
    for (const v1::Trajectory& trajectory : response.trajectories()) {
      const v1::TrajectorySample& sample = trajectory.samples(i);
      out << trajectory.particle() << " " << format_exact(sample.x()) << " "
          << format_exact(sample.y()) << " 0\n";
    }
  }
  out.flush();
}

void add_trajectories(CLI::App& app) {
  auto flags = std::make_shared<CommonFlags>();
  CLI::App* command = app.add_subcommand(
      "trajectories",
      "non-affine trajectories x~, y~ (d0) against t (t0) of the particles a job traced "
      "(submit --trajectory-particles) over its last two cycles: one row per sample, or with "
      "--format xyz one extended XYZ frame per sample time (OVITO)");
  add_job_options(command, flags.get());
  add_format_option(command, &flags->format,
                    {{OutputFormat::kXyz, "xyz", "extended XYZ frames, one per sample time"}});
  command->callback([flags] {
    const auto request = job_request<v1::TrajectoriesRequest>(*flags);
    ServiceConnection connection(flags->connection);
    v1::TrajectoriesResponse response;
    check_rpc(connection.stub().Trajectories(connection.unary_context().get(), request, &response),
              "trajectories " + flags->sweep_id);
    if (response.trajectories_size() == 0) {
      std::fprintf(stderr,
                   "the job traced no particle (submit --trajectory-particles) or has not "
                   "finished\n");
    }
    if (flags->format == OutputFormat::kXyz) {
      write_trajectories_xyz(response, std::cout);
      return;
    }
    write_table(trajectories_table(response, flags->format == OutputFormat::kTable), flags->format);
  });
}

}  // namespace

std::string job_state_text(v1::JobState state) {
  std::string name = v1::JobState_Name(state);
  std::transform(name.begin(), name.end(), name.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return name;
}

// One row per job of the sweep: grid point, sample and seed, state, attempts, the worker
// holding it, cycles done of the total, the row's last change (UTC) and the last error.
// Readable tables show omega and phi only where the jobs vary them.
Table jobs_table(const v1::ListJobsResponse& response, bool readable) {
  bool omega_varies = !readable, phi_varies = !readable;
  for (const v1::JobInfo& job : response.jobs()) {
    omega_varies |= job.omega() != response.jobs(0).omega();
    phi_varies |= job.phi() != response.jobs(0).phi();
  }
  std::vector<std::string> columns{"job_id"};
  if (omega_varies) columns.push_back("omega");
  if (phi_varies) columns.push_back("phi");
  // For a terminal, within 100 columns: cycles as done/total, the update as how long ago, the
  // error cut (CSV and JSON have every column in full).
  const std::vector<const char*> readable_columns{
      "mu", "gamma0", "sample", "state", "attempts", "worker", "cycles", "updated", "error"};
  const std::vector<const char*> all_columns{"mu",           "gamma0",      "sample", "seed",
                                             "state",        "attempts",    "worker", "cycles_done",
                                             "cycles_total", "last_update", "error"};
  for (const char* column : readable ? readable_columns : all_columns) columns.push_back(column);
  Table table(columns);
  for (const v1::JobInfo& job : response.jobs()) {
    std::vector<std::string> cells{job.job_id()};
    if (omega_varies) cells.push_back(format_number(job.omega(), readable));
    if (phi_varies) cells.push_back(format_number(job.phi(), readable));
    if (readable) {
      for (std::string& cell : std::vector<std::string>{
               format_number(job.mu(), true), format_number(job.gamma0(), true),
               std::to_string(job.sample()), job_state_text(job.state()),
               std::to_string(job.attempts()), clipped(job.worker_id(), 16),
               fraction_text(job.cycles_done(), job.cycles_total()),
               time_ago(job.updated_unix_ms()), clipped(common::escape_text(job.error()), 24)}) {
        cells.push_back(std::move(cell));
      }
      table.add_row(std::move(cells));
      continue;
    }
    for (std::string& cell : std::vector<std::string>{
             format_number(job.mu(), readable), format_number(job.gamma0(), readable),
             std::to_string(job.sample()), std::to_string(job.seed()), job_state_text(job.state()),
             std::to_string(job.attempts()), job.worker_id(), std::to_string(job.cycles_done()),
             std::to_string(job.cycles_total()), format_utc_time(job.updated_unix_ms()),
             common::escape_text(job.error())}) {
      cells.push_back(std::move(cell));
    }
    table.add_row(std::move(cells));
  }
  return table;
}

namespace {

void add_jobs(CLI::App& app) {
  auto flags = std::make_shared<CommonFlags>();
  CLI::App* command = app.add_subcommand(
      "jobs",
      "one row per job of a sweep: grid point, sample, state, attempts, the worker holding it, "
      "cycles done, last update (UTC), error");
  add_sweep_argument(command, flags.get());
  flags->connection.add_to(command);
  add_format_option(command, &flags->format);
  command->callback([flags] {
    ServiceConnection connection(flags->connection);
    v1::ListJobsRequest request;
    request.set_sweep_id(flags->sweep_id);
    v1::ListJobsResponse response;
    check_rpc(connection.stub().ListJobs(connection.unary_context().get(), request, &response),
              "jobs " + flags->sweep_id);
    write_table(jobs_table(response, flags->format == OutputFormat::kTable), flags->format);
  });
}

void add_cancel(CLI::App& app) {
  auto flags = std::make_shared<CommonFlags>();
  CLI::App* command = app.add_subcommand("cancel", "cancel a sweep's queued and running jobs");
  add_sweep_argument(command, flags.get());
  flags->connection.add_to(command);
  command->callback([flags] {
    ServiceConnection connection(flags->connection);
    v1::CancelRequest request;
    request.set_sweep_id(flags->sweep_id);
    v1::CancelResponse response;
    check_rpc(connection.stub().Cancel(connection.unary_context().get(), request, &response),
              "cancel " + flags->sweep_id);
    std::fprintf(stderr, "cancelled %d jobs of sweep %s\n", response.jobs_cancelled(),
                 flags->sweep_id.c_str());
  });
}

}  // namespace

void add_format_option(CLI::App* command, OutputFormat* format,
                       const std::vector<ExtraFormat>& extra) {
  std::map<std::string, OutputFormat> names{
      {"table", OutputFormat::kTable}, {"csv", OutputFormat::kCsv}, {"json", OutputFormat::kJson}};
  std::string help = "table, csv or json";
  for (const ExtraFormat& format : extra) {
    names[format.name] = format.format;
    help += std::string("; ") + format.name + ": " + format.help;
  }
  command->add_option("--format", *format, help)
      ->transform(CLI::CheckedTransformer(names, CLI::ignore_case))
      ->default_str("table");
}

void write_table(const Table& table, OutputFormat format) {
  switch (format) {
    case OutputFormat::kTable:
      table.write_text(std::cout);
      break;
    case OutputFormat::kCsv:
      table.write_csv(std::cout);
      break;
    case OutputFormat::kJson:
      table.write_json(std::cout);
      break;
    case OutputFormat::kXyz:
    case OutputFormat::kYaml:
      throw std::logic_error("write_table: a table has no XYZ or YAML form");
  }
  std::cout.flush();
}

namespace {

// "mean ± se" with the standard error to two significant digits; the mean alone with one
// sample (no standard error); "" with none.
std::string estimate_text(const v1::Estimate* estimate) {
  if (!estimate) return "";
  std::string text = format_readable(estimate->mean(), 5);
  if (estimate->has_standard_error()) {
    text += " ± " + format_readable(estimate->standard_error(), 2);
  }
  return text;
}

// What a reader needs first, in under 100 columns: the grid point, the samples, the three
// observables with their standard errors, the phase. `failed` only when a sample failed.
Table readable_results_table(const v1::ResultsResponse& results) {
  bool any_failed = false, omega_varies = false, phi_varies = false;
  for (const v1::ResultRow& row : results.rows()) {
    any_failed |= row.failed_samples() > 0;
    omega_varies |= row.omega() != results.rows(0).omega();
    phi_varies |= row.phi() != results.rows(0).phi();
  }
  std::vector<std::string> columns;
  if (omega_varies) columns.push_back("omega");
  if (phi_varies) columns.push_back("phi");
  for (const char* column : {"mu", "gamma0", "n", "G' (kn)", "G'' (kn)", "A/(g0 d0)^2", "phase"}) {
    columns.push_back(column);
  }
  if (any_failed) columns.push_back("failed");
  Table table(columns);
  for (const v1::ResultRow& row : results.rows()) {
    const bool has_samples = row.samples() > 0;
    std::vector<std::string> cells;
    if (omega_varies) cells.push_back(format_readable(row.omega()));
    if (phi_varies) cells.push_back(format_readable(row.phi()));
    for (std::string& cell : std::vector<std::string>{
             format_readable(row.mu()), format_readable(row.gamma0()),
             std::to_string(row.samples()),
             estimate_text(has_samples ? &row.storage_modulus() : nullptr),
             estimate_text(has_samples ? &row.loss_modulus() : nullptr),
             estimate_text(has_samples ? &row.loop_area() : nullptr), row.phase()}) {
      cells.push_back(std::move(cell));
    }
    if (any_failed) cells.push_back(std::to_string(row.failed_samples()));
    table.add_row(std::move(cells));
  }
  return table;
}

}  // namespace

Table results_table(const v1::ResultsResponse& results, bool readable) {
  if (readable) return readable_results_table(results);
  Table table({"mu", "gamma0", "samples", "storage_modulus", "storage_modulus_se", "loss_modulus",
               "loss_modulus_se", "loop_area", "loop_area_se", "storage_ratio", "storage_ratio_se",
               "diffusion", "diffusion_se", "phase", "reversible", "reversible_samples",
               "irreversible_samples", "unknown_samples", "failed_samples", "omega", "phi",
               // Provenance: the protocol every row ran with and the seeds of its samples.
               "n_particles", "dt", "cycles", "contact_law", "equations", "sweep_samples",
               "base_seed",
               // With --linear-response: G'_0 from the stiffness matrices, and G'/G'_0 with it.
               "linear_response_modulus", "linear_response_modulus_se", "linear_response_ratio",
               "linear_response_ratio_se",
               // The builds that computed the row's samples, distinct, in sample order.
               "build_version"});
  const v1::Protocol& protocol = results.protocol();
  for (const v1::ResultRow& row : results.rows()) {
    std::vector<std::string> cells{format_exact(row.mu()), format_exact(row.gamma0()),
                                   std::to_string(row.samples())};
    const bool has_samples = row.samples() > 0;
    add_estimate(&cells, has_samples ? &row.storage_modulus() : nullptr, false);
    add_estimate(&cells, has_samples ? &row.loss_modulus() : nullptr, false);
    add_estimate(&cells, has_samples ? &row.loop_area() : nullptr, false);
    add_estimate(&cells, row.has_storage_ratio() ? &row.storage_ratio() : nullptr, false);
    add_estimate(&cells, row.has_diffusion() ? &row.diffusion() : nullptr, false);
    cells.push_back(row.phase());
    cells.push_back(has_samples ? (row.reversible() ? "1" : "0") : "");
    cells.push_back(std::to_string(row.reversible_samples()));
    cells.push_back(std::to_string(row.irreversible_samples()));
    cells.push_back(std::to_string(row.unknown_samples()));
    cells.push_back(std::to_string(row.failed_samples()));
    cells.push_back(format_exact(row.omega()));
    cells.push_back(format_exact(row.phi()));
    cells.push_back(std::to_string(protocol.n_particles()));
    cells.push_back(format_exact(protocol.dt()));
    cells.push_back(std::to_string(protocol.cycles()));
    cells.push_back(contract::to_string(protocol.contact_law()));
    cells.push_back(contract::to_string(protocol.equations()));
    cells.push_back(std::to_string(results.samples()));
    cells.push_back(std::to_string(results.base_seed()));
    add_estimate(&cells,
                 row.has_linear_response_modulus() ? &row.linear_response_modulus() : nullptr,
                 false);
    add_estimate(&cells, row.has_linear_response_ratio() ? &row.linear_response_ratio() : nullptr,
                 false);
    std::string builds;
    for (const std::string& build : row.build_versions()) {
      builds += (builds.empty() ? "" : " ") + build;
    }
    cells.push_back(std::move(builds));
    table.add_row(std::move(cells));
  }
  return table;
}

int watch_sweep(ServiceConnection& connection, grpc::ClientContext* context,
                const std::string& sweep_id, double idle_warning_seconds) {
  v1::WatchRequest request;
  request.set_sweep_id(sweep_id);
  auto stream = connection.stub().Watch(context, request);
  std::unique_ptr<ProgressBar> bar;
  v1::SweepStatus status;
  bool finished = false;
  // Since when jobs have waited with none leased (the server sends a status every second at
  // least, so the wait is measured even when nothing changes).
  auto idle_since = std::chrono::steady_clock::now();
  bool idle_said = false;
  while (stream->Read(&status)) {
    if (!bar) bar = std::make_unique<ProgressBar>("sweep", status.cycles_total(), "cycles");
    const auto now = std::chrono::steady_clock::now();
    if (status.jobs_leased() > 0 || status.jobs_queued() == 0) {
      idle_since = now;
      idle_said = false;
    } else if (!idle_said &&
               std::chrono::duration<double>(now - idle_since).count() >= idle_warning_seconds) {
      bar->note("no worker has leased a job of sweep " + sweep_id + " for " +
                ProgressBar::format_duration(idle_warning_seconds) + " (" +
                std::to_string(status.jobs_queued()) +
                " queued): is a granrheo-worker running against this server?");
      idle_said = true;
    }
    bar->update(
        static_cast<double>(status.cycles_done()),
        std::to_string(status.jobs_done()) + "/" + std::to_string(status.jobs_total()) +
            " jobs done" +
            (status.jobs_failed() > 0 ? ", " + std::to_string(status.jobs_failed()) + " failed"
                                      : std::string()));
    if (status.finished()) {
      finished = true;
      break;
    }
  }
  if (finished) {
    context->TryCancel();
  }
  const grpc::Status end = stream->Finish();
  if (!finished) {
    if (end.ok()) {
      throw CommandError(kExitServer, "watch " + sweep_id + ": the stream ended early");
    }
    throw_rpc_error(end, "watch " + sweep_id);
  }
  if (bar) bar->finish();
  std::fprintf(stderr, "sweep %s: %d done, %d failed, %d cancelled of %d jobs\n", sweep_id.c_str(),
               status.jobs_done(), status.jobs_failed(), status.jobs_cancelled(),
               status.jobs_total());
  for (const std::string& error : status.errors()) {
    std::fprintf(stderr, "failed job: %s\n", common::escape_text(error).c_str());
  }
  return status.jobs_done() == status.jobs_total() ? kExitOk : kExitFailed;
}

void add_service_commands(CLI::App& app) {
  add_submit(app);
  add_status(app);
  add_watch(app);
  add_results(app);
  add_cycles(app);
  add_trajectories(app);
  add_jobs(app);
  add_cancel(app);
  add_local_command(app);
  add_dashboard_command(app);
}

}  // namespace granrheo::client
