#include "server/results.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <string>
#include <utility>

#include "granrheo/contract/phase.h"
#include "server/validation.h"

namespace granrheo::server {

namespace {

bool same_value(double a, double b) { return std::abs(a - b) <= 1e-9 * std::abs(b); }

// Index of `value` in a grid list, or -1.
int index_in(const google::protobuf::RepeatedField<double>& list, double value) {
  for (int i = 0; i < list.size(); ++i) {
    if (same_value(value, list[i])) return i;
  }
  return -1;
}

}  // namespace

v1::Estimate estimate(const std::vector<double>& values) {
  v1::Estimate result;
  const double n = static_cast<double>(values.size());
  double sum = 0;
  for (double value : values) sum += value;
  const double mean = sum / n;
  result.set_mean(mean);
  if (values.size() > 1) {
    double squares = 0;
    for (double value : values) squares += (value - mean) * (value - mean);
    result.set_standard_error(std::sqrt(squares / (n - 1) / n));  // unset for one value
  }
  return result;
}

std::vector<v1::ResultRow> aggregate_results(const v1::SweepSpec& spec,
                                             const std::vector<SampleOutcome>& outcomes) {
  const int reference = index_in(spec.gamma0(), kLinearResponseGamma0);
  const std::vector<double> omegas = sweep_omegas(spec), phis = sweep_phis(spec);
  // An axis the spec does not list has one value: every outcome is at index 0 of it.
  const auto axis_index = [](const google::protobuf::RepeatedField<double>& list, double value) {
    return list.empty() ? 0 : index_in(list, value);
  };
  // (omega, phi, mu, gamma0) indices -> outcomes of that grid point; (omega, phi, mu indices,
  // sample) -> G'_0.
  using Point = std::array<int, 4>;
  std::map<Point, std::vector<const SampleOutcome*>> points;
  std::map<Point, double> linear_modulus;
  for (const SampleOutcome& outcome : outcomes) {
    const int o = axis_index(spec.omega(), outcome.omega);
    const int p = axis_index(spec.phi(), outcome.phi);
    const int m = index_in(spec.mu(), outcome.mu);
    const int g = index_in(spec.gamma0(), outcome.gamma0);
    if (o < 0 || p < 0 || m < 0 || g < 0) continue;
    points[{o, p, m, g}].push_back(&outcome);
    if (g == reference && outcome.state == v1::DONE && outcome.summary) {
      linear_modulus[{o, p, m, outcome.sample}] = outcome.summary->storage_modulus();
    }
  }
  std::vector<v1::ResultRow> rows;
  for (int o = 0; o < static_cast<int>(omegas.size()); ++o) {
    for (int p = 0; p < static_cast<int>(phis.size()); ++p) {
      for (int m = 0; m < spec.mu_size(); ++m) {
        for (int g = 0; g < spec.gamma0_size(); ++g) {
          v1::ResultRow row;
          row.set_omega(omegas[o]);
          row.set_phi(phis[p]);
          row.set_mu(spec.mu(m));
          row.set_gamma0(spec.gamma0(g));
          std::vector<double> storage, loss, area, ratio, diffusion, exact, exact_ratio;
          int reversible = 0, irreversible = 0, unknown = 0, failed = 0;
          std::vector<std::pair<int, std::string>> builds;  // (sample, build version)
          for (const SampleOutcome* outcome : points[{o, p, m, g}]) {
            if (outcome->state == v1::FAILED) ++failed;
            if (outcome->state != v1::DONE || !outcome->summary) continue;
            const v1::JobSummary& summary = *outcome->summary;
            if (!summary.build_version().empty()) {
              builds.emplace_back(outcome->sample, summary.build_version());
            }
            storage.push_back(summary.storage_modulus());
            loss.push_back(summary.loss_modulus());
            area.push_back(summary.loop_area());
            if (summary.has_diffusion()) diffusion.push_back(summary.diffusion());
            const std::optional<double> d =
                summary.has_diffusion() ? std::optional<double>(summary.diffusion()) : std::nullopt;
            switch (contract::classify_phase(summary.dr_over_gamma0(), d)) {
              case contract::Verdict::kReversible:
                ++reversible;
                break;
              case contract::Verdict::kIrreversible:
                ++irreversible;
                break;
              case contract::Verdict::kUnknown:
                ++unknown;
                break;
            }
            // protocol.linear_response: this packing's own G'_0 from its stiffness matrix.
            if (summary.has_linear_response() && summary.linear_response().storage_modulus() != 0) {
              exact.push_back(summary.linear_response().storage_modulus());
              exact_ratio.push_back(summary.storage_modulus() / exact.back());
            }
            const auto linear = linear_modulus.find({o, p, m, outcome->sample});
            if (linear != linear_modulus.end() && linear->second != 0) {
              ratio.push_back(summary.storage_modulus() / linear->second);
            }
          }
          row.set_samples(static_cast<int>(storage.size()));
          row.set_failed_samples(failed);
          row.set_reversible_samples(reversible);
          row.set_irreversible_samples(irreversible);
          row.set_unknown_samples(unknown);
          const int finished = static_cast<int>(storage.size());
          row.set_reversible(finished > 0 && reversible == finished);
          if (finished > 0) {
            row.set_phase(reversible == finished     ? "reversible"
                          : irreversible == finished ? "irreversible"
                          : unknown == finished      ? "unknown"
                                                     : "mixed");
          }
          if (!storage.empty()) {
            *row.mutable_storage_modulus() = estimate(storage);
            *row.mutable_loss_modulus() = estimate(loss);
            *row.mutable_loop_area() = estimate(area);
          }
          if (reference >= 0 && !ratio.empty()) *row.mutable_storage_ratio() = estimate(ratio);
          if (!diffusion.empty()) *row.mutable_diffusion() = estimate(diffusion);
          if (!exact.empty()) {
            *row.mutable_linear_response_modulus() = estimate(exact);
            *row.mutable_linear_response_ratio() = estimate(exact_ratio);
          }
          std::stable_sort(builds.begin(), builds.end(),
                           [](const auto& a, const auto& b) { return a.first < b.first; });
          for (const auto& [sample, build] : builds) {
            const auto& seen = row.build_versions();
            if (std::find(seen.begin(), seen.end(), build) == seen.end()) {
              row.add_build_versions(build);
            }
          }
          rows.push_back(std::move(row));
        }
      }
    }
  }
  return rows;
}

}  // namespace granrheo::server
