// bench_engine: the engine's speed under oscillatory shear, in steps/s and particle-steps/s,
// for the paper's system (phi 0.87, mu 1, gamma0 0.01) at several N, on one thread. Each size
// is prepared once (or read from the cache folder, where prepared packings are kept as LAMMPS
// data files), then sheared for one cycle several times from the same packing; the median of
// the repeats is reported, with the spread, and the cost per particle-step in ns, which must
// stay flat as N grows.
//
//   bench_engine [--sizes 1000,4000,16000] [--omega 1e-2] [--repeats 5] [--cache DIR]
//                [--channels off,on] [--threads 1]
//
// Every repeat runs each size in turn and, for each, each variant (with and without
// protocol.dissipation_channels, and each thread count of --threads, Simulation::set_threads)
// once, rotating which goes first. Ratios are taken within a repeat (runs close together in
// time, so that a slow stretch of a shared host slows both) and their median over the repeats
// is shown with the smallest and largest: `speed-up`, a row's rate over the 1-thread row's of
// the same form and N; `cost/first N`, a row's ns per particle-step over the first size's of
// the same variant (the figure that must stay flat as N grows).
//
// Preparing N = 16000 takes minutes; the cache makes later runs start at once. Run it pinned
// to one core (`taskset -c 0 bench_engine`) on an otherwise idle machine.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "flags.h"
#include "granrheo/contract/limits.h"
#include "granrheo/contract/params.h"
#include "granrheo/engine/errors.h"
#include "granrheo/engine/packing.h"
#include "granrheo/engine/simulation.h"

namespace {

namespace engine = granrheo::engine;
namespace contract = granrheo::contract;
namespace fs = std::filesystem;

struct Options {
  std::vector<int> sizes = {1000, 4000, 16000};
  double omega = 1e-2;
  int repeats = 5;
  fs::path cache = "bench-packings";
  std::vector<bool> channels = {false, true};
  std::vector<int> threads = {1};
};

const granrheo::bench::Usage kUsage{
    "bench_engine",
    "[--sizes 1000,4000,16000] [--omega 1e-2] [--repeats 5] [--cache DIR] [--channels off,on] "
    "[--threads 1]",
    "  the engine's speed under oscillatory shear (phi 0.87, mu 1, gamma0 0.01, one cycle a\n"
    "  run): steps/s, particle-steps/s and ns a particle-step, median [min, max] of the\n"
    "  repeats, with each variant's speed-up over 1 thread and its cost over the first size's.\n"
    "  --sizes     N of each packing, comma-separated\n"
    "  --omega     the shear's angular frequency (a cycle is 2 pi / (omega dt) steps)\n"
    "  --repeats   runs of every size and variant, in turn\n"
    "  --cache     folder of prepared packings (LAMMPS data files), made if missing\n"
    "  --channels  off and/or on: protocol.dissipation_channels\n"
    "  --threads   thread counts of one job, comma-separated\n"
    "  Pin it to one core (taskset -c 0) for one-thread figures.\n"};

[[noreturn]] void usage(const std::string& problem) {
  granrheo::bench::flag_error(kUsage, problem);
}

Options parse(int argc, char** argv) {
  Options options;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") granrheo::bench::print_help(kUsage);
    if (i + 1 >= argc) usage(flag + " needs a value");
    const std::string value = argv[++i];
    try {
      if (flag == "--sizes") {
        options.sizes.clear();
        for (const std::string& part : granrheo::bench::comma_list(value))
          options.sizes.push_back(std::stoi(part));
      } else if (flag == "--threads") {
        options.threads.clear();
        for (const std::string& part : granrheo::bench::comma_list(value)) {
          const int threads = std::stoi(part);
          const std::string problem = contract::limits::threads_problem(threads);
          if (!problem.empty()) usage("--threads " + problem);
          options.threads.push_back(threads);
        }
      } else if (flag == "--channels") {
        options.channels.clear();
        for (const std::string& part : granrheo::bench::comma_list(value)) {
          if (part != "off" && part != "on") usage("--channels takes off and/or on, got " + part);
          options.channels.push_back(part == "on");
        }
      } else if (flag == "--omega") {
        options.omega = std::stod(value);
      } else if (flag == "--repeats") {
        options.repeats = std::stoi(value);
      } else if (flag == "--cache") {
        options.cache = value;
      } else {
        usage("unknown flag " + flag);
      }
    } catch (const std::logic_error&) {
      usage("bad value '" + value + "' for " + flag);
    }
  }
  if (options.repeats < 1) usage("--repeats must be >= 1");
  return options;
}

contract::Params paper_system(int n, double omega) {
  contract::Params params;
  params.n_particles = n;
  params.phi = 0.87;
  params.mu = 1.0;
  params.gamma0 = 0.01;
  params.omega = omega;
  params.cycles = 1;
  params.seed = 1;
  return params;
}

engine::Packing cached_packing(const contract::Params& params, const fs::path& cache) {
  char name[64];
  std::snprintf(name, sizeof name, "N%d_phi0.87_mu1_seed1.data", params.n_particles);
  const fs::path file = cache / name;
  if (fs::exists(file)) {
    std::ifstream in(file);
    return engine::read_lammps_data(in);
  }
  std::fprintf(stderr, "preparing N = %d (cached in %s) ...\n", params.n_particles, file.c_str());
  const auto start = std::chrono::steady_clock::now();
  engine::Packing packing = engine::prepare_packing(params);
  std::fprintf(stderr, "  prepared in %.1f s\n",
               std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  fs::create_directories(cache);
  std::ofstream out(file);
  engine::write_lammps_data(out, packing);
  return packing;
}

double median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  return n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

// The median of values[r] / reference[r] over the repeats, with the smallest and largest.
std::string ratio_column(const std::vector<double>& values, const std::vector<double>& reference) {
  std::vector<double> ratios;
  for (size_t r = 0; r < values.size(); ++r) ratios.push_back(values[r] / reference[r]);
  const auto [least, most] = std::minmax_element(ratios.begin(), ratios.end());
  char text[48];
  std::snprintf(text, sizeof text, "%.2f [%.2f, %.2f]", median(ratios), *least, *most);
  return text;
}

}  // namespace

int main(int argc, char** argv) {
  const Options options = parse(argc, argv);
  std::printf(
      "# bench_engine: phi 0.87, mu 1, gamma0 0.01, omega %g, dt 0.05, one cycle per "
      "run, %d repeats of every size and variant in turn, median [min, max]; channels: "
      "protocol.dissipation_channels (off is the default); threads: Simulation::set_threads\n",
      options.omega, options.repeats);
  struct Variant {
    bool channels;
    int threads;
    std::vector<double> rates;  // steps/s, one per repeat
  };
  struct Size {
    int n;
    contract::Params params;
    engine::Packing packing;
    std::vector<Variant> variants;
    int64_t steps = 0;
  };
  try {
    std::vector<Size> sizes;
    for (int n : options.sizes) {
      Size size{n, paper_system(n, options.omega), {}, {}};
      size.packing = cached_packing(size.params, options.cache);
      for (bool channels : options.channels) {
        for (int threads : options.threads) size.variants.push_back({channels, threads, {}});
      }
      sizes.push_back(std::move(size));
    }
    std::printf("%8s %9s %8s %10s %12s %26s %14s %19s %19s\n", "N", "channels", "threads", "steps",
                "steps/s", "particle-steps/s", "ns/particle-step", "speed-up", "cost/first N");
    for (int repeat = 0; repeat < options.repeats; ++repeat) {
      for (Size& size : sizes) {
        const size_t count = size.variants.size();
        for (size_t k = 0; k < count; ++k) {
          Variant& variant = size.variants[(repeat + k) % count];  // rotate which goes first
          size.params.dissipation_channels = variant.channels;
          engine::Simulation simulation(size.params, size.packing);
          simulation.set_threads(variant.threads);
          const auto start = std::chrono::steady_clock::now();
          simulation.run();
          const double seconds =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
          size.steps = simulation.result().steps;
          variant.rates.push_back(size.steps / seconds);
        }
      }
    }
    // Per repeat: ns per particle-step of each row, for the cost column.
    auto costs = [](const Size& size, const Variant& variant) {
      std::vector<double> ns;
      for (double rate : variant.rates) ns.push_back(1e9 / (rate * size.n));
      return ns;
    };
    for (const Size& size : sizes) {
      for (size_t v = 0; v < size.variants.size(); ++v) {
        const Variant& variant = size.variants[v];
        const double rate = median(variant.rates);
        const auto [low, high] = std::minmax_element(variant.rates.begin(), variant.rates.end());
        char spread[64];
        std::snprintf(spread, sizeof spread, "%.3e [%.2e, %.2e]", rate * size.n, *low * size.n,
                      *high * size.n);
        std::string speedup = "-";
        for (const Variant& one : size.variants) {
          if (one.channels == variant.channels && one.threads == 1) {
            speedup = ratio_column(variant.rates, one.rates);
          }
        }
        const std::string cost =
            ratio_column(costs(size, variant), costs(sizes[0], sizes[0].variants[v]));
        std::printf("%8d %9s %8d %10lld %12.4g %26s %14.2f %19s %19s\n", size.n,
                    variant.channels ? "on" : "off", variant.threads,
                    static_cast<long long>(size.steps), rate, spread, 1e9 / (rate * size.n),
                    speedup.c_str(), cost.c_str());
      }
    }
    std::fflush(stdout);
  } catch (const engine::EngineError& error) {
    std::fprintf(stderr, "bench_engine: %s: %s\n", engine::to_string(error.code()), error.what());
    return 1;
  }
  return 0;
}
