// Pieces of the service subcommands (service_commands.cc) that `granrheo local`
// (embedded.cc) shares: the output format flag, the results table and the watch loop.
#pragma once

#include <string>
#include <vector>

#include "client/service_client.h"
#include "client/table.h"
#include "granrheo.pb.h"

namespace CLI {
class App;
}

namespace granrheo::client {

// kXyz: extended XYZ frames (`trajectories` only); kYaml: a sweep file (`status SWEEP` only).
enum class OutputFormat { kTable, kCsv, kJson, kXyz, kYaml };

// Registers --format table|csv|json (and the `extra` formats, each with the help that says
// what it writes) on `command`, writing into `format`.
struct ExtraFormat {
  OutputFormat format;
  const char* name;
  const char* help;
};
void add_format_option(CLI::App* command, OutputFormat* format,
                       const std::vector<ExtraFormat>& extra = {});
// Writes the table to stdout: aligned text, CSV or JSON. REQUIRES: format is a table's.
void write_table(const Table& table, OutputFormat format);

// One row per (omega, phi, mu, gamma0): columns mu, gamma0, samples, storage_modulus(_se),
// loss_modulus(_se), loop_area(_se), storage_ratio(_se), diffusion(_se), phase, reversible
// (1 or 0), reversible/irreversible/unknown/failed_samples, omega, phi, then the provenance:
// n_particles, dt, cycles, contact_law, equations, sweep_samples, base_seed, then
// linear_response_modulus(_se), linear_response_ratio(_se) and build_version (the samples'
// distinct builds in sample order, joined by spaces). Full precision (format_exact) unless
// `readable`: the short table for a terminal, which shows omega and phi only where the rows
// vary them and leaves out the provenance.
Table results_table(const v1::ResultsResponse& results, bool readable);

// The tables that `status`, `cycles`, `trajectories` and `jobs` write (service_commands.cc),
// shared with `granrheo dashboard` (dashboard.cc), which serves them as JSON and CSV.
Table status_table(const std::vector<const v1::SweepStatus*>& sweeps, bool readable);
Table cycles_table(const v1::CyclesResponse& response, bool readable);
Table trajectories_table(const v1::TrajectoriesResponse& response, bool readable);
Table jobs_table(const v1::ListJobsResponse& response, bool readable);
// A job state as the CLI writes it: "queued", "leased", "done", "failed", "cancelled".
std::string job_state_text(v1::JobState state);

// Follows the sweep through the server's Watch stream with a progress bar on stderr until it
// ends. Returns kExitOk when every job is done, kExitFailed when a job failed or was
// cancelled; throws CommandError when the stream breaks before the end. `context` comes from
// connection.stream_context() (cancelling it from another thread ends the wait). When jobs
// wait and none has been leased for `idle_warning_seconds`, says once on stderr that no
// worker is taking them (again after a job is leased and the wait starts over).
int watch_sweep(ServiceConnection& connection, grpc::ClientContext* context,
                const std::string& sweep_id, double idle_warning_seconds = 60.0);

// `granrheo local` (embedded.cc).
void add_local_command(CLI::App& app);
// `granrheo dashboard` (dashboard.cc).
void add_dashboard_command(CLI::App& app);

}  // namespace granrheo::client
