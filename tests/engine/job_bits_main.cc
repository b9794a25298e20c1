// Prints job_bits() (job_bits.h) for determinism_test, which runs this program as a child
// process under another build of the engine or another environment.
#include <cstdio>

#include "tests/engine/job_bits.h"

int main() {
  std::fputs(granrheo::engine::testing_support::job_bits().c_str(), stdout);
  return 0;
}
