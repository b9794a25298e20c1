// Random numbers whose values the project fixes: std::mt19937_64's raw output is specified by
// the C++ standard, and the transform to [0, 1) is ours (the standard distributions may differ
// between library versions, which would break SPEC.md "Determinism").
#pragma once

#include <cstdint>
#include <random>

namespace granrheo::engine::detail {

// The top 53 bits of one draw, scaled to [0, 1): every double in it is a multiple of 2^-53.
inline double uniform_unit(std::mt19937_64& generator) {
  return static_cast<double>(generator() >> 11) * 0x1.0p-53;
}

}  // namespace granrheo::engine::detail
