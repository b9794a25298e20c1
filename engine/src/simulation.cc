// The shear run (SPEC.md "Shear protocol", "Observables"): drives Dynamics step by step and
// turns its per-step totals into per-cycle observables, checkpoints and the job result.
#include "granrheo/engine/simulation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <numbers>
#include <stdexcept>
#include <string>

#include "compensated_sum.h"
#include "dynamics.h"
#include "granrheo/contract/limits.h"
#include "granrheo/engine/errors.h"
#include "observables.h"
#include "preparation.h"
#include "serialization.h"

// Field lists for checkpoints (serialization.h finds these by argument-dependent lookup, so
// those of the contract's types live in its namespace).
namespace granrheo::contract {

template <class Archive>
void visit_fields(Archive& a, PreparationParams& p) {
  a(p.phi_initial);
  a(p.phi_step);
  a(p.steps_per_compression);
  a(p.relax_max_steps);
  a(p.relax_temperature);
}
template <class Archive>
void visit_fields(Archive& a, EarlyStop& e) {
  a(e.enabled);
  a(e.dr_tolerance);
  a(e.modulus_tolerance);
  a(e.area_tolerance);
  a(e.consecutive_cycles);
}
template <class Archive>
void visit_fields(Archive& a, Params& p) {
  a(p.n_particles);
  a(p.phi);
  a(p.seed);
  a(p.mu);
  a(p.kn);
  a(p.kt);
  a(p.eta_n);
  a(p.eta_t);
  a(p.contact_law);
  a(p.equations);
  a(p.dt);
  a(p.gamma0);
  a(p.omega);
  a(p.cycles);
  a(p.preparation);
  a(p.msd_reference_cycle);
  a(p.trajectory_particles);
  a(p.trajectory_samples_per_cycle);
  a(p.early_stop);
  a(p.linear_response);
  a(p.dissipation_channels);
}

}  // namespace granrheo::contract

namespace granrheo::engine {
template <class Archive>
void visit_fields(Archive& a, CycleObservables& c) {
  a(c.cycle);
  a(c.storage_modulus);
  a(c.loss_modulus);
  a(c.loop_area);
  a(c.loop_area_raw);
  a(c.dr);
  a(c.dr_robust);
  a(c.msd);
  a(c.work);
  a(c.dissipation);
  a(c.dissipation_normal);
  a(c.dissipation_tangential);
  a(c.dissipation_sliding);
  a(c.dissipation_frozen);
  a(c.stored_energy_change);
  a(c.contacts);
  a(c.sliding_fraction);
  a(c.pressure);
  a(c.kinetic_temperature);
  a(c.steps);
  a(c.wall_seconds);
}
template <class Archive>
void visit_fields(Archive& a, TrajectorySample& t) {
  a(t.t);
  a(t.x);
  a(t.y);
}
template <class Archive>
void visit_fields(Archive& a, Trajectory& t) {
  a(t.particle);
  a(t.samples);
}
template <class Archive>
void visit_fields(Archive& a, RelaxationReport& r) {
  a(r.ran);
  a(r.residual_before);
  a(r.residual_after);
  a(r.max_displacement);
  a(r.steps);
  a(r.wall_seconds);
}
// A job never asks for the displacement field, so `state`, dx, dy, dtheta are empty and not
// written.
template <class Archive>
void visit_fields(Archive& a, LinearResponse& r) {
  a(r.storage_modulus);
  a(r.affine_modulus);
  a(r.nonaffine_correction);
  a(r.pressure);
  a(r.contacts);
  a(r.sliding_contacts);
  a(r.rattlers);
  a(r.removed_translations);
  a(r.degrees_of_freedom);
  a(r.symmetric);
  a(r.solver_residual);
  a(r.wall_seconds);
  a(r.relaxation);
}
template <class Archive>
void visit_fields(Archive& a, JobResult& r) {
  a(r.cycles);
  a(r.storage_modulus);
  a(r.loss_modulus);
  a(r.loop_area);
  a(r.diffusion);
  a(r.dr_over_gamma0);
  a(r.reversible);
  a(r.early_stopped);
  a(r.cycles_saved);
  a(r.steps);
  a(r.wall_seconds);
  a(r.steps_per_second);
  a(r.dt_effective);
  a(r.trajectories);
  a(r.linear_response);
}

namespace {

constexpr char kCheckpointMagic[8] = {'G', 'R', 'R', 'H', 'E', 'O', 'C', 'K'};
// 2: Params gained `equations`; 3: CycleObservables `dr_robust`, EarlyStop `area_tolerance`;
// 4: Params `linear_response`, JobResult `linear_response`; 6: the list's image shifts as
// int16 box lengths.
constexpr uint32_t kCheckpointVersion = 6;
// Steps between looks at request_stop() and calls of on_progress, unless set_progress_interval.
constexpr int64_t kStopCheckInterval = 2048;
// Steps between force evaluations with diagnostics (overlap check); cycle ends always have them
// (the stored energy needs the spring energy).
constexpr int64_t kDiagnosticsInterval = 16;

uint64_t fnv1a(std::string_view bytes) {
  uint64_t hash = 1469598103934665603ULL;
  for (unsigned char byte : bytes) {
    hash ^= byte;
    hash *= 1099511628211ULL;
  }
  return hash;
}

}  // namespace

struct Simulation::State {
  contract::Params params;
  detail::Dynamics dynamics;
  int64_t steps_per_cycle = 0;
  double dt = 0.0;
  int64_t step_in_cycle = 0;  // steps done in the current cycle
  int cycles_done = 0;
  bool finished = false;
  int early_stop_streak = 0;
  // Accumulators of the cycle in progress.
  detail::CompensatedSum sigma_sin, sigma_cos, work, loss_normal, loss_tangential, loss_sliding,
      loss_frozen, pressure;
  // Contact number, sliding fraction and pressure are averaged over the diagnostic steps.
  int64_t contact_count = 0;
  int64_t sliding_count = 0;
  int64_t diagnostic_steps = 0;
  double stored_energy_at_cycle_start = 0.0;
  double cycle_wall_seconds = 0.0;  // wall time of the cycle so far (across stops)
  // Unwrapped positions by particle id at the MSD reference cycle (empty before it).
  std::vector<double> msd_reference_x, msd_reference_y;
  // Trajectory samples: the cycle in progress, the last finished cycle, and the one before.
  std::vector<Trajectory> trajectory_now, trajectory_last, trajectory_before_last;
  JobResult result;
  std::atomic<bool> stop_requested{false};
  int64_t progress_interval = kStopCheckInterval;  // set_progress_interval; not checkpointed

  template <class Archive>
  void visit(Archive& a) {
    a(dynamics);
    a(steps_per_cycle);
    a(dt);
    a(step_in_cycle);
    a(cycles_done);
    a(finished);
    a(early_stop_streak);
    for (detail::CompensatedSum* sum : {&sigma_sin, &sigma_cos, &work, &loss_normal,
                                        &loss_tangential, &loss_sliding, &loss_frozen, &pressure}) {
      a(*sum);
    }
    a(contact_count);
    a(sliding_count);
    a(diagnostic_steps);
    a(stored_energy_at_cycle_start);
    a(cycle_wall_seconds);
    a(msd_reference_x);
    a(msd_reference_y);
    a(trajectory_now);
    a(trajectory_last);
    a(trajectory_before_last);
    a(result);
  }

  double stored_energy() const {
    return dynamics.kinetic_energy() + dynamics.totals().spring_energy;
  }
  // Phase 2 pi k / M of step k of a cycle. The cycle's end (k = M) is the next cycle's start:
  // phase exactly 0, not a rounded 2 pi, so the force evaluation at t = nT sees gamma = 0.
  double phase(double k) const {
    const double steps = static_cast<double>(steps_per_cycle);
    return 2.0 * std::numbers::pi * (k >= steps ? k - steps : k) / steps;
  }
  double gamma_at(double k) const { return params.gamma0 * std::sin(phase(k)); }
  double gdot_at(double k) const { return params.gamma0 * params.omega * std::cos(phase(k)); }
  // d gdot / dt for Newton's equations; 0 under SLLOD, whose equations lack the term.
  double gddot_at(double k) const {
    return params.equations == contract::Equations::kNewton
               ? -params.omega * params.omega * gamma_at(k)
               : 0.0;
  }

  void start(const Packing& packing, const std::function<void()>& on_setup_progress = {});
  // The unwrapped positions by id, as the MSD's reference (cycle n0).
  void capture_msd_reference() {
    const int n = dynamics.size();
    msd_reference_x.assign(n, 0.0);
    msd_reference_y.assign(n, 0.0);
    for (int k = 0; k < n; ++k) {
      msd_reference_x[dynamics.particle_id(k)] = dynamics.position_s(k);
      msd_reference_y[dynamics.particle_id(k)] = dynamics.position_y(k);
    }
  }
  void begin_cycle();
  void finish_cycle(const std::function<void(const CycleObservables&)>& on_cycle);
  void sample_trajectories(int64_t k);
  void update_result();
};

void Simulation::State::start(const Packing& packing,
                              const std::function<void()>& on_setup_progress) {
  if (packing.size() != params.n_particles) {
    throw EngineError(ErrorCode::kBadPacking, "packing has " + std::to_string(packing.size()) +
                                                  " particles but n_particles is " +
                                                  std::to_string(params.n_particles));
  }
  const double period = 2.0 * std::numbers::pi / params.omega;
  // The same operations as limits::steps_per_cycle, so the bound checked is the count run.
  steps_per_cycle =
      static_cast<int64_t>(contract::limits::steps_per_cycle(params.omega, params.dt));
  dt = period / static_cast<double>(steps_per_cycle);
  dynamics =
      detail::Dynamics(packing, detail::ContactCoefficients::from(params), detail::kShearSkin);
  dynamics.book_dissipation = params.dissipation_channels;
  detail::check_box_size(packing.box_length, dynamics.max_diameter(), params.gamma0,
                         params.n_particles);
  dynamics.set_loop_area_tracking(true);
  dynamics.initialize(0.0, gdot_at(0.0), dt, gddot_at(0.0));
  result.dt_effective = dt;
  // G'_0 of the packing the shear starts from, before any shear (a packing slightly off balance
  // is relaxed on a copy first, as `granrheo linear-response` does).
  if (params.linear_response) {
    LinearResponseOptions options;
    options.on_progress = on_setup_progress;
    result.linear_response = linear_response(params, packing, options);
  }
  stored_energy_at_cycle_start = stored_energy();
  if (params.msd_reference_cycle == 0) capture_msd_reference();
  begin_cycle();
}

void Simulation::State::begin_cycle() {
  dynamics.start_loop_areas();
  for (detail::CompensatedSum* sum : {&sigma_sin, &sigma_cos, &work, &loss_normal, &loss_tangential,
                                      &loss_sliding, &loss_frozen, &pressure}) {
    sum->reset();
  }
  contact_count = 0;
  sliding_count = 0;
  diagnostic_steps = 0;
  cycle_wall_seconds = 0.0;
  step_in_cycle = 0;
  trajectory_now.clear();
  for (int particle : params.trajectory_particles) trajectory_now.push_back({particle, {}});
}

void Simulation::State::sample_trajectories(int64_t k) {
  // Samples at the k (1..M) where floor(k S / M) steps up: exactly S per cycle, the cycle's
  // end included.
  const int64_t samples = params.trajectory_samples_per_cycle;
  if ((k * samples) / steps_per_cycle == ((k - 1) * samples) / steps_per_cycle) return;
  const double t = (static_cast<double>(cycles_done) * steps_per_cycle + k) * dt;
  for (Trajectory& trajectory : trajectory_now) {
    const int slot = dynamics.slot(trajectory.particle);
    trajectory.samples.push_back({t, dynamics.position_s(slot), dynamics.position_y(slot)});
  }
}

void Simulation::State::finish_cycle(const std::function<void(const CycleObservables&)>& on_cycle) {
  const int n = params.n_particles;
  const double length = dynamics.box_length();
  const double area = length * length;
  CycleObservables c;
  c.cycle = cycles_done + 1;
  const double scale = params.omega / std::numbers::pi * dt / params.gamma0;
  c.storage_modulus = sigma_sin.value() * scale;
  c.loss_modulus = sigma_cos.value() * scale;
  const detail::CycleDisplacements displacements = detail::cycle_displacements(dynamics);
  c.loop_area_raw = displacements.loop_area;
  c.loop_area = c.loop_area_raw / (params.gamma0 * params.gamma0);
  c.dr = displacements.dr;
  c.dr_robust = displacements.dr_robust;
  if (c.cycle == params.msd_reference_cycle) capture_msd_reference();
  if (!msd_reference_x.empty()) {
    double msd = 0.0;
    for (int k = 0; k < n; ++k) {
      const double dx = dynamics.position_s(k) - msd_reference_x[dynamics.particle_id(k)];
      const double dy = dynamics.position_y(k) - msd_reference_y[dynamics.particle_id(k)];
      msd += dx * dx + dy * dy;
    }
    c.msd = msd / n;
  }
  c.work = work.value();
  if (params.dissipation_channels) {
    c.dissipation_normal = loss_normal.value();
    c.dissipation_tangential = loss_tangential.value();
    c.dissipation_sliding = loss_sliding.value();
    c.dissipation_frozen = loss_frozen.value();
    c.dissipation = *c.dissipation_normal + *c.dissipation_tangential + *c.dissipation_sliding +
                    *c.dissipation_frozen;
  }
  const double stored = stored_energy();
  c.stored_energy_change = stored - stored_energy_at_cycle_start;
  stored_energy_at_cycle_start = stored;
  // Sampled every kDiagnosticsInterval steps (and at the cycle's end).
  const double samples = static_cast<double>(diagnostic_steps);
  c.contacts = 2.0 * static_cast<double>(contact_count) / (samples * n);
  c.sliding_fraction = contact_count > 0
                           ? static_cast<double>(sliding_count) / static_cast<double>(contact_count)
                           : 0.0;
  c.pressure = pressure.value() / (2.0 * area * samples);
  c.kinetic_temperature = dynamics.kinetic_temperature();
  // A cycle's numbers are finite or the job fails with a named reason, never stores them.
  for (const auto& [name, value] :
       {std::pair{"storage_modulus", c.storage_modulus}, std::pair{"loss_modulus", c.loss_modulus},
        std::pair{"loop_area", c.loop_area}, std::pair{"dr", c.dr},
        std::pair{"dr_robust", c.dr_robust}, std::pair{"pressure", c.pressure}}) {
    if (!std::isfinite(value)) {
      char buffer[160];
      std::snprintf(buffer, sizeof buffer, "non-finite observables at cycle %d: %s = %g", c.cycle,
                    name, value);
      throw EngineError(ErrorCode::kDiverged, buffer);
    }
  }
  c.steps = steps_per_cycle;
  c.wall_seconds = cycle_wall_seconds;
  result.cycles.push_back(c);
  ++cycles_done;

  trajectory_before_last = std::move(trajectory_last);
  trajectory_last = std::move(trajectory_now);

  // Early stop at a periodic state (params.h EarlyStop).
  if (params.early_stop.enabled && result.cycles.size() >= 2) {
    const CycleObservables& previous = result.cycles[result.cycles.size() - 2];
    const double g1 = std::fabs(c.storage_modulus);
    const double tolerance = params.early_stop.modulus_tolerance;
    const bool periodic =
        c.dr_robust / params.gamma0 < params.early_stop.dr_tolerance &&
        std::fabs(c.storage_modulus - previous.storage_modulus) < tolerance * g1 &&
        std::fabs(c.loss_modulus - previous.loss_modulus) < tolerance * std::max(g1, 1e-300) &&
        std::fabs(c.loop_area - previous.loop_area) <
            params.early_stop.area_tolerance * std::fabs(c.loop_area);
    early_stop_streak = periodic ? early_stop_streak + 1 : 0;
    if (early_stop_streak >= params.early_stop.consecutive_cycles && cycles_done < params.cycles) {
      result.early_stopped = true;
      result.cycles_saved = params.cycles - cycles_done;
      finished = true;
    }
  }
  if (cycles_done >= params.cycles) finished = true;
  update_result();
  // The next cycle is set up before the callback, so that a checkpoint taken inside on_cycle
  // resumes at the start of the next cycle.
  if (!finished) begin_cycle();
  if (on_cycle) on_cycle(c);
}

void Simulation::State::update_result() {
  const CycleObservables& last = result.cycles.back();
  result.storage_modulus = last.storage_modulus;
  result.loss_modulus = last.loss_modulus;
  result.loop_area = last.loop_area;
  result.dr_over_gamma0 = last.dr / params.gamma0;
  // D needs MSD at n0 + 100 cycles; shorter runs report none (docs/engine.md).
  result.diffusion = detail::diffusion_coefficient(result.cycles, params.msd_reference_cycle);
  result.reversible = phase_verdict(result) == contract::Verdict::kReversible;
  result.steps = static_cast<int64_t>(cycles_done) * steps_per_cycle;
  // Once per finished cycle (finish_cycle): a running sum, in the order a full re-sum would add.
  result.wall_seconds += last.wall_seconds;
  result.steps_per_second =
      result.wall_seconds > 0.0 ? static_cast<double>(result.steps) / result.wall_seconds : 0.0;
  result.trajectories.clear();
  for (size_t p = 0; p < trajectory_last.size(); ++p) {
    Trajectory merged{trajectory_last[p].particle, {}};
    if (p < trajectory_before_last.size()) merged.samples = trajectory_before_last[p].samples;
    merged.samples.insert(merged.samples.end(), trajectory_last[p].samples.begin(),
                          trajectory_last[p].samples.end());
    result.trajectories.push_back(std::move(merged));
  }
}

namespace detail {

double median(std::vector<double> values) {
  const std::size_t n = values.size();
  const auto middle = values.begin() + static_cast<std::ptrdiff_t>(n / 2);
  std::nth_element(values.begin(), middle, values.end());
  if (n % 2 == 1) return *middle;
  // Even n: the mean of the two middle values; the lower one is the largest of the lower half.
  return 0.5 * (*middle + *std::max_element(values.begin(), middle));
}

CycleDisplacements cycle_displacements(const Dynamics& dynamics) {
  const int n = dynamics.size();
  double loop_sum = 0.0;
  double dr_sum = 0.0;
  std::vector<double> dx(n), dy(n);
  for (int k = 0; k < n; ++k) {
    const double x_end = dynamics.loop_displacement_x(k);
    const double y_end = dynamics.loop_displacement_y(k);
    loop_sum += dynamics.closed_loop_area(k);
    dr_sum += std::sqrt(x_end * x_end + y_end * y_end);
    dx[k] = x_end;
    dy[k] = y_end;
  }
  // Each value is a function of the set of displacements, not of the slot order.
  const double mx = median(dx), my = median(dy);
  std::vector<double> rest(n);
  for (int k = 0; k < n; ++k) rest[k] = std::hypot(dx[k] - mx, dy[k] - my);
  return {loop_sum / n, dr_sum / n, median(std::move(rest))};
}

std::optional<double> diffusion_coefficient(const std::vector<CycleObservables>& cycles,
                                            int msd_reference_cycle) {
  const int n0 = msd_reference_cycle;
  if (static_cast<int>(cycles.size()) < n0 + kDiffusionLastCycle) return std::nullopt;
  const double msd_first = *cycles[n0 + kDiffusionFirstCycle - 1].msd;
  const double msd_last = *cycles[n0 + kDiffusionLastCycle - 1].msd;
  return (msd_last - msd_first) / (4.0 * (kDiffusionLastCycle - kDiffusionFirstCycle));
}

}  // namespace detail

contract::Verdict phase_verdict(const JobResult& result) {
  return contract::classify_phase(result.dr_over_gamma0, result.diffusion);
}

Simulation::Simulation() : state_(std::make_unique<State>()) {}

Simulation::Simulation(const contract::Params& params, const Packing& packing,
                       const std::function<void()>& on_setup_progress)
    : state_(std::make_unique<State>()) {
  detail::throw_if_invalid(params);
  state_->params = params;
  state_->start(packing, on_setup_progress);
}

Simulation::Simulation(const contract::Params& params, const Packing& packing,
                       SkipValidationForTesting)
    : state_(std::make_unique<State>()) {
  state_->params = params;
  state_->start(packing);
}

Simulation::~Simulation() = default;

RunStatus Simulation::run(const std::function<void(const CycleObservables&)>& on_cycle,
                          const std::function<void(double fraction)>& on_progress) {
  State& st = *state_;
  const double area = st.dynamics.box_length() * st.dynamics.box_length();
  const double total_steps = static_cast<double>(st.params.cycles) * st.steps_per_cycle;
  auto clock_start = std::chrono::steady_clock::now();
  auto add_wall_time = [&] {
    const auto now = std::chrono::steady_clock::now();
    st.cycle_wall_seconds += std::chrono::duration<double>(now - clock_start).count();
    clock_start = now;
  };
  int64_t since_check = 0;
  while (!st.finished) {
    if (since_check == 0 && st.stop_requested.load(std::memory_order_relaxed)) {
      add_wall_time();
      return RunStatus::kStopped;
    }
    const int64_t k = st.step_in_cycle + 1;
    // gamma, gdot, gddot at the step's end and the weights of G', G'' from one sine and one
    // cosine (the same values gamma_at, gdot_at and gddot_at give).
    const double phase = st.phase(static_cast<double>(k));
    const double sin_phase = std::sin(phase);
    const double cos_phase = std::cos(phase);
    const double gamma = st.params.gamma0 * sin_phase;
    const double gdot = st.params.gamma0 * st.params.omega * cos_phase;
    const double gddot = st.params.equations == contract::Equations::kNewton
                             ? -st.params.omega * st.params.omega * gamma
                             : 0.0;
    const bool diagnostics = k % kDiagnosticsInterval == 0 || k == st.steps_per_cycle;
    const detail::ForceTotals& totals = st.dynamics.step(
        st.dt, st.gamma_at(static_cast<double>(k) - 0.5), gamma, gdot, diagnostics, gddot);
    st.step_in_cycle = k;
    const int64_t step_number = static_cast<int64_t>(st.cycles_done) * st.steps_per_cycle + k;
    detail::check_divergence(st.dynamics, step_number, "dt too large", true);
    const double sigma = -totals.virial_xy / (2.0 * area);
    st.sigma_sin.add(sigma * sin_phase);
    st.sigma_cos.add(sigma * cos_phase);
    st.work.add(area * sigma * gdot * st.dt);
    st.loss_normal.add(totals.normal_dashpot_loss);
    st.loss_tangential.add(totals.tangential_dashpot_loss);
    st.loss_sliding.add(totals.sliding_loss);
    st.loss_frozen.add(totals.frozen_loss);
    if (totals.has_diagnostics) {
      st.pressure.add(totals.virial_trace);
      st.contact_count += totals.contacts;
      st.sliding_count += totals.sliding_contacts;
      st.diagnostic_steps += 1;
    }
    if (!st.trajectory_now.empty()) st.sample_trajectories(k);
    if (k == st.steps_per_cycle) {
      add_wall_time();
      st.finish_cycle(on_cycle);
    }
    if (++since_check >= st.progress_interval) {
      since_check = 0;
      if (on_progress) {
        on_progress((static_cast<double>(st.cycles_done) * st.steps_per_cycle + st.step_in_cycle) /
                    total_steps);
      }
    }
  }
  add_wall_time();
  return RunStatus::kFinished;
}

void Simulation::request_stop() { state_->stop_requested.store(true); }

void Simulation::set_progress_interval(int64_t steps) {
  if (steps < 1) {
    throw std::invalid_argument("progress interval must be >= 1 step, got " +
                                std::to_string(steps));
  }
  state_->progress_interval = steps;
}

void Simulation::set_threads(int threads) { state_->dynamics.set_threads(threads); }
int Simulation::threads() const { return state_->dynamics.threads(); }

std::string Simulation::checkpoint() const {
  detail::Writer body;
  body(state_->params);
  body(*state_);
  std::string out(kCheckpointMagic, sizeof kCheckpointMagic);
  out.append(reinterpret_cast<const char*>(&kCheckpointVersion), sizeof kCheckpointVersion);
  const uint64_t hash = fnv1a(body.bytes());
  out.append(reinterpret_cast<const char*>(&hash), sizeof hash);
  out += body.bytes();
  return out;
}

std::unique_ptr<Simulation> Simulation::restore(std::string_view checkpoint) {
  constexpr size_t kHeader = sizeof kCheckpointMagic + sizeof(uint32_t) + sizeof(uint64_t);
  if (checkpoint.size() < kHeader ||
      std::memcmp(checkpoint.data(), kCheckpointMagic, sizeof kCheckpointMagic) != 0) {
    throw EngineError(ErrorCode::kBadCheckpoint, "not a granrheo checkpoint (bad magic)");
  }
  uint32_t version = 0;
  std::memcpy(&version, checkpoint.data() + sizeof kCheckpointMagic, sizeof version);
  if (version != kCheckpointVersion) {
    throw EngineError(ErrorCode::kBadCheckpoint,
                      "checkpoint format version " + std::to_string(version) +
                          " is not the supported version " + std::to_string(kCheckpointVersion));
  }
  uint64_t hash = 0;
  std::memcpy(&hash, checkpoint.data() + sizeof kCheckpointMagic + sizeof version, sizeof hash);
  const std::string_view body = checkpoint.substr(kHeader);
  if (fnv1a(body) != hash) {
    throw EngineError(ErrorCode::kBadCheckpoint, "checkpoint is corrupt (checksum mismatch)");
  }
  std::unique_ptr<Simulation> simulation(new Simulation());
  detail::Reader reader(body);
  reader(simulation->state_->params);
  reader(*simulation->state_);
  if (!reader.at_end()) {
    throw EngineError(ErrorCode::kBadCheckpoint, "checkpoint has trailing bytes");
  }
  simulation->state_->dynamics.book_dissipation = simulation->state_->params.dissipation_channels;
  return simulation;
}

const contract::Params& Simulation::params() const { return state_->params; }
int Simulation::cycles_done() const { return state_->cycles_done; }
const JobResult& Simulation::result() const { return state_->result; }
Packing Simulation::packing() const {
  return state_->dynamics.packing(state_->gamma_at(static_cast<double>(state_->step_in_cycle)));
}

JobResult run_job(const contract::Params& params, const Packing* packing,
                  const std::function<void(const CycleObservables&)>& on_cycle) {
  const Packing prepared = packing != nullptr ? Packing{} : prepare_packing(params);
  Simulation simulation(params, packing != nullptr ? *packing : prepared);
  simulation.run(on_cycle);
  return simulation.result();
}

}  // namespace granrheo::engine
