#include "client/service_sweep.h"

#include <CLI/CLI.hpp>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <tuple>

#include "client/commands.h"
#include "client/protocol_options.h"
#include "granrheo/engine/params.h"
#include "worker/job_params.h"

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
  command->add_option("--mu", mu_, "friction coefficients: list or start:stop:count")->required();
  command->add_option("--gamma0", gamma0_, "strain amplitudes: list or start:stop:count")
      ->required();
  command->add_option("--samples", samples_, "samples (seeds) per grid point")
      ->capture_default_str();
  command->add_option("--seed", seed_, "base seed: samples use seed .. seed+samples-1")
      ->capture_default_str();
  command->add_option("--name", name_, "a name for the sweep");
  command->add_option("--priority", priority_, "higher runs first")->capture_default_str();
  add_protocol_options(command, &params_, &choices_);
  // omega and phi are axes here: the protocol's single-valued options give way to grids with
  // the same help, and one value means what it means to `granrheo run`.
  for (auto [flag, variable, axis] :
       {std::tuple{"--omega", &omega_, "omega"}, std::tuple{"--phi", &phi_, "phi"}}) {
    CLI::Option* single = command->get_option(flag);
    const std::string help = single->get_description() + "; a list or start:stop:count makes " +
                             axis + " a sweep axis. Default: " + single->get_default_str();
    command->remove_option(single);
    command->add_option(flag, *variable, help);
  }
}

v1::SweepSpec SweepFlags::to_spec() const {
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
  engine::Params params = with_choices(params_, choices_);
  const std::vector<double> omegas =
      omega_.empty() ? std::vector<double>{params.omega} : parse_grid("omega", omega_);
  const std::vector<double> phis =
      phi_.empty() ? std::vector<double>{params.phi} : parse_grid("phi", phi_);
  // One value is the protocol's own field, as before the axes existed (the same jobs and
  // hashes); several are the spec's lists, with the protocol's field unset.
  if (omegas.size() == 1) params.omega = omegas.front();
  if (phis.size() == 1) params.phi = phis.front();
  *spec.mutable_protocol() = worker::to_protocol(params);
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

}  // namespace granrheo::client
