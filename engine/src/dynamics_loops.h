// What the files of Dynamics (dynamics.cc, neighbour_list.cc) share: the attribute that
// compiles a loop twice, for AVX2 and for the baseline, and the four-lane partial sums those
// loops are written with, and wrapping a coordinate into the box.
#pragma once

#include <cmath>

#if GRANRHEO_HAVE_AVX2_KERNEL
// An AVX2 clone next to the baseline one, picked at load time (x86-64 only). Without
// -ffast-math the compiler keeps every operation's order, so both clones compute the same
// numbers.
#define GRANRHEO_AVX2_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define GRANRHEO_AVX2_CLONES
#endif

namespace granrheo::engine::detail {

// The cloned loops' sums are written as four partial sums (lane i % 4, added as
// (l0 + l1) + (l2 + l3)) so that the compiler can vectorize them at all.
inline constexpr int kLanes = 4;

inline double lane_total(const double* partial) {
  return (partial[0] + partial[1]) + (partial[2] + partial[3]);
}

// lanes[i % 4] += values[i] (or -=, with `subtract`) for i = 0 .. n-1 in order: a cloned loop's
// four partial sums from its stored operands (the threaded step's reductions).
void add_lanes(const double* values, int n, bool subtract, double* lanes);
// The same for two arrays of n at once (each sum a chain of dependent adds, so two chains in
// one loop take about the time of one).
void add_lanes_pair(const double* values_a, bool subtract_a, double* lanes_a,
                    const double* values_b, bool subtract_b, double* lanes_b, int n);

// `value` wrapped into [0, length).
inline double wrap(double value, double length) {
  double wrapped = value - length * std::floor(value / length);
  // floor() can leave exactly `length` for tiny negative values.
  if (wrapped >= length) wrapped -= length;
  if (wrapped < 0.0) wrapped = 0.0;
  return wrapped;
}

// d - length * round(d / length) for a difference d of two coordinates wrapped into
// [0, length), so |d| < length: the same bits by comparisons (|d / length| rounds to >= 0.5
// exactly when |d| >= length / 2, and length * +-1 is exact; d - length * -0 is d + 0, which
// makes a -0 +0), without the division and the call to round() of the general form (the
// rebuild's innermost loop uses it).
inline double nearest_image(double d, double length) {
  const double half = 0.5 * length;
  if (d >= half) return d - length;
  if (d <= -half) return d + length;
  return d + 0.0;
}

}  // namespace granrheo::engine::detail
