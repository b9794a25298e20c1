// The quasi-static linear response of a packing (SPEC.md "Observables": G'_0 = lim G' as
// gamma0 -> 0) from its stiffness matrix, without shearing: in that limit no contact changes
// state (a sticking contact sticks; one the paper's rule leaves sliding at rest, u_t frozen
// past the Coulomb limit, keeps sliding), and G'_0 is the elastic response of the network,
//   G'_0 = dsigma/dgamma = sigma_gamma + sigma_q . K^-1 F_gamma,
// with K = -dQ/dq the stiffness matrix of the generalised forces Q in (x_i, y_i, theta_i),
// F_gamma = dQ/dgamma the forces an affine shear step puts on the particles, sigma_gamma the
// affine change of SPEC.md's shear stress and sigma_q its change with the particles'
// coordinates. For a conservative law this is (1/L^2)(d^2E/dgamma^2 - Xi^T H^-1 Xi); the
// paper's tangential spring is not (u_t advances along the current t_ij), so K is not
// symmetric where contacts carry tangential force. docs/engine.md "Linear response" derives
// every term.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "granrheo/contract/params.h"
#include "granrheo/engine/packing.h"

namespace granrheo::engine {

// How a packing off balance is relaxed. The equilibrium reached depends on the path (u_t
// records it, and which contacts end at the Coulomb limit): kDampedMd is the engine's plain
// damped dynamics from the packing's own velocities, the path a shear run takes, so its G'_0
// is the limit of that run's G' (docs/linear-response.md); kFire (FIRE on the same dynamics)
// is several times faster and reaches a different equilibrium.
enum class RelaxationMethod { kDampedMd, kFire };

struct LinearResponseOptions {
  // A packing whose largest residual force (or torque over the half diameter) exceeds
  // force_tolerance (kn d0) is relaxed first with the job's contact law, mu and dashpots
  // (`relaxation`); with relax = false it is refused (kBadPacking).
  bool relax = true;
  RelaxationMethod relaxation = RelaxationMethod::kDampedMd;
  double force_tolerance = 1e-10;
  int64_t max_relax_steps = 2'000'000;
  // Return the non-affine displacement field per unit strain.
  bool want_displacements = false;
  // Called about every kRelaxProgressInterval steps of the relaxation (a worker keeps its
  // lease with it); may throw to abandon the computation.
  std::function<void()> on_progress;
};
inline constexpr int64_t kRelaxProgressInterval = 1024;

struct RelaxationReport {
  bool ran = false;
  double residual_before = 0.0;  // max over particles of |F_i| and |T_i| / (d_i/2), kn d0
  double residual_after = 0.0;
  double max_displacement = 0.0;  // largest distance a non-rattler moved, d0
  int64_t steps = 0;
  double wall_seconds = 0.0;
};

struct LinearResponse {
  double storage_modulus = 0.0;       // G'_0, units of kn
  double affine_modulus = 0.0;        // sigma_gamma: every particle follows the affine shear
  double nonaffine_correction = 0.0;  // sigma_q . K^-1 F_gamma (< 0)
  double pressure = 0.0;              // contact pressure of the packing, kn / d0
  int64_t contacts = 0;               // contacts in the stiffness matrix (rattlers' removed)
  // Contacts at or past the Coulomb limit, |kt u_t| >= mu F_el: under the paper's rule they
  // slide with u_t frozen, F_t = mu F_el sgn(-kt u_t), and respond through F_el alone.
  int64_t sliding_contacts = 0;
  int rattlers = 0;              // particles removed (fewer contacts than rigidity needs)
  int removed_translations = 2;  // global translations pinned
  int degrees_of_freedom = 0;    // size of the solved system
  bool symmetric = true;         // false when contacts carry tangential force
  double solver_residual = 0.0;  // |K dq - F_gamma| / |F_gamma|
  double wall_seconds = 0.0;     // assembling and solving (relaxation not included)
  RelaxationReport relaxation;
  // want_displacements: the state analysed (relaxed when relaxation ran) and its non-affine
  // displacement per unit strain (d0, radians) by id, the network's mean translation
  // removed; zero for rattlers.
  Packing state;
  std::vector<double> dx, dy, dtheta;
};

// REQUIRES: validate(params) is empty, params.contact_law == kPaper (the only law whose
// stiffness is modelled), packing.size() == params.n_particles. Uses params' kn,
// kt, mu and, for the relaxation, eta_n, eta_t and dt. Throws EngineError: kInvalidParams for the
// above; kBadPacking for a packing off equilibrium with relax = false, for coincident centres, and
// for a singular stiffness matrix (a floppy mode the rattler removal left);
// kPreparationFailed when the relaxation does not reach force_tolerance within
// max_relax_steps; kDiverged when it blows up.
LinearResponse linear_response(const contract::Params& params, const Packing& packing,
                               const LinearResponseOptions& options = {});

}  // namespace granrheo::engine
