// The table of malformed sweeps that validation must refuse, each with the words of its
// refusal; shared by the validation test (the checks alone) and the service test (the same
// table through a running server).
#pragma once

#include <cmath>
#include <functional>
#include <limits>
#include <ostream>

#include "granrheo.pb.h"
#include "tests/server/test_support.h"

namespace granrheo::server::testing {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
inline constexpr double kInf = std::numeric_limits<double>::infinity();

inline v1::SubmitRequest valid_request() {
  v1::SubmitRequest request;
  *request.mutable_spec() = small_sweep({0.1, 1.0}, {1e-4, 1e-2}, 2);
  return request;
}

struct MalformedCase {
  const char* what;
  std::function<void(v1::SweepSpec&)> spoil;
  const char* message;  // expected substring of the refusal
};

inline void PrintTo(const MalformedCase& malformed, std::ostream* out) { *out << malformed.what; }

inline const MalformedCase kMalformed[] = {
    {"NaN mu", [](auto& s) { s.set_mu(1, kNaN); }, "spec.mu[1]: must be in [0, 1000], got nan"},
    {"negative mu", [](auto& s) { s.set_mu(0, -0.1); },
     "spec.mu[0]: must be in [0, 1000], got -0.1"},
    {"infinite mu", [](auto& s) { s.set_mu(0, kInf); },
     "spec.mu[0]: must be in [0, 1000], got inf"},
    {"zero gamma0", [](auto& s) { s.add_gamma0(0); },
     "spec.gamma0[2]: must be in [1e-08, 1], got 0"},
    {"gamma0 above 1", [](auto& s) { s.set_gamma0(0, 1.5); },
     "spec.gamma0[0]: must be in [1e-08, 1]"},
    {"NaN gamma0", [](auto& s) { s.set_gamma0(0, kNaN); },
     "spec.gamma0[0]: must be in [1e-08, 1], got nan"},
    {"duplicate gamma0", [](auto& s) { s.add_gamma0(1e-2); },
     "spec.gamma0[2]: duplicate value 0.01"},
    {"empty mu", [](auto& s) { s.clear_mu(); }, "spec.mu: must list at least one value"},
    {"empty gamma0", [](auto& s) { s.clear_gamma0(); },
     "spec.gamma0: must list at least one value"},
    {"zero samples", [](auto& s) { s.set_samples(0); },
     "spec.samples: must be in [1, 1000], got 0"},
    {"negative samples", [](auto& s) { s.set_samples(-3); }, "spec.samples: must be in [1, 1000]"},
    {"too many samples", [](auto& s) { s.set_samples(1001); },
     "spec.samples: must be in [1, 1000]"},
    {"huge grid",
     [](auto& s) {
       for (int i = 0; i < 98; ++i) s.add_mu(2.0 + i);
       s.set_samples(100);
     },
     "spec.mu x gamma0 x samples: at most 10000 jobs, got 20000"},
    {"long name", [](auto& s) { s.set_name(std::string(201, 'x')); },
     "spec.name: at most 200 characters, got 201"},
    {"seed overflow", [](auto& s) { s.set_base_seed(std::numeric_limits<uint64_t>::max()); },
     "spec.base_seed"},
    {"zero omega", [](auto& s) { s.mutable_protocol()->set_omega(0); },
     "spec.protocol.omega: must be in (0, 1], got 0"},
    {"negative omega", [](auto& s) { s.mutable_protocol()->set_omega(-1e-4); },
     "spec.protocol.omega: must be in (0, 1]"},
    {"NaN dt", [](auto& s) { s.mutable_protocol()->set_dt(kNaN); },
     "spec.protocol.dt: must be in [1e-05, 0.0579777] for kn = 1, eta_n = 1, eta_t = 1"},
    {"dt too large", [](auto& s) { s.mutable_protocol()->set_dt(0.1); },
     "spec.protocol.dt: must be in [1e-05, 0.0579777] for kn = 1, eta_n = 1, eta_t = 1 (above "
     "it the dashpots over-damp a small disk in one step, or its springs take under 10 steps "
     "per collision: limits.h), got 0.1"},
    {"dt too large for stiff springs",
     [](auto& s) {
       s.mutable_protocol()->set_kn(100);
       s.mutable_protocol()->set_dt(0.05);
     },
     "spec.protocol.dt: must be in [1e-05, 0.0151523] for kn = 100"},
    {"phi too high", [](auto& s) { s.mutable_protocol()->set_phi(0.95); },
     "spec.protocol.phi: must be in (0, 0.95), got 0.95"},
    {"one particle", [](auto& s) { s.mutable_protocol()->set_n_particles(1); },
     "spec.protocol.n_particles: must be in [2, 1000000], got 1"},
    {"zero cycles", [](auto& s) { s.mutable_protocol()->set_cycles(0); },
     "spec.protocol.cycles: must be in [1, 100000], got 0"},
    {"too many cycles", [](auto& s) { s.mutable_protocol()->set_cycles(100001); },
     "spec.protocol.cycles: must be in [1, 100000]"},
    {"zero kn", [](auto& s) { s.mutable_protocol()->set_kn(0); },
     "spec.protocol.kn: must be in (0, 1e+06], got 0"},
    {"zero kt", [](auto& s) { s.mutable_protocol()->set_kt(0); },
     "spec.protocol.kt: must be in (0, 1e+06], got 0"},
    {"negative eta_t", [](auto& s) { s.mutable_protocol()->set_eta_t(-1); },
     "spec.protocol.eta_t: must be in [0, 1e+06], got -1"},
    {"unknown contact law",
     [](auto& s) { s.mutable_protocol()->set_contact_law(static_cast<v1::ContactLaw>(7)); },
     "spec.protocol.contact_law: must be CONTACT_LAW_PAPER (\"paper\") or CONTACT_LAW_LAMMPS "
     "(\"lammps\"), got 7"},
    {"unknown equations",
     [](auto& s) { s.mutable_protocol()->set_equations(static_cast<v1::Equations>(5)); },
     "spec.protocol.equations: must be EQUATIONS_SLLOD (\"sllod\") or EQUATIONS_NEWTON "
     "(\"newton\"), got 5"},
    // A start denser than phi starts at phi (the engine's rule): only phi's own range binds.
    {"phi_initial at the densest phi",
     [](auto& s) { s.mutable_protocol()->mutable_preparation()->set_phi_initial(0.95); },
     "spec.protocol.preparation.phi_initial: must be in (0, 0.95), got 0.95"},
    {"too few disks for the box at the largest gamma0",
     [](auto& s) { s.mutable_protocol()->set_n_particles(8); },
     "spec.protocol.n_particles: must be >= 11 at phi = 0.87, gamma0 = 0.01: the neighbour list "
     "needs a box at least 2 (d0 + 0.3 d0)(1 + gamma0) = 2.63 d0 wide, and 8 disks make one of "
     "2.34 d0; got 8"},
    {"zero phi_step", [](auto& s) { s.mutable_protocol()->mutable_preparation()->set_phi_step(0); },
     "spec.protocol.preparation.phi_step: must be in (0, 0.1], got 0"},
    {"zero relax steps",
     [](auto& s) { s.mutable_protocol()->mutable_preparation()->set_relax_max_steps(0); },
     "spec.protocol.preparation.relax_max_steps: must be in [1, 10000000000], got 0"},
    {"msd reference past the end",
     [](auto& s) { s.mutable_protocol()->set_msd_reference_cycle(4); },
     "spec.protocol.msd_reference_cycle: must be in [0, 3], got 4"},
    {"trajectory particle out of range",
     [](auto& s) { s.mutable_protocol()->add_trajectory_particles(16); },
     "spec.protocol.trajectory_particles[0]: must be in [0, 15], got 16"},
    // Inputs that used to be accepted and then could never finish, or finished as garbage.
    {"subnormal gamma0", [](auto& s) { s.set_gamma0(0, 5e-324); },
     "spec.gamma0[0]: must be in [1e-08, 1], got 4.94066e-324"},
    {"omega with no end of cycle", [](auto& s) { s.mutable_protocol()->set_omega(1e-300); },
     "spec.protocol.omega: must be >= 1.26e-08 at dt = 0.05 (omega = 1e-300 gives 1.26e+302 "
     "steps per cycle; at most 1e+10)"},
    {"phi_step that compresses for ever",
     [](auto& s) { s.mutable_protocol()->mutable_preparation()->set_phi_step(1e-300); },
     "spec.protocol.preparation.phi_step: must be >= 2.4e-09 with steps_per_compression = 20"},
    {"trajectories larger than a message",
     [](auto& s) {
       for (int particle = 0; particle < 16; ++particle) {
         s.mutable_protocol()->add_trajectory_particles(particle);
       }
       s.mutable_protocol()->set_trajectory_samples_per_cycle(100000);
     },
     "spec.protocol.trajectory_samples_per_cycle: must be <= 18008 with 16 trajectory particles"},
    {"a job of a million core-hours",
     [](auto& s) {
       s.mutable_protocol()->set_n_particles(1000000);
       s.mutable_protocol()->set_cycles(100000);
     },
     "spec.protocol.cycles: must be smaller: the job would take 1.26e+17 particle-steps"},
    {"early stop tolerance NaN",
     [](auto& s) {
       s.mutable_protocol()->mutable_early_stop()->set_enabled(true);
       s.mutable_protocol()->mutable_early_stop()->set_dr_tolerance(kNaN);
     },
     "spec.protocol.early_stop.dr_tolerance: must be in (0, 1], got nan"},
    // The omega and phi axes: each value under its list entry, with the protocol field's words.
    {"zero omega in the list", [](auto& s) { s.add_omega(1e-3), s.add_omega(0); },
     "spec.omega[1]: must be in (0, 1], got 0"},
    {"phi list value too high", [](auto& s) { s.add_phi(0.87), s.add_phi(0.95); },
     "spec.phi[1]: must be in (0, 0.95), got 0.95"},
    {"omega twice in the list", [](auto& s) { s.add_omega(1e-3), s.add_omega(1e-3); },
     "spec.omega[1]: duplicate value 0.001"},
    {"omega both as a list and in the protocol",
     [](auto& s) {
       s.add_omega(1e-3);
       s.mutable_protocol()->set_omega(1e-2);
     },
     "spec.omega: give omega either as this list or as protocol.omega, not both"},
    {"omega list value with no end of cycle",
     [](auto& s) { s.add_omega(1e-2), s.add_omega(1e-300); },
     "spec.omega[1]: must be >= 1.26e-08 at dt = 0.05 (omega = 1e-300 gives 1.26e+302 "
     "steps per cycle; at most 1e+10)"},
    {"a job of a million core-hours at one omega of the list",
     [](auto& s) {
       s.mutable_protocol()->set_n_particles(10000);
       s.mutable_protocol()->set_cycles(1000);
       s.add_omega(1e-2), s.add_omega(1e-6);
     },
     "spec.protocol.cycles: must be smaller: the job would take 1.26e+15 particle-steps"},
    {"more jobs than a sweep may have, counting the axes",
     [](auto& s) {
       for (int i = 1; i <= 50; ++i) s.add_omega(i * 1e-3);
       for (int i = 0; i < 50; ++i) s.add_phi(0.8 + i * 1e-3);
     },
     "spec.omega x phi x mu x gamma0 x samples: at most 10000 jobs, got 20000"},
    {"unknown field in the protocol",
     [](auto& s) {
       s.mutable_protocol()
           ->GetReflection()
           ->MutableUnknownFields(s.mutable_protocol())
           ->AddVarint(99, 1);
     },
     "spec.protocol: unknown field number 99"},
    {"unknown field in the spec",
     [](auto& s) { s.GetReflection()->MutableUnknownFields(&s)->AddFixed64(42, 7); },
     "spec: unknown field number 42"},
};

}  // namespace granrheo::server::testing
