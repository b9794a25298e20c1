// memory_probe: what this machine's memory gives one core, against the size of the data, so
// that the engine's cost per particle-step against N (bench_engine) can be read against it.
// For each size it prints the latency of a random 64-byte line (a pointer chase through the
// lines in a random cyclic order, so that no prefetcher can guess the next one), with 4 KB
// pages and with the buffer advised for 2 MB transparent huge pages (madvise MADV_HUGEPAGE;
// "-" where the kernel gave none), and the bandwidth of a sequential read.
//
//   memory_probe [--sizes-mb 0.5,1,2,3,4,6,8,16,32,64] [--hops 20000000]
//
// Run it pinned to one core (`taskset -c 0 memory_probe`); the shortest of three timings of
// each is printed.
#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "flags.h"

namespace {

constexpr size_t kLine = 64;
constexpr size_t kHugePage = size_t{2} << 20;

struct Options {
  std::vector<double> sizes_mb = {0.5, 1, 2, 3, 4, 6, 8, 16, 32, 64};
  int64_t hops = 20000000;
};

const granrheo::bench::Usage kUsage{
    "memory_probe", "[--sizes-mb 0.5,1,2,3,4,6,8,16,32,64] [--hops 20000000]",
    "  random-line latency (4 KB and 2 MB pages) and sequential read bandwidth against\n"
    "  the size of the data, one core; pin it with taskset.\n"};

[[noreturn]] void usage(const std::string& problem) {
  granrheo::bench::flag_error(kUsage, problem);
}

Options parse(int argc, char** argv) {
  Options options;
  for (int k = 1; k < argc; ++k) {
    const std::string flag = argv[k];
    if (flag == "--help" || flag == "-h") granrheo::bench::print_help(kUsage);
    if (k + 1 >= argc) usage(flag + " needs a value");
    const std::string value = argv[++k];
    try {
      if (flag == "--sizes-mb") {
        options.sizes_mb.clear();
        for (const std::string& part : granrheo::bench::comma_list(value)) {
          const double mb = std::stod(part);
          if (!(mb >= 0.01 && mb <= 4096)) usage("--sizes-mb: each size must be in [0.01, 4096]");
          options.sizes_mb.push_back(mb);
        }
      } else if (flag == "--hops") {
        options.hops = std::stoll(value);
        if (options.hops < 1000) usage("--hops must be at least 1000");
      } else {
        usage("unknown flag " + flag);
      }
    } catch (const std::logic_error&) {
      usage(flag + " takes a number, got " + value);
    }
  }
  return options;
}

// A buffer of `bytes` aligned to 2 MB, advised for huge pages or not, every page touched.
struct Buffer {
  explicit Buffer(size_t bytes, bool huge) : size((bytes + kHugePage - 1) / kHugePage * kHugePage) {
    data = static_cast<unsigned char*>(std::aligned_alloc(kHugePage, size));
    if (data == nullptr) throw std::runtime_error("out of memory");
    if (huge) madvise(data, size, MADV_HUGEPAGE);
    std::memset(data, 0, size);
  }
  ~Buffer() { std::free(data); }
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  size_t size;
  unsigned char* data;
};

// The kB of this process's memory in transparent huge pages (/proc/self/smaps_rollup).
long huge_kb() {
  std::ifstream in("/proc/self/smaps_rollup");
  std::string key;
  long value = 0;
  while (in >> key) {
    if (key == "AnonHugePages:") {
      in >> value;
      return value;
    }
    in.ignore(1 << 20, '\n');
  }
  return 0;
}

template <class F>
double shortest_seconds(F&& f) {
  double best = 1e300;
  for (int trial = 0; trial < 3; ++trial) {
    const auto start = std::chrono::steady_clock::now();
    f();
    best = std::min(
        best, std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  return best;
}

// ns per hop of a chase through `bytes` of lines in a random cycle, or -1 when `huge` asked
// for huge pages and the kernel gave the buffer none.
double chase_ns(size_t bytes, bool huge, int64_t hops, uint64_t& sink) {
  const long huge_before = huge_kb();
  Buffer buffer(bytes, huge);
  if (huge && huge_kb() <= huge_before) return -1.0;
  const size_t lines = std::max<size_t>(2, bytes / kLine);
  std::vector<size_t> order(lines);
  std::iota(order.begin(), order.end(), size_t{0});
  std::shuffle(order.begin(), order.end(), std::mt19937_64(1));
  auto* slots = reinterpret_cast<size_t*>(buffer.data);
  constexpr size_t kStride = kLine / sizeof(size_t);
  for (size_t k = 0; k < lines; ++k) slots[order[k] * kStride] = order[(k + 1) % lines] * kStride;
  size_t at = order[0] * kStride;
  for (size_t k = 0; k < lines; ++k) at = slots[at];  // once round, to warm the caches
  const double seconds = shortest_seconds([&] {
    for (int64_t k = 0; k < hops; ++k) at = slots[at];
  });
  sink += at;
  return seconds * 1e9 / static_cast<double>(hops);
}

// GB/s of a sequential read of `bytes` (16 independent sums, so that the adds do not limit it).
__attribute__((noinline)) double read_sum(const double* values, size_t n) {
  double sums[16] = {};
  for (size_t i = 0; i + 16 <= n; i += 16) {
    for (int k = 0; k < 16; ++k) sums[k] += values[i + k];
  }
  return std::accumulate(sums, sums + 16, 0.0);
}

double read_gb_per_s(size_t bytes, double& sink) {
  Buffer buffer(bytes, false);
  const auto* values = reinterpret_cast<const double*>(buffer.data);
  const size_t n = bytes / sizeof(double);
  const int64_t passes = std::max<int64_t>(1, (int64_t{1} << 31) / static_cast<int64_t>(bytes));
  sink += read_sum(values, n);
  const double seconds = shortest_seconds([&] {
    for (int64_t pass = 0; pass < passes; ++pass) {
      sink += read_sum(values, n);
      asm volatile("" ::: "memory");  // every pass reads the memory again
    }
  });
  return static_cast<double>(passes) * static_cast<double>(n * sizeof(double)) / seconds / 1e9;
}

}  // namespace

int main(int argc, char** argv) {
  const Options options = parse(argc, argv);
  // (With THP "always" the 4 KB column gets huge pages too.)
  std::string thp = "unknown";
  std::getline(std::ifstream("/sys/kernel/mm/transparent_hugepage/enabled"), thp);
  std::printf(
      "# memory_probe: random 64-byte line latency (pointer chase, %lld hops, shortest "
      "of 3) and sequential read bandwidth, one core; transparent huge pages: %s\n",
      static_cast<long long>(options.hops), thp.c_str());
  std::printf("%10s %22s %22s %22s\n", "size MB", "latency 4 KB pages ns", "latency 2 MB pages ns",
              "sequential read GB/s");
  uint64_t chase_sink = 0;
  double read_sink = 0.0;
  for (double mb : options.sizes_mb) {
    const size_t bytes = static_cast<size_t>(mb * 1024 * 1024);
    const double small = chase_ns(bytes, false, options.hops, chase_sink);
    const double huge = chase_ns(bytes, true, options.hops, chase_sink);
    const double read = read_gb_per_s(bytes, read_sink);
    char huge_text[32];
    if (huge < 0) {
      std::snprintf(huge_text, sizeof huge_text, "-");
    } else {
      std::snprintf(huge_text, sizeof huge_text, "%.1f", huge);
    }
    std::printf("%10.2f %22.1f %22s %22.1f\n", mb, small, huge_text, read);
  }
  // (The sinks keep the timed loops from being optimized away.)
  if (chase_sink == 1 && read_sink == 0.5) std::printf("\n");
  return 0;
}
