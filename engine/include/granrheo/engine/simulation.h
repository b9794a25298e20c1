// Oscillatory shear of a packing (SPEC.md "Equations of motion", "Shear protocol",
// "Observables"): the engine's main object. A Simulation owns the complete state of one job;
// it runs step by step, reports every finished cycle through a callback, can be stopped, and
// serialises itself to a checkpoint from which a resumed run gives bit-identical results.
//
// REQUIRES: validate(params) is empty (the constructor throws kInvalidParams otherwise), and
// the packing's particle count equals params.n_particles.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "granrheo/contract/params.h"
#include "granrheo/contract/phase.h"
#include "granrheo/engine/linear_response.h"
#include "granrheo/engine/packing.h"

namespace granrheo::engine {

// Observables of one finished cycle. Cycle n (1-based) runs from t = (n-1)T to nT.
struct CycleObservables {
  int cycle = 0;
  double storage_modulus = 0.0;  // G'_n
  double loss_modulus = 0.0;     // G''_n
  double loop_area = 0.0;        // A_n / (gamma0 d0)^2
  double loop_area_raw = 0.0;    // A_n = sum_i |A_i| / N, in d0^2
  double dr = 0.0;               // sum_i |r_i(nT) - r_i((n-1)T)| / N
  // median_i |dr_i - m|, dr_i = r_i(nT) - r_i((n-1)T), m = (median dx_i, median dy_i): dr with
  // the rigid translation removed and the few rattlers ignored (docs/accuracy.md).
  double dr_robust = 0.0;
  std::optional<double> msd;  // MSD relative to the reference cycle, once past it
  double work = 0.0;          // L^2 int sigma dgamma over the cycle
  // The four dissipation channels and their sum, with Params::dissipation_channels only
  // (work - stored_energy_change is the total either way).
  std::optional<double> dissipation;             // sum of the four channels below
  std::optional<double> dissipation_normal;      // normal dashpot
  std::optional<double> dissipation_tangential;  // tangential dashpot (sticking contacts)
  std::optional<double> dissipation_sliding;     // Coulomb sliding
  std::optional<double> dissipation_frozen;      // kt u_t^2 / 2 lost when contacts open
  double stored_energy_change = 0.0;             // kinetic + spring energies, end minus start
  // Averages over every 16th step of the cycle and its last (docs/engine.md):
  double contacts = 0.0;             // mean contact number per particle
  double sliding_fraction = 0.0;     // fraction of contacts sliding
  double pressure = 0.0;             // contact pressure
  double kinetic_temperature = 0.0;  // T_K at the cycle's end
  int64_t steps = 0;                 // steps in this cycle
  double wall_seconds = 0.0;         // wall time of this cycle
};

// One sample of a non-affine trajectory (SPEC.md: x~ = x - gamma y, y~ = y, unwrapped).
struct TrajectorySample {
  double t = 0.0;
  double x = 0.0;
  double y = 0.0;
};
struct Trajectory {
  int particle = 0;  // particle id (index in the packing)
  std::vector<TrajectorySample> samples;
};

// What a job reports at its end (or so far, while running).
struct JobResult {
  std::vector<CycleObservables> cycles;
  double storage_modulus = 0.0;  // G', G'' and A/(gamma0 d0)^2 of the last cycle
  double loss_modulus = 0.0;
  double loop_area = 0.0;
  std::optional<double> diffusion;  // D in d0^2 per cycle, when the run is long enough
  double dr_over_gamma0 = 0.0;      // last cycle's dr / gamma0
  bool reversible = false;          // phase_verdict(*this) == kReversible
  bool early_stopped = false;
  int cycles_saved = 0;  // cycles not run thanks to the early stop
  int64_t steps = 0;
  double wall_seconds = 0.0;
  double steps_per_second = 0.0;
  double dt_effective = 0.0;  // T / ceil(T / dt)
  std::vector<Trajectory> trajectories;
  // Params::linear_response: G'_0 of the packing before the shear (no displacement field).
  std::optional<LinearResponse> linear_response;
};

// classify_phase(dr_over_gamma0, diffusion) of the result (phase.h).
contract::Verdict phase_verdict(const JobResult& result);

enum class RunStatus {
  kFinished,  // all cycles done (or early stop)
  kStopped,   // request_stop() took effect; the state can be checkpointed and resumed
};

// Test hook: constructs a Simulation WITHOUT validate(), so tests can drive the engine outside
// the allowed ranges (e.g. a dt past the stability limit, which must fail with kDiverged).
struct SkipValidationForTesting {};

class Simulation {
 public:
  // Starts a job at t = 0 from the given packing. Throws EngineError.
  // With Params::linear_response the constructor computes G'_0 first (seconds at N = 1000);
  // on_setup_progress is called about every 1024 steps of that relaxation and may throw to
  // abandon the job.
  Simulation(const contract::Params& params, const Packing& packing,
             const std::function<void()>& on_setup_progress = {});
  Simulation(const contract::Params& params, const Packing& packing, SkipValidationForTesting);
  // Resumes from checkpoint(). Throws EngineError(kBadCheckpoint).
  static std::unique_ptr<Simulation> restore(std::string_view checkpoint);
  ~Simulation();
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;

  // Runs until all cycles are done, the early stop fires, or request_stop() is seen (checked
  // every progress interval, so a stop can land mid-cycle; the checkpoint keeps the partial
  // cycle's accumulators). on_cycle is called after every finished cycle, on_progress every
  // progress interval with the fraction of the job done. Throws EngineError(kDiverged) on
  // blow-up.
  RunStatus run(const std::function<void(const CycleObservables&)>& on_cycle = {},
                const std::function<void(double fraction)>& on_progress = {});

  // Steps between calls of on_progress and looks at request_stop() (default 2048). Not part of
  // the job: it changes no result and is not kept in a checkpoint. Throws
  // std::invalid_argument unless steps >= 1.
  void set_progress_interval(int64_t steps);

  // Threads for the shear's steps (default 1). The results are bit-identical for every count
  // (SPEC.md "Determinism"), so it is not part of the job and not kept in a checkpoint: a
  // restored Simulation runs on 1 until told otherwise. The preparation and G'_0 stay serial.
  // Throws std::invalid_argument unless 1 <= threads <= contract::limits::kMaxThreads.
  void set_threads(int threads);
  int threads() const;

  // Thread-safe; may be called from a signal-watching thread.
  void request_stop();

  // The complete state (positions, momenta, spins, contact histories, accumulators, cycle
  // counter) as an opaque, versioned byte string.
  std::string checkpoint() const;

  const contract::Params& params() const;
  int cycles_done() const;
  // The result so far (final once run() returned kFinished).
  const JobResult& result() const;
  // The current state as a packing (e.g. to write at the end).
  Packing packing() const;

 private:
  Simulation();
  struct State;
  std::unique_ptr<State> state_;
};

// Convenience: prepare (or take `packing`) and run a whole job.
JobResult run_job(const contract::Params& params, const Packing* packing = nullptr,
                  const std::function<void(const CycleObservables&)>& on_cycle = {});

}  // namespace granrheo::engine
