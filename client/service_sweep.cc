#include "client/service_sweep.h"

#include <CLI/CLI.hpp>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "client/commands.h"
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

// Sets a proto field only when its flag was given, so that the server's defaults apply.
template <typename Setter, typename Value>
void set_if_given(const CLI::Option* option, const Value& value, Setter setter) {
  if (option->count() > 0) setter(value);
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
  n_particles_option_ = command->add_option("--N", n_particles_, "particles (default 1000)");
  phi_option_ = command->add_option("--phi", phi_, "packing fraction (default 0.87)");
  omega_option_ = command->add_option("--omega", omega_, "angular frequency (default 1e-4)");
  dt_option_ = command->add_option("--dt", dt_, "time step (default 0.05)");
  cycles_option_ = command->add_option("--cycles", cycles_, "shear cycles (default 10)");
  kn_option_ = command->add_option("--kn", kn_, "normal stiffness (default 1)");
  kt_option_ = command->add_option("--kt", kt_, "tangential stiffness (default 0.2)");
  eta_n_option_ = command->add_option("--eta-n", eta_n_, "normal damping (default 1)");
  eta_t_option_ = command->add_option("--eta-t", eta_t_, "tangential damping (default 1)");
  contact_option_ =
      command->add_option("--contact", contact_, "tangential law: paper (default) or lammps");
  phi_initial_option_ = command->add_option("--prep-phi-initial", phi_initial_,
                                            "preparation: start phi (default 0.75)");
  phi_step_option_ = command->add_option("--prep-phi-step", phi_step_,
                                         "preparation: compression step (default 1e-4)");
  steps_per_compression_option_ =
      command->add_option("--prep-steps", steps_per_compression_,
                          "preparation: MD steps after each compression (default 20)");
  relax_max_steps_option_ =
      command->add_option("--prep-relax-max-steps", relax_max_steps_,
                          "preparation: relaxation step budget (default 2e6)");
  relax_temperature_option_ = command->add_option("--prep-relax-temperature", relax_temperature_,
                                                  "preparation: target T_K (default 1e-8)");
  msd_reference_cycle_option_ = command->add_option("--msd-reference", msd_reference_cycle_,
                                                    "MSD reference cycle n0 (default 0)");
  command
      ->add_option("--trajectory-particles", trajectory_particles_,
                   "particle ids whose non-affine trajectory is sampled")
      ->delimiter(',');
  trajectory_samples_option_ = command->add_option("--trajectory-samples", trajectory_samples_,
                                                   "trajectory samples per cycle (default 200)");
  command->add_flag("--early-stop", early_stop_, "end a job once it reaches a periodic state");
  early_stop_dr_option_ = command->add_option("--early-stop-dr", early_stop_dr_,
                                              "early stop: dr/gamma0 tolerance (default 1e-3)");
  early_stop_modulus_option_ =
      command->add_option("--early-stop-modulus", early_stop_modulus_,
                          "early stop: relative G', G'' change tolerance (default 1e-3)");
  early_stop_cycles_option_ =
      command->add_option("--early-stop-cycles", early_stop_cycles_,
                          "early stop: consecutive quiet cycles (default 3)");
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

  v1::Protocol& protocol = *spec.mutable_protocol();
  set_if_given(n_particles_option_, n_particles_, [&](int v) { protocol.set_n_particles(v); });
  set_if_given(phi_option_, phi_, [&](double v) { protocol.set_phi(v); });
  set_if_given(omega_option_, omega_, [&](double v) { protocol.set_omega(v); });
  set_if_given(dt_option_, dt_, [&](double v) { protocol.set_dt(v); });
  set_if_given(cycles_option_, cycles_, [&](int v) { protocol.set_cycles(v); });
  set_if_given(kn_option_, kn_, [&](double v) { protocol.set_kn(v); });
  set_if_given(kt_option_, kt_, [&](double v) { protocol.set_kt(v); });
  set_if_given(eta_n_option_, eta_n_, [&](double v) { protocol.set_eta_n(v); });
  set_if_given(eta_t_option_, eta_t_, [&](double v) { protocol.set_eta_t(v); });
  set_if_given(contact_option_, contact_,
               [&](const std::string& v) { protocol.set_contact_law(v); });
  v1::Preparation& preparation = *protocol.mutable_preparation();
  set_if_given(phi_initial_option_, phi_initial_,
               [&](double v) { preparation.set_phi_initial(v); });
  set_if_given(phi_step_option_, phi_step_, [&](double v) { preparation.set_phi_step(v); });
  set_if_given(steps_per_compression_option_, steps_per_compression_,
               [&](int v) { preparation.set_steps_per_compression(v); });
  set_if_given(relax_max_steps_option_, relax_max_steps_,
               [&](int64_t v) { preparation.set_relax_max_steps(v); });
  set_if_given(relax_temperature_option_, relax_temperature_,
               [&](double v) { preparation.set_relax_temperature(v); });
  set_if_given(msd_reference_cycle_option_, msd_reference_cycle_,
               [&](int v) { protocol.set_msd_reference_cycle(v); });
  for (int particle : trajectory_particles_) protocol.add_trajectory_particles(particle);
  set_if_given(trajectory_samples_option_, trajectory_samples_,
               [&](int v) { protocol.set_trajectory_samples_per_cycle(v); });
  if (early_stop_) {
    v1::EarlyStop& early_stop = *protocol.mutable_early_stop();
    early_stop.set_enabled(true);
    set_if_given(early_stop_dr_option_, early_stop_dr_,
                 [&](double v) { early_stop.set_dr_tolerance(v); });
    set_if_given(early_stop_modulus_option_, early_stop_modulus_,
                 [&](double v) { early_stop.set_modulus_tolerance(v); });
    set_if_given(early_stop_cycles_option_, early_stop_cycles_,
                 [&](int v) { early_stop.set_consecutive_cycles(v); });
  }

  // Every job of the grid goes through the engine's own range checks (the worker will run
  // exactly these parameters), so the first bad field is named before any server is asked.
  engine::Params params;
  try {
    worker::apply_protocol(protocol, &params);
  } catch (const std::invalid_argument& error) {
    throw CommandError(kExitUsage, error.what());
  }
  for (double mu : spec.mu()) {
    for (double gamma0 : spec.gamma0()) {
      params.mu = mu;
      params.gamma0 = gamma0;
      const std::vector<engine::FieldError> errors = engine::validate(params);
      if (!errors.empty()) {
        const engine::FieldError& error = errors.front();
        // The engine's messages usually start with the field's name already.
        throw CommandError(kExitUsage, error.message.rfind(error.field, 0) == 0
                                           ? error.message
                                           : error.field + ": " + error.message);
      }
    }
  }
  return spec;
}

}  // namespace granrheo::client
