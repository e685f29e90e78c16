#include "engine/lyapunov.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "absl/strings/str_cat.h"
#include "engine/benettin.h"

namespace clpsweep::engine {

absl::Status ValidateLyapunovOptions(const LyapunovOptions& o, int64_t steps) {
  if (o.reorthonormalize_every < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the steps between re-orthonormalisations must be >= 1, got ", o.reorthonormalize_every));
  }
  if (o.blocks < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("the Lyapunov blocks must be >= 2, got ", o.blocks));
  }
  if (o.convergence_points < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("the convergence points must be >= 1, got ", o.convergence_points));
  }
  if (steps < static_cast<int64_t>(o.reorthonormalize_every) * o.blocks) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the window of ", steps, " steps is too short for one re-orthonormalisation every ",
        o.reorthonormalize_every, " steps in each of ", o.blocks, " blocks"));
  }
  return absl::OkStatus();
}

double KaplanYorke(std::vector<double> exponents) {
  std::sort(exponents.begin(), exponents.end(), std::greater<double>());
  double sum = 0;
  for (size_t j = 0; j < exponents.size(); ++j) {
    if (sum + exponents[j] < 0) {
      // j exponents have a non-negative sum; the next one does not.
      return static_cast<double>(j) + sum / std::abs(exponents[j]);
    }
    sum += exponents[j];
  }
  return static_cast<double>(exponents.size());
}

namespace {

// A TangentSequence as BenettinLoop's map.
class SequenceMap {
 public:
  explicit SequenceMap(TangentSequence& map)
      : map_(map), k_(static_cast<size_t>(map.dimension())) {}
  int dimension() const { return map_.dimension(); }
  int64_t steps() const { return map_.steps(); }
  bool Prepare(int64_t n) { return map_.Prepare(n); }
  void ApplyColumns(const double* y, double* out) {
    map_.ApplyColumns(absl::MakeConstSpan(y, k_ * k_), absl::MakeSpan(out, k_ * k_));
  }

 private:
  TangentSequence& map_;
  const size_t k_;
};

}  // namespace

absl::StatusOr<LyapunovSpectrum> Benettin(TangentSequence& map, const LyapunovOptions& options) {
  SequenceMap adapter(map);
  return benettin_internal::BenettinLoop<kAnyJoints>(adapter, options);
}

}  // namespace clpsweep::engine
