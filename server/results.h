// The results table of a sweep: one row per (omega, phi, mu, gamma0) grid point, aggregating its
// finished samples (SERVICE.md "What flows"). Plain arithmetic, no storage or network, so it
// is tested on hand-made inputs.
#pragma once

#include <optional>
#include <vector>

#include "granrheo.pb.h"

namespace granrheo::server {

// The amplitude whose G' is the linear-response modulus G'_0 (SPEC.md: the paper takes G'
// at gamma0 = 1e-4).
inline constexpr double kLinearResponseGamma0 = 1e-4;

// One job as the sweep sees it: grid point, sample, state, and its summary once done.
struct SampleOutcome {
  double mu = 0;
  double gamma0 = 0;
  int sample = 0;
  v1::JobState state = v1::QUEUED;
  std::optional<v1::JobSummary> summary;  // set when state is DONE
  // The job's protocol.omega and protocol.phi (not compared on an axis the sweep does not
  // list: it has one value).
  double omega = 0;
  double phi = 0;
};

// Mean and standard error of the mean (sample standard deviation / sqrt(n); 0 for n = 1).
// REQUIRES: values not empty.
v1::Estimate estimate(const std::vector<double>& values);

// Rows in the order of the spec's omega list, its phi list, its mu list, then its gamma0 list.
// G'/G'_0 is computed per sample against the gamma0 = 1e-4 job of the same omega, phi, mu and
// sample (both done), then averaged; it is set
// only when the spec has that amplitude. D is averaged over the samples that have one. The
// row's build_versions are its finished samples' distinct build versions in sample order
// (empty ones, from before builds were reported, left out).
std::vector<v1::ResultRow> aggregate_results(const v1::SweepSpec& spec,
                                             const std::vector<SampleOutcome>& outcomes);

}  // namespace granrheo::server
