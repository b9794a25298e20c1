// The particle system and its time integration, shared by the preparation and the shear run.
//
// State. Positions are kept UNWRAPPED in sheared (Lagrangian) coordinates s = x - gamma y and
// y, with peculiar velocities. In (s, y) the Lees–Edwards box is an ordinary periodic square:
// an image of particle j sits at (s_j + a L, y_j + b L), i.e. at lab x_j + a L + b gamma L, which
// is exactly the Lees–Edwards image of SPEC.md. A particle crossing y therefore keeps its
// peculiar momentum and its lab x jumps by -/+ gamma L with no code at all, the non-affine
// coordinate x~ = x - gamma y is s itself, and the unwrapped positions (for dr, MSD, loop
// areas, trajectories) are the state. SLLOD in these coordinates:
//   ds/dt = v_x - gamma v_y,  dy/dt = v_y,  dv_x/dt = F_x/m - gdot v_y,  dv_y/dt = F_y/m.
//
// Integration (velocity Verlet; the dissipative forces use the half-step velocity):
//   v(n+1/2) = v(n) + dt/2 a(n)
//   s += dt (v_x(n+1/2) - gamma(t+dt/2) v_y(n+1/2)),  y += dt v_y(n+1/2)
//   F(n+1)   = F(r(n+1), v(n+1/2), gamma(n+1), gdot(n+1))   (u_t += v_t dt, paper rule)
//   v(n+1)   = v(n+1/2) + dt/2 a(n+1),  a = F/m - gdot v_y(n+1) e_x  (v_y first, then v_x)
// This is LAMMPS's scheme. Using the half-step velocity makes the damped motion first order in
// dt, but keeps the explicit damping stable up to eta dt / m_t < 2 (m_t the tangential
// effective mass m/6 of two small disks: dt < 0.17). An Euler-predicted velocity
// v(n+1/2) + dt/2 a(n) at the force time is second order but halves that limit (the recurrence
// for v' = -lambda v is stable only for lambda dt < 1), which the tangential dashpots of a
// frictional packing exceed at dt = 0.05. docs/engine.md has the measured orders.
// Dissipation is booked with the integer-time velocity v(n+1) = (v(n+1/2) + v(n+3/2)) / 2
// (SPEC.md "Energy balance"): the force loop sums the dissipative forces per particle (normal
// dashpots; tangential dashpots of sticking contacts together with the Coulomb force of sliding
// ones), and after the final kick a channel's power is
//   sum_i (D_i . v_i + D^w_i w_i) + gdot sum_pairs D_ij,x y_ij
// (the last term is the affine part of the relative lab velocity), so no second pass over the
// contacts is needed. The tangential total is then split: Coulomb sliding is booked per contact
// with the half-step velocity, and the tangential-dashpot channel is the rest, so the channels
// add up to the integer-time total whatever the split's O(dt) error.
//
// Neighbours. A half Verlet list (each pair once, partner index > own index) with contact
// histories stored alongside the entries, built from a cell list in (s, y) whose cells are at
// least (d_max + skin)(1 + |gamma|) wide in s and d_max + skin in y, so the 3 x 3 stencil holds
// every pair within d_ij + skin in real space. Each entry stores the image shift of the pair,
// fixed until the next rebuild. Rebuild test: with M the largest real-space displacement
// A(gamma)(q_i - q_i(build)) of any particle, a pair not on the list can touch only after
//   2 M + |gamma - gamma_build| (d_max + 2 M) > skin.
// The second term is the pairs' relative motion from the change of the offset: in lab
// coordinates a pair seen across the y boundary moves by L |gamma - gamma_build| through the
// image offset, but the particles' own affine motion (gamma y) cancels all of it except
// |gamma - gamma_build| |y_ij|, and |y_ij| < d_max + 2 M for any pair that can touch.
// At every rebuild particles are re-sorted in memory by cell (locality); contact histories
// are carried across rebuilds pair by pair (each new entry finds its pair's old entry through
// the particles' old slots), so results depend on memory order only through round-off.
//
// Files: dynamics.cc (construction, step, rescale), neighbour_list.cc (rebuild test and
// rebuild), force_loop_scalar.cc (compute_forces and the scalar loop, over contact_law.h),
// force_loop_avx2.cc (the AVX2 loop, over contact_law_avx2.h), force_loop.h (the booking both
// loops share), divergence.cc (check_divergence).
#pragma once

#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "contact_law.h"
#include "granrheo/contract/limits.h"
#include "granrheo/engine/packing.h"

namespace granrheo::engine::detail {

// What one force evaluation adds up (energies per step, i.e. already multiplied by dt).
struct ForceTotals {
  double virial_xy = 0.0;  // sum over contacts of x_ij F_y + y_ij F_x
  // Dissipation in this step (step() only; a bare compute_forces() leaves the first three 0;
  // all of them and the affine parts below stay 0 without Dynamics::book_dissipation).
  double normal_dashpot_loss = 0.0;
  double tangential_dashpot_loss = 0.0;
  double sliding_loss = 0.0;
  double frozen_loss = 0.0;  // kt u_t^2 / 2 of contacts that opened
  // Affine parts sum_pairs D_ij,x y_ij of the channels' power, Coulomb sliding with the
  // half-step velocity, and the LAMMPS law's spring resets (see contact_law.h).
  double normal_affine = 0.0;
  double tangential_affine = 0.0;
  double sliding_half_step_loss = 0.0;
  double sliding_spring_change = 0.0;
  // Diagnostics, only when the evaluation was asked for them (they cost registers in the
  // inner loop): pressure virial, counts, elastic energy, deepest overlap.
  bool has_diagnostics = false;
  double virial_trace = 0.0;  // sum over contacts of x_ij F_x + y_ij F_y
  int64_t contacts = 0;
  int64_t sliding_contacts = 0;
  double spring_energy = 0.0;
  double max_overlap_ratio = 0.0;
};

struct LoopArrays;   // the arrays one force evaluation reads and writes (force_loop.h)
struct KickArrays;   // the arrays the closing kicks read and write (dynamics.cc)
struct EntryTotals;  // a force evaluation's totals as four lanes (force_loop.h)
class ThreadTeam;    // thread_team.h

// The eight sums a contact adds into each of its two particles (force, torque, and the
// dashpot sums of the dissipation channels), as arrays: Dynamics' per-slot arrays, or the
// threaded step's buffers (EntryBuffers).
struct SideArrays {
  double* __restrict fx;
  double* __restrict fy;
  double* __restrict torque;
  double* __restrict damp_nx;
  double* __restrict damp_ny;
  double* __restrict damp_tx;
  double* __restrict damp_ty;
  double* __restrict damp_tw;
};

// The threaded step's buffers (Dynamics::set_threads > 1). Its force loop splits the rows into
// parts that may run at the same time on different threads; two parts may add into the same
// particle only near a split of the rows (and across the periodic boundary): such a shared
// particle is added into directly only by the first part whose rows reach it (its lowest), and
// the later parts store what they would add, to be added after the loop in the serial loop's
// order (Dynamics::add_shared_sides). Every other particle is added into directly, as in the
// serial loop.
struct EntryBuffers {
  // What a shared particle's entries from its later parts add to it (the operand of the
  // serial scatter: fx[j] -= value, torque[j] += value, ...), at the entry's place in partner
  // order (Dynamics::partner_order_).
  SideArrays partner;
  // A shared particle's own row sums, per slot (from -0.0, which adding leaves unchanged).
  SideArrays rows;
  // The totals' operands, per entry: EntryTotals' lane e % 4 and the diagnostics' sums are
  // added from these in entry order (Dynamics::reduce_entry_totals).
  double* __restrict virial_xy;               // lane += value
  double* __restrict normal_affine;           // lane += value
  double* __restrict tangential_affine;       // lane -= value
  double* __restrict sliding_half_step_loss;  // lane += value
  double* __restrict sliding_spring_change;   // lane += value
  double* __restrict frozen_loss;             // lane += value
  double* __restrict virial_trace;            // diagnostics: sum += value
  double* __restrict spring_energy;           // diagnostics: sum += value
};

// Whether this CPU runs the AVX2 force loop (x86-64 builds; detected once at run time).
// GRANRHEO_SCALAR_KERNEL=1 in the environment turns it off, for measuring what it gains.
bool vector_kernel_available();

class Dynamics {
 public:
  // Particles in the packing's order get ids 0..N-1; m = d^2, I = m d^2 / 8 (SPEC.md). The
  // packing's positions are lab positions at gamma = 0. Forces are NOT evaluated here: call
  // initialize() once the shear state at t = 0 is known.
  Dynamics(const Packing& packing, const ContactCoefficients& coefficients, double skin);
  Dynamics() = default;

  // Evaluates forces at the current state with the current velocities (advancing histories by
  // one evaluation, as every evaluation does) and sets the accelerations.
  void initialize(double gamma, double gdot, double dt, double gddot = 0.0);

  // One step from t to t + dt: gamma_mid = gamma(t + dt/2); gamma_end, gdot_end at t + dt.
  // `diagnostics` asks the force evaluation for ForceTotals' diagnostics. A non-zero
  // `gddot_end` (d gdot/dt at t + dt) adds Newton's -gddot y (y wrapped into [0, L)) to the
  // x acceleration (Equations::kNewton); SLLOD passes 0 and pays nothing for it.
  const ForceTotals& step(double dt, double gamma_mid, double gamma_end, double gdot_end,
                          bool diagnostics = true, double gddot_end = 0.0);

  // Scales the box and all positions by `factor` (preparation's affine compression).
  void rescale(double factor);

  // Evaluates forces with the current velocities (at the force time: the half-step velocities
  // inside step()), rebuilding the list first when the rebuild test asks for it. Public so the
  // reference test can drive it.
  const ForceTotals& compute_forces(double gamma, double gdot, double dt, bool diagnostics = true);

  // Sum of m v^2 / 2 + I w^2 / 2 (peculiar) and of m v^2 (for T_K), as of the last step.
  double kinetic_energy() const { return kinetic_energy_; }
  double kinetic_temperature() const;  // sum_i m_i |v_i|^2 / N
  const ForceTotals& totals() const { return totals_; }
  int64_t neighbour_builds() const { return builds_; }

  // ---- What its users may read. Particles are in memory order (a slot), which every
  // rebuild changes; slot() and particle_id() map between slots and the packing's ids. ----
  // The state as a packing in id order: lab positions wrapped into [0, L) at offset gamma.
  Packing packing(double gamma) const;
  // Memory slot of particle `id`, and the particle in `slot`.
  int slot(int id) const { return slot_of_id_[id]; }
  int particle_id(int slot) const { return id[slot]; }
  int size() const { return static_cast<int>(id.size()); }
  double box_length() const { return box_length_; }
  double max_diameter() const { return max_diameter_; }
  const ContactCoefficients& coefficients() const { return coefficients_; }
  // Unwrapped sheared coordinates (s = x - gamma y, y), velocities (peculiar), spin,
  // accelerations (SLLOD term included), diameter and mass of the particle in `slot`.
  double position_s(int slot) const { return s[slot]; }
  double position_y(int slot) const { return y[slot]; }
  double velocity_x(int slot) const { return vx[slot]; }
  double velocity_y(int slot) const { return vy[slot]; }
  double spin_of(int slot) const { return spin[slot]; }
  double acceleration_x(int slot) const { return ax[slot]; }
  double acceleration_y(int slot) const { return ay[slot]; }
  double diameter_of(int slot) const { return diameter[slot]; }
  double mass_of(int slot) const { return mass[slot]; }
  // Force and torque on the particle in `slot` from the last evaluation.
  double force_x(int slot) const { return fx[slot]; }
  double force_y(int slot) const { return fy[slot]; }
  double torque_on(int slot) const { return torque[slot]; }

  // ---- What its users may change besides stepping: velocities and spins (a minimiser's
  // mixing, a test's set-up), positions (tests only: the list is rebuilt only when the
  // rebuild test sees the move), accelerations (tests only), u_t of listed pairs. ----
  void set_velocity(int slot, double velocity_x, double velocity_y, double spin);
  void stop_all();  // every velocity and spin 0
  void set_position(int slot, double position_s, double position_y);
  void set_acceleration(int slot, double acceleration_x, double acceleration_y);
  // u_t of the pair (id_a, id_b) if it is on the list, else 0.
  double tangential_displacement(int id_a, int id_b) const;
  // Sets u_t of a listed pair; returns false if the pair is not on the list.
  bool set_tangential_displacement(int id_a, int id_b, double value);

  // Loop areas (SPEC.md "Observables"): while tracking is on, step() adds to each particle's
  // trapezoid sum of x~ dy~ relative to its position at the last start_loop_areas() (its
  // position at construction before the first).
  void set_loop_area_tracking(bool on) { track_loop_area_ = on; }
  // The current positions become the loops' origins and the sums start again at 0.
  void start_loop_areas();
  // Displacement of the particle in `slot` since its loop's origin (unwrapped, sheared
  // coordinates; the lab displacement at gamma = 0).
  double loop_displacement_x(int slot) const { return s[slot] - loop_s0_[slot]; }
  double loop_displacement_y(int slot) const { return y[slot] - loop_y0_[slot]; }
  // |A| of its loop closed by the straight segment back to the origin.
  double closed_loop_area(int slot) const {
    const double x_end = loop_displacement_x(slot);
    const double y_end = loop_displacement_y(slot);
    return std::fabs(loop_area_[slot] - 0.5 * x_end * y_end);
  }

  template <class Archive>
  void visit(Archive& archive);

  // Evaluate the paper's law (and mu = 0) four contacts at a time with AVX2 where the CPU has
  // it (setting it true on a CPU without AVX2 changes nothing). The results are bit-identical
  // to the scalar loop's (tests/engine/forces_test.cc), so this is a speed choice only and is
  // not part of the state.
  bool use_vector_kernel = vector_kernel_available();
  // Book the four dissipation channels: ForceTotals' losses and affine parts, and the
  // per-particle dashpot sums the kicks turn into the channels' power. Off, those stay 0 and
  // cost nothing; forces, positions, spins, histories and the stress are the same bits
  // (tests/engine/forces_test.cc), so this is not part of the state either.
  bool book_dissipation = true;

  // Threads for step(): 1 (the default) runs the serial loops; K > 1 splits every loop of a
  // step over K threads, the force loop by parts of the rows, with each particle's force and every
  // total added in the serial loop's order (the totals' operands are stored per list entry, and so
  // is what a part adds to a particle an earlier part adds into, EntryBuffers; both are
  // added after the loop), so that the results are bit-identical for every K
  // (tests/engine/threads_test.cc). The rebuild of the list stays serial. Not part of the
  // state. Throws std::invalid_argument unless 1 <= threads <= limits::kMaxThreads.
  void set_threads(int threads);
  int threads() const { return threads_; }
  // The threaded step splits each loop into parts of at least this many particles, at most
  // kMaxPartsPerThread a thread (and at least one): each thread runs its own block of them,
  // and the others take what is left of a block whose thread the host slows
  // (ThreadTeam::run_parts). A part costs a little more work near its ends, so small systems
  // keep one part a thread. Any split gives the same bits; tests set it small.
  static constexpr int kMaxPartsPerThread = 4;
  int part_particles = 2000;

 private:
  // What the closing kicks add up (step()).
  struct KickSums {
    double translational = 0.0;  // sum m v^2
    double normal_power = 0.0;
    double rotational = 0.0;  // sum I w^2
    double tangential_power = 0.0;
  };
  KickSums step_serial(double dt, double gamma_mid, double gamma_end, double gdot_end,
                       bool diagnostics, double gddot_end);
  KickSums step_threaded(double dt, double gamma_mid, double gamma_end, double gdot_end,
                         bool diagnostics, double gddot_end);
  KickArrays kick_arrays(int begin);
  // Drift and spin half-kick of slots [begin, end), and their largest squared displacement
  // since the build (0 when a rebuild is forced anyway).
  double drift_part(int begin, int end, double dt, double gamma_mid, double gamma_end);
  // How many parts the threaded step splits each of its loops into (ThreadTeam::run_parts).
  int parts_count() const;
  void prepare_threaded_evaluation();
  // Adds into part `part`'s shared particles what the later parts stored (EntryBuffers).
  void add_shared_sides(int part);
  template <bool kFrictional, bool kChannels>
  void add_shared_sides_of(int part);
  void reduce_entry_totals(bool diagnostics, ForceTotals& totals) const;
  // The force evaluation on the current list (compute_forces less the rebuild test).
  void evaluate(double gamma, double gdot, double dt, bool diagnostics);
  template <bool kChannels>
  void evaluate_forces(double gamma, double gdot, double dt, bool diagnostics);
  template <bool kChannels>
  void evaluate_rows(double gamma, double gdot, double dt, bool diagnostics, int row_begin,
                     int row_end, EntryTotals& entry_totals, ForceTotals& totals);
  template <bool kFrictional, contract::ContactLaw kLaw, bool kDiagnostics, bool kChannels>
  void force_loop(double gamma, double gdot, double dt);
  template <bool kFrictional, contract::ContactLaw kLaw, bool kDiagnostics, bool kChannels,
            bool kBuffered>
  void force_rows(double gamma, double gdot, double dt, int row_begin, int row_end,
                  const LoopArrays& a, EntryTotals& entry_totals, ForceTotals& totals);
  template <bool kFrictional, bool kChannels, bool kBuffered, bool kDiagnostics>
#if defined(__x86_64__)
  __attribute__((target("avx2"), optimize("no-tree-slp-vectorize")))
#endif
  void
  force_loop_avx2(double gamma, double gdot, double dt, int begin, int end, const LoopArrays& a,
                  EntryTotals& spilled, ForceTotals& totals);
  LoopArrays loop_arrays();
  void clear_sums();
  void size_sums();
  void clear_sums(int begin, int end);
  void set_owners();
  // The largest squared real-space displacement since the build among slots [begin, end),
  // and whether the rebuild test fails with that largest one.
  double largest_displacement2(double gamma, int begin, int end) const;
  bool rebuild_due(double gamma, double largest2) const;
  bool needs_rebuild(double gamma) const;
  void rebuild(double gamma);
  void apply_permutation(const std::vector<int>& order);
  void add_newton_term(double gddot);

  // ---- State (memory order; `id` maps a slot to the particle id). ----
  ContactCoefficients coefficients_;
  double box_length_ = 0.0;
  double skin = 0.2;
  double max_diameter_ = 0.0;
  std::vector<int> id;
  std::vector<double> s, y;  // unwrapped sheared coordinates
  std::vector<double> vx, vy, spin;
  std::vector<double> ax, ay, spin_acceleration;  // at the current time (SLLOD term included)
  std::vector<double> diameter, inverse_mass, inverse_inertia, mass, inertia;
  std::vector<double> fx, fy, torque;
  // Per-particle sums of the dissipative forces of the last evaluation, by channel.
  std::vector<double> normal_damping_x, normal_damping_y;
  std::vector<double> tangential_damping_x, tangential_damping_y, tangential_damping_torque;
  bool track_loop_area_ = false;
  std::vector<double> loop_s0_, loop_y0_, loop_area_;  // loop origins and trapezoid sums
  // Half Verlet list in CSR form.
  std::vector<int> list_start_;
  std::vector<int> partner_;
  std::vector<int> owner_;  // the row (particle slot) of each entry, for the AVX2 loop
  // Each entry's image shift, (s, y) of i minus those of j's image, in box lengths: the
  // shift is box_length_ * image (exact: the rebuild forms it so), 2 bytes a component rather
  // than 8 (the list is most of what a step streams).
  std::vector<int16_t> image_s_, image_y_;
  std::vector<double> history_;  // u_t per entry
  std::vector<double> s_at_build_, y_at_build_;
  double gamma_at_build_ = 0.0;
  bool force_rebuild_ = true;
  int64_t builds_ = 0;
  std::vector<int> slot_of_id_;
  double kinetic_energy_ = 0.0;
  double kinetic_sum_ = 0.0;  // sum m v^2
  ForceTotals totals_;
  // Scratch reused by rebuilds (no allocation once warmed up).
  std::vector<int> cell_of_slot_, cell_start_, order_;
  std::vector<int> old_list_start_, old_partner_;  // the list before a rebuild
  std::vector<double> old_history_;
  std::vector<double> scratch_double_;
  std::vector<double> wrapped_s_, wrapped_y_;  // the positions wrapped into the box
  std::vector<int> scratch_int_;
  std::vector<std::pair<int, std::pair<int16_t, int16_t>>> candidates_;

  // ---- The threaded step (not state; derived from the list, or scratch). ----
  int threads_ = 1;
  // The team, started on the first threaded step. A copy of the Dynamics starts its own.
  struct Team {
    std::shared_ptr<ThreadTeam> team;
    Team() = default;
    Team(const Team&) {}
    Team& operator=(const Team&) {
      team.reset();
      return *this;
    }
    Team(Team&&) = default;
    Team& operator=(Team&&) = default;
  } team_;
  // The entries by partner: those whose partner is slot p have the places [partner_start_[p],
  // partner_start_[p + 1]) in entry order (all of them in rows before p's); entry e's place is
  // partner_order_[e].
  std::vector<int> partner_start_, partner_order_;
  std::vector<int> row_split_;   // part k's rows: [row_split_[k], row_split_[k + 1])
  int64_t prepared_build_ = -1;  // builds_ when the split and the buffers were last set
  // Shared particles (EntryBuffers): entry e's place in partner order if it stores what it
  // adds to its partner, else -1 (added directly); per slot, the first place that
  // add_shared_sides adds (after those its first part added directly) if the particle is
  // shared, else -1; and part k's shared particles, [shared_start_[k], shared_start_[k + 1])
  // of shared_slots_.
  std::vector<int> shared_place_, shared_first_place_, shared_start_, shared_slots_;
  std::vector<std::vector<double>> entry_storage_;
  EntryBuffers buffers_{};
  std::vector<double> kick_terms_;  // per particle: m v^2, normal power, I w^2, tangential power
  std::vector<ForceTotals> thread_totals_;  // per thread, over the parts it ran
  std::vector<double> thread_largest_;
};

template <class Archive>
void Dynamics::visit(Archive& archive) {
  archive(coefficients_.kn);
  archive(coefficients_.kt);
  archive(coefficients_.eta_n);
  archive(coefficients_.eta_t);
  archive(coefficients_.mu);
  archive(coefficients_.law);
  archive(box_length_);
  archive(skin);
  archive(max_diameter_);
  archive(id);
  archive(s);
  archive(y);
  archive(vx);
  archive(vy);
  archive(spin);
  archive(ax);
  archive(ay);
  archive(spin_acceleration);
  archive(diameter);
  archive(inverse_mass);
  archive(inverse_inertia);
  archive(mass);
  archive(inertia);
  archive(fx);
  archive(fy);
  archive(torque);
  archive(track_loop_area_);
  archive(loop_s0_);
  archive(loop_y0_);
  archive(loop_area_);
  archive(list_start_);
  archive(partner_);
  archive(image_s_);
  archive(image_y_);
  archive(history_);
  archive(s_at_build_);
  archive(y_at_build_);
  archive(gamma_at_build_);
  archive(force_rebuild_);
  archive(builds_);
  archive(slot_of_id_);
  archive(kinetic_energy_);
  archive(kinetic_sum_);
  owner_.clear();  // derived from list_start_ (with partner_start_); set again on its next use
}

}  // namespace granrheo::engine::detail

namespace granrheo::engine::detail {

// Verlet skin in d0 for the preparation, where particles move far between rebuilds. Also
// sets the smallest box the list supports (limits::minimum_box_length, which the parameters'
// check uses too).
inline constexpr double kNeighbourSkin = contract::limits::kNeighbourSkin;
// The shear run's skin: under oscillatory shear the list is rebuilt a few times per cycle
// whatever the skin (the offset term of the rebuild test), so a thinner skin, with fewer
// listed pairs that do not touch, is cheaper: 7% fewer instructions than 0.3 at gamma0 =
// 0.01, and at omega <= 1e-3 even at gamma0 = 0.4 (docs/speed.md). Must not exceed
// kNeighbourSkin (the box-size check uses that).
inline constexpr double kShearSkin = 0.15;
static_assert(kShearSkin <= kNeighbourSkin);
using contract::limits::minimum_box_length;

// Throws EngineError(kDiverged) naming the step and the symptom when the last step produced a
// non-finite or runaway kinetic energy, or (check_overlap, on steps with diagnostics) an
// overlap deeper than half a contact distance. `context` starts the message, e.g. "dt too large".
void check_divergence(const Dynamics& dynamics, int64_t step, const char* context,
                      bool check_overlap);

}  // namespace granrheo::engine::detail
