// The parameters that fully determine one job (SPEC.md "System", "Preparation", "Shear
// protocol"). A job is (Params); two jobs with equal Params give bit-identical results.
//
// The contract library (contract/): these types, their ranges (limits.h) and validate() are
// what the engine, the worker, the server and the CLI all read a job by, so that each refuses
// the same jobs with the same words. job_params.h translates them to and from the API.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace granrheo::contract {

// Which tangential contact law to use. kPaper is the paper's rule (SPEC.md "Contact forces"):
// Coulomb cap mu F_el on the trial force, spring frozen while sliding. kLammps reproduces
// LAMMPS's `tangential linear_history` (cap on spring+dashpot at mu |F_el + F_damp|, spring
// reset while sliding, torque arm r_i - delta/2); offered only for cross-checking.
enum class ContactLaw { kPaper, kLammps };

// The equations of motion of the shear run. kSllod is SPEC.md's: SLLOD with Lees–Edwards
// boundaries, dv_x/dt = F_x/m - gdot v_y for the peculiar velocity. kNewton adds Newton's
// -gddot(t) y (y in [0, L), the streaming profile gdot y of the box's frame): the lab
// velocity u = v + gdot y then obeys du/dt = F/m exactly, which is what LAMMPS's box-driven
// `fix deform ... remap v` integrates. With a constant rate the two coincide; under
// oscillatory shear the term is gamma0 omega^2 y sin(omega t), tiny, but it acts coherently
// every cycle, and a marginal packing follows it (docs/accuracy.md). Offered for
// cross-checking against LAMMPS.
enum class Equations { kSllod, kNewton };

// SPEC.md "Preparation": random placement at phi_initial, affine compression in steps of
// phi_step with steps_per_compression MD steps after each, then relaxation at fixed box until
// T_K < relax_temperature, failing after relax_max_steps.
struct PreparationParams {
  double phi_initial = 0.75;
  double phi_step = 1e-4;
  int steps_per_compression = 20;
  int64_t relax_max_steps = 2'000'000;
  double relax_temperature = 1e-8;
  bool operator==(const PreparationParams&) const = default;
};

// Optional early stop at a periodic state: after a cycle where the robust displacement
// dr_robust/gamma0 < dr_tolerance (the mean dr is dominated by a few rattlers at small
// amplitudes and never settles there), |G'_n - G'_{n-1}| / |G'_n| and
// |G''_n - G''_{n-1}| / max(|G'_n|, tiny) are below modulus_tolerance, and
// |A_n - A_{n-1}| / |A_n| is below area_tolerance (a rattler's flight makes A spike in single
// cycles, and a job reports its last cycle's A), for `consecutive_cycles` cycles in a row, the
// job ends early.
struct EarlyStop {
  bool enabled = false;
  double dr_tolerance = 1e-3;
  double modulus_tolerance = 1e-3;
  double area_tolerance = 0.05;
  int consecutive_cycles = 3;
  bool operator==(const EarlyStop&) const = default;
};

struct Params {
  // System.
  int n_particles = 1000;
  double phi = 0.870;
  uint64_t seed = 1;
  // Contact law (SPEC.md defaults).
  double mu = 0.5;
  double kn = 1.0;
  double kt = 0.2;
  double eta_n = 1.0;
  double eta_t = 1.0;
  ContactLaw contact_law = ContactLaw::kPaper;
  Equations equations = Equations::kSllod;
  // Integration: the requested dt; the engine uses dt_eff = T / ceil(T / dt).
  double dt = 0.05;
  // Shear protocol: gamma(t) = gamma0 sin(omega t) for `cycles` cycles.
  double gamma0 = 0.01;
  double omega = 1e-4;
  int cycles = 10;
  PreparationParams preparation;
  // Observables. MSD(n) is measured from the reference cycle n0 (paper: 100); cycles before it
  // report no MSD. D uses n_I = 10 and n_F = 100 cycles after n0 (SPEC.md "Observables").
  int msd_reference_cycle = 0;
  // Particles (by id) whose non-affine trajectory x~, y~ is sampled during the last two
  // cycles, with this many samples per cycle.
  std::vector<int> trajectory_particles;
  int trajectory_samples_per_cycle = 200;
  EarlyStop early_stop;
  // Compute G'_0 of the packing from its stiffness matrix before shearing
  // (linear_response.h), so that G'/G'_0 can use the exact value (JobResult::linear_response).
  bool linear_response = false;
  // Book the four dissipation channels of every cycle (CycleObservables::dissipation_*). Off,
  // they are absent and the force loop does less; every other observable is the same bits.
  bool dissipation_channels = false;
  // Field by field (exact doubles): the translation tests compare whole parameter sets.
  bool operator==(const Params&) const = default;
};

// One rejected field: `field` is the parameter's name as the CLI and the API spell it
// (e.g. "gamma0", "preparation.phi_step"); `message` says the allowed range.
struct FieldError {
  std::string field;
  std::string message;  // "must be in [1e-08, 1], got 2"
  std::string to_string() const { return field + ": " + message; }
};

// A number as every range message writes it (printf's %g: "1e-08", "0.5", "2").
std::string format_number(double value);

// Range-checks every field against limits.h. Empty when the parameters are acceptable for a
// run on any packing that fits them.
std::vector<FieldError> validate(const Params& params);
// validate(), and for a job whose packing the engine prepares (prepare_packing: every job of
// the service, `granrheo run` without --packing) that n_particles disks at phi make a box the
// neighbour list supports at gamma0 (limits::box_problem).
std::vector<FieldError> validate_prepared(const Params& params);

// Name of a contact law as the CLI and API spell it: "paper" or "lammps".
const char* to_string(ContactLaw law);
// Parses "paper" / "lammps"; returns false on anything else.
bool parse_contact_law(const std::string& text, ContactLaw* law);
// Name of the equations of motion as the CLI and API spell it: "sllod" or "newton".
const char* to_string(Equations equations);
// Parses "sllod" / "newton"; returns false on anything else.
bool parse_equations(const std::string& text, Equations* equations);

}  // namespace granrheo::contract
