// Neumaier's compensated sum: G'_n, G''_n and the energy balance add ~1e6 terms per cycle,
// which a plain double sum would round away (SPEC.md "Observables").
#pragma once

#include <cmath>

namespace granrheo::engine::detail {

struct CompensatedSum {
  double sum = 0.0;
  double compensation = 0.0;

  void add(double value) {
    const double total = sum + value;
    if (std::fabs(sum) >= std::fabs(value)) {
      compensation += (sum - total) + value;
    } else {
      compensation += (value - total) + sum;
    }
    sum = total;
  }
  double value() const { return sum + compensation; }
  void reset() { sum = compensation = 0.0; }

  template <class Archive>
  void visit(Archive& archive) {
    archive(sum);
    archive(compensation);
  }
};

}  // namespace granrheo::engine::detail
