// The server accepts a sweep exactly when the engine takes each of its jobs as the worker will
// run them, for values on both sides of every bound: a refused sweep is refused with the
// engine's own message, and every job of an accepted one prepares its packing and constructs a
// Simulation (the engine's checks after the contract's, the box of the prepared packing among
// them). A sweep the server accepted and a worker then refused would fail only when leased.
#include <gtest/gtest.h>

#include <functional>
#include <string>
#include <vector>

#include "granrheo/contract/job_params.h"
#include "granrheo/contract/limits.h"
#include "granrheo/contract/params.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"
#include "granrheo/engine/simulation.h"
#include "server/validation.h"

namespace granrheo {
namespace {

struct Case {
  std::string what;
  std::function<void(v1::SweepSpec&)> change;
};

v1::SweepSpec base_sweep() {
  v1::SweepSpec spec;
  spec.add_mu(0.5);
  spec.add_gamma0(1e-2);
  spec.set_samples(1);
  spec.mutable_protocol()->set_n_particles(64);
  spec.mutable_protocol()->set_cycles(4);
  // A short compression, so that each accepted case prepares its packing in a blink.
  spec.mutable_protocol()->mutable_preparation()->set_phi_initial(0.86);
  return spec;
}

// What the engine says of the sweep's jobs: "" when it takes every one.
std::string engine_verdict(const v1::SweepSpec& spec) {
  for (const server::ExpandedJob& job : server::expand_sweep(spec)) {
    contract::Params params;
    try {
      params = contract::to_params(job.params);
    } catch (const std::exception& error) {
      return error.what();
    }
    const std::vector<contract::FieldError> errors = contract::validate_prepared(params);
    if (!errors.empty()) return errors.front().message;
  }
  return "";
}

// The engine's objection to running the sweep's first job ("" when it prepares the packing and
// constructs the Simulation): what a worker does with a leased job.
std::string engine_run_verdict(const v1::SweepSpec& spec) {
  const contract::Params params = contract::to_params(server::expand_sweep(spec).front().params);
  try {
    const engine::Packing packing = engine::prepare_packing(params);
    engine::Simulation simulation(params, packing);
  } catch (const engine::EngineError& error) {
    if (error.code() == engine::ErrorCode::kInvalidParams) return error.what();
  }
  return "";
}

std::vector<Case> cases() {
  std::vector<Case> all;
  auto protocol = [](auto set) {
    return [set](v1::SweepSpec& spec) { set(*spec.mutable_protocol()); };
  };
  auto prep = [](auto set) {
    return [set](v1::SweepSpec& spec) { set(*spec.mutable_protocol()->mutable_preparation()); };
  };
  auto stop = [](auto set) {
    return [set](v1::SweepSpec& spec) {
      spec.mutable_protocol()->mutable_early_stop()->set_enabled(true);
      set(*spec.mutable_protocol()->mutable_early_stop());
    };
  };
  all.push_back({"the base sweep", [](v1::SweepSpec&) {}});
  for (int n : {1, 2, 8, 10, 11, 12, 22, 23, 24}) {
    for (double gamma0 : {1e-2, 0.5, 1.0}) {
      all.push_back({"N " + std::to_string(n) + " gamma0 " + std::to_string(gamma0),
                     [n, gamma0](v1::SweepSpec& spec) {
                       spec.mutable_protocol()->set_n_particles(n);
                       spec.set_gamma0(0, gamma0);
                     }});
    }
  }
  for (double phi : {0.0, 1e-3, 0.5, 0.87, 0.9499, 0.95, 1.0}) {
    all.push_back({"phi " + std::to_string(phi), protocol([phi](auto& p) { p.set_phi(phi); })});
  }
  for (double dt : {0.0, 9e-6, 1e-5, 0.05, 0.0579, 0.058, 0.2}) {
    all.push_back({"dt " + std::to_string(dt), protocol([dt](auto& p) { p.set_dt(dt); })});
  }
  for (double omega : {0.0, 1e-8, 1e-4, 1.0, 1.01}) {
    all.push_back(
        {"omega " + std::to_string(omega), protocol([omega](auto& p) { p.set_omega(omega); })});
  }
  for (int cycles : {0, 1, contract::limits::kMaxCycles, contract::limits::kMaxCycles + 1}) {
    all.push_back({"cycles " + std::to_string(cycles),
                   protocol([cycles](auto& p) { p.set_cycles(cycles); })});
  }
  for (double kt : {-1.0, 0.0, 1e-9, 0.2}) {
    all.push_back({"kt " + std::to_string(kt), protocol([kt](auto& p) { p.set_kt(kt); })});
  }
  for (double eta : {-1.0, 0.0, 1.0}) {
    all.push_back({"eta_n " + std::to_string(eta), protocol([eta](auto& p) { p.set_eta_n(eta); })});
    all.push_back({"eta_t " + std::to_string(eta), protocol([eta](auto& p) { p.set_eta_t(eta); })});
  }
  for (double phi_initial : {0.0, 0.5, 0.87, 0.9, 0.95}) {
    all.push_back({"phi_initial " + std::to_string(phi_initial),
                   prep([phi_initial](auto& p) { p.set_phi_initial(phi_initial); })});
  }
  for (int steps : {-1, 0, 1, 20}) {
    all.push_back({"steps_per_compression " + std::to_string(steps),
                   prep([steps](auto& p) { p.set_steps_per_compression(steps); })});
  }
  for (int64_t steps : {int64_t{-1}, int64_t{0}, int64_t{1}, contract::limits::kMaxRelaxSteps,
                        contract::limits::kMaxRelaxSteps + 1}) {
    all.push_back({"relax_max_steps " + std::to_string(steps),
                   prep([steps](auto& p) { p.set_relax_max_steps(steps); })});
  }
  for (double temperature : {0.0, 1e-8, 1.0, 2.0}) {
    all.push_back({"relax_temperature " + std::to_string(temperature),
                   prep([temperature](auto& p) { p.set_relax_temperature(temperature); })});
  }
  for (int reference : {-1, 0, 4, 5}) {
    all.push_back({"msd_reference_cycle " + std::to_string(reference),
                   protocol([reference](auto& p) { p.set_msd_reference_cycle(reference); })});
  }
  for (int samples : {0, 1, contract::limits::kMaxTrajectorySamplesPerCycle + 1}) {
    all.push_back(
        {"trajectory_samples_per_cycle " + std::to_string(samples), protocol([samples](auto& p) {
           p.add_trajectory_particles(0);
           p.set_trajectory_samples_per_cycle(samples);
         })});
  }
  for (double kn :
       {0.0, 1.0, contract::limits::kMaxStiffness, 2 * contract::limits::kMaxStiffness}) {
    all.push_back({"kn " + std::to_string(kn), protocol([kn](auto& p) { p.set_kn(kn); })});
  }
  for (double step : {0.0, 1e-4, 0.1, 0.2}) {
    all.push_back(
        {"phi_step " + std::to_string(step), prep([step](auto& p) { p.set_phi_step(step); })});
  }
  for (double tolerance : {0.0, 1e-3, 1.0, 1.5}) {
    all.push_back({"dr_tolerance " + std::to_string(tolerance),
                   stop([tolerance](auto& s) { s.set_dr_tolerance(tolerance); })});
    all.push_back({"modulus_tolerance " + std::to_string(tolerance),
                   stop([tolerance](auto& s) { s.set_modulus_tolerance(tolerance); })});
    all.push_back({"area_tolerance " + std::to_string(tolerance),
                   stop([tolerance](auto& s) { s.set_area_tolerance(tolerance); })});
  }
  for (int consecutive : {0, 1, 4, 5}) {
    all.push_back({"consecutive_cycles " + std::to_string(consecutive),
                   stop([consecutive](auto& s) { s.set_consecutive_cycles(consecutive); })});
  }
  for (int particle : {-1, 0, 63, 64}) {
    all.push_back({"trajectory particle " + std::to_string(particle),
                   protocol([particle](auto& p) { p.add_trajectory_particles(particle); })});
  }
  all.push_back({"linear response with the lammps law", protocol([](auto& p) {
                   p.set_linear_response(true);
                   p.set_contact_law(v1::CONTACT_LAW_LAMMPS);
                 })});
  return all;
}

TEST(ServerAndEngine, AcceptTheSameSweeps) {
  int accepted = 0, refused = 0;
  for (const Case& test : cases()) {
    SCOPED_TRACE(test.what);
    v1::SubmitRequest request;
    *request.mutable_spec() = base_sweep();
    test.change(*request.mutable_spec());
    const std::string server = server::describe(server::validate_submit(request));
    const std::string engine = engine_verdict(request.spec());
    EXPECT_EQ(server.empty(), engine.empty()) << "server: " << server << "\nengine: " << engine;
    if (server.empty()) {
      EXPECT_EQ(engine_run_verdict(request.spec()), "");
      ++accepted;
    } else {
      // The same words: "spec.protocol.n_particles: " + the engine's message.
      EXPECT_NE(server.find(": " + engine), std::string::npos)
          << "server: " << server << "\nengine: " << engine;
      ++refused;
    }
  }
  // Both sides of the bounds were tried.
  EXPECT_GT(accepted, 20);
  EXPECT_GT(refused, 20);
}

}  // namespace
}  // namespace granrheo
