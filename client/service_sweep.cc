#include "client/service_sweep.h"

#include <CLI/CLI.hpp>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <tuple>

#include "client/commands.h"
#include "client/protocol_options.h"
#include "client/sweep_file.h"
#include "client/table.h"
#include "granrheo/contract/job_params.h"
#include "granrheo/contract/params.h"

namespace granrheo::client {
namespace {

// A grid this long is a typo, not a sweep; the server caps the total job count anyway.
constexpr int kMaxGridCount = 1000;

std::string trim(const std::string& text) {
  const auto first = text.find_first_not_of(" \t");
  if (first == std::string::npos) return {};
  return text.substr(first, text.find_last_not_of(" \t") - first + 1);
}

double parse_value(const std::string& field, const std::string& text) {
  const std::string item = trim(text);
  double value = 0;
  const char* end = item.data() + item.size();
  const auto [ptr, ec] = std::from_chars(item.data(), end, value);
  if (item.empty() || ec != std::errc() || ptr != end || !std::isfinite(value)) {
    throw CommandError(kExitUsage,
                       field + ": \"" + item +
                           "\" is not a finite number (a grid is a list "
                           "like 0.1,0.5,1 or a log range start:stop:count like 1e-4:1e-1:4)");
  }
  return value;
}

double round_to_12_digits(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%.12g", value);
  return std::strtod(text, nullptr);
}

void append_log_range(const std::string& field, const std::string& item,
                      std::vector<double>* values) {
  const auto first_colon = item.find(':');
  const auto second_colon = item.find(':', first_colon + 1);
  if (second_colon == std::string::npos || item.find(':', second_colon + 1) != std::string::npos) {
    throw CommandError(kExitUsage, field + ": \"" + item + "\" is not start:stop:count");
  }
  const double start = parse_value(field, item.substr(0, first_colon));
  const double stop =
      parse_value(field, item.substr(first_colon + 1, second_colon - first_colon - 1));
  const double count_value = parse_value(field, item.substr(second_colon + 1));
  const int count = static_cast<int>(count_value);
  if (count != count_value || count < 2 || count > kMaxGridCount) {
    throw CommandError(kExitUsage, field + ": the count of \"" + item +
                                       "\" must be a whole number in [2, " +
                                       std::to_string(kMaxGridCount) + "]");
  }
  if (!(start > 0) || !(stop > 0)) {
    throw CommandError(kExitUsage, field + ": a log-spaced range needs start > 0 and stop > 0 (\"" +
                                       item + "\"); list 0 on its own, e.g. 0,0.01:1:3");
  }
  const double log_start = std::log(start), log_stop = std::log(stop);
  for (int i = 0; i < count; ++i) {
    const double value = i == 0 ? start
                         : i == count - 1
                             ? stop
                             : std::exp(log_start + (log_stop - log_start) * i / (count - 1));
    values->push_back(round_to_12_digits(value));
  }
}

}  // namespace

std::vector<double> parse_grid(const std::string& field, const std::string& text) {
  std::vector<double> values;
  std::size_t begin = 0;
  while (true) {
    const std::size_t comma = text.find(',', begin);
    const std::string item = trim(text.substr(begin, comma - begin));
    if (item.find(':') != std::string::npos) {
      append_log_range(field, item, &values);
    } else {
      values.push_back(parse_value(field, item));
    }
    if (comma == std::string::npos) break;
    begin = comma + 1;
  }
  return values;
}

void SweepFlags::add_to(CLI::App* command) {
  const std::size_t first = command->get_options().size();
  CLI::Option* mu = add_exact_option(command, "--mu", mu_,
                                     "friction coefficients: list or start:stop:count (required, "
                                     "here or in the --file)");
  CLI::Option* gamma0 =
      add_exact_option(command, "--gamma0", gamma0_,
                       "strain amplitudes: list or start:stop:count (required, here or in the "
                       "--file)");
  add_exact_option(command, "--samples", samples_, "samples (seeds) per grid point");
  add_exact_option(command, "--seed", seed_, "base seed: samples use seed .. seed+samples-1");
  add_exact_option(command, "--name", name_, "a name for the sweep");
  add_exact_option(command, "--priority", priority_, "higher runs first");
  add_protocol_options(command, &params_, &choices_);
  // omega and phi are axes here: the protocol's single-valued options give way to grids with
  // the same help, and one value means what it means to `granrheo run`.
  grid_options_ = {mu, gamma0};
  for (auto [flag, variable, axis] :
       {std::tuple{"--omega", &omega_, "omega"}, std::tuple{"--phi", &phi_, "phi"}}) {
    CLI::Option* single = command->get_option(flag);
    const std::string help = single->get_description() + "; a list or start:stop:count makes " +
                             axis + " a sweep axis. Default: " + single->get_default_str();
    command->remove_option(single);
    grid_options_.push_back(
        command->add_option(flag, *variable, help)->default_function([variable] {
          return *variable;
        }));
  }
  const std::vector<CLI::Option*> options = command->get_options();
  sweep_options_.assign(options.begin() + first, options.end());
  command
      ->add_option("--file", file_,
                   "a sweep file (YAML or JSON) holding any of these flags without their "
                   "dashes (mu: [0.1, 0.5], N: 4000, early-stop: true ...); a flag given here "
                   "overrides the file. `granrheo status SWEEP --format yaml` writes one.")
      ->check(CLI::ExistingFile);
}

v1::SweepSpec SweepFlags::to_spec() {
  if (!file_.empty()) read_sweep_file(file_, sweep_options_, grid_options_);
  for (auto [flag, grid] : {std::pair{"--mu", &mu_}, std::pair{"--gamma0", &gamma0_}}) {
    if (grid->empty()) {
      throw CommandError(kExitUsage, std::string(flag) +
                                         " is required: a list or start:stop:count, as a flag "
                                         "or in the --file");
    }
  }
  v1::SweepSpec spec;
  spec.set_name(name_);
  spec.set_priority(priority_);
  spec.set_samples(samples_);
  spec.set_base_seed(seed_);
  for (double mu : parse_grid("mu", mu_)) spec.add_mu(mu);
  for (double gamma0 : parse_grid("gamma0", gamma0_)) spec.add_gamma0(gamma0);
  if (samples_ < 1) {
    throw CommandError(kExitUsage, "samples: must be >= 1, got " + std::to_string(samples_));
  }

  // Every job of the grid goes through the engine's own range checks (the worker will run
  // exactly these parameters), so the first bad field is named before any server is asked.
  contract::Params params = with_choices(params_, choices_);
  const std::vector<double> omegas =
      omega_.empty() ? std::vector<double>{params.omega} : parse_grid("omega", omega_);
  const std::vector<double> phis =
      phi_.empty() ? std::vector<double>{params.phi} : parse_grid("phi", phi_);
  // One value is the protocol's own field, as before the axes existed (the same jobs and
  // hashes); several are the spec's lists, with the protocol's field unset.
  if (omegas.size() == 1) params.omega = omegas.front();
  if (phis.size() == 1) params.phi = phis.front();
  *spec.mutable_protocol() = contract::to_protocol(params);
  if (omegas.size() > 1) {
    spec.mutable_protocol()->clear_omega();
    for (double omega : omegas) spec.add_omega(omega);
  }
  if (phis.size() > 1) {
    spec.mutable_protocol()->clear_phi();
    for (double phi : phis) spec.add_phi(phi);
  }
  for (double omega : omegas) {
    for (double phi : phis) {
      for (double mu : spec.mu()) {
        for (double gamma0 : spec.gamma0()) {
          params.omega = omega;
          params.phi = phi;
          params.mu = mu;
          params.gamma0 = gamma0;
          check_params(params);
        }
      }
    }
  }
  return spec;
}

namespace {

std::string joined(const google::protobuf::RepeatedField<double>& values) {
  std::string text;
  for (double value : values) text += (text.empty() ? "" : ",") + format_exact(value);
  return text;
}

}  // namespace

void SweepFlags::set_from(const v1::SweepSpec& spec) {
  name_ = spec.name();
  priority_ = spec.priority();
  samples_ = spec.samples();
  seed_ = spec.base_seed() == 0 ? 1 : spec.base_seed();
  mu_ = joined(spec.mu());
  gamma0_ = joined(spec.gamma0());
  params_ = contract::Params();
  contract::apply_protocol(spec.protocol(), &params_);
  choices_.contact_law = contract::to_string(params_.contact_law);
  choices_.equations = contract::to_string(params_.equations);
  omega_ = spec.omega().empty() ? format_exact(params_.omega) : joined(spec.omega());
  phi_ = spec.phi().empty() ? format_exact(params_.phi) : joined(spec.phi());
}

std::string SweepFlags::to_file(const v1::SweepSpec& spec, const std::string& comment, bool json) {
  CLI::App command;
  SweepFlags flags;
  flags.add_to(&command);
  flags.set_from(spec);
  return write_sweep_file(flags.sweep_options_, flags.grid_options_, comment, json);
}

}  // namespace granrheo::client
