// Determinism across machines (SPEC.md: the same job gives the same bits on any worker running
// the same build): the job of job_bits.h in this process (on an AVX2 machine: the AVX2 clones
// of the integration loops and the AVX2 force loop), in a child process with
// GRANRHEO_SCALAR_KERNEL=1 (scalar force loop), and in a child built from an engine compiled
// without any AVX2 code (the baseline code that the "default" target_clones clone runs on a
// machine without AVX2; glibc's hardware-capability tunables cannot force that clone, as
// GCC's resolver reads CPUID itself) must agree in every bit.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "engine/src/dynamics.h"
#include "tests/engine/job_bits.h"

namespace granrheo::engine {
namespace {

std::string output_of(const std::string& command) {
  std::string out;
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return out;
  char buffer[4096];
  size_t read = 0;
  while ((read = std::fread(buffer, 1, sizeof buffer, pipe)) > 0) out.append(buffer, read);
  EXPECT_EQ(pclose(pipe), 0) << command;
  return out;
}

TEST(Determinism, SameBitsWithTheScalarLoopAndTheBaselineClones) {
  std::printf("this process runs the AVX2 force loop: %s\n",
              detail::vector_kernel_available() ? "yes" : "no");
  const std::string here = testing_support::job_bits();
  ASSERT_GT(here.size(), 1000u);
  const std::string scalar = output_of("GRANRHEO_SCALAR_KERNEL=1 " GRANRHEO_JOB_BITS);
  const std::string baseline = output_of(GRANRHEO_JOB_BITS_BASELINE);
  EXPECT_TRUE(scalar == here) << "scalar force loop differs:\n" << scalar << "\nvs\n" << here;
  EXPECT_TRUE(baseline == here) << "baseline build differs:\n" << baseline << "\nvs\n" << here;
}

}  // namespace
}  // namespace granrheo::engine
