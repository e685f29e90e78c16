// The r_s finder: locating the boundary between the two regimes of a metric
// along r by adding points where it changes most.
#ifndef CLPSWEEP_CLIENT_REFINE_H_
#define CLPSWEEP_CLIENT_REFINE_H_

#include <functional>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"

namespace clpsweep::client {

struct Sample {
  double r = 0;                 // m
  std::optional<double> value;  // empty: a hole (not computed, or not OK)
};

// The boundary's bracket: two neighbouring sampled r with the change
// between them; r_s is the bracket's midpoint.
struct Bracket {
  double lo = 0, hi = 0;
  double r_s = 0;
  double left_mean = 0, right_mean = 0;  // the two regimes' means
  int samples = 0;                       // with values
  // The split's two-sample t statistic: the difference of the means over
  // its standard error. Below kMinSignificance the "boundary" is noise, or
  // a smooth trend with no second regime.
  double significance = 0;
};

inline constexpr double kMinSignificance = 4.0;
// And a split whose means differ by less than this fraction of the larger
// is no change of regime however steady the metric (the 2R arm's dim_C
// varies by 1e-4 along r, which would otherwise look significant).
inline constexpr double kMinRelativeChange = 0.01;

// The split of the sampled r axis that best separates two regimes: over
// every gap between neighbouring samples (holes skipped), the one that
// maximises |mean(left) - mean(right)| sqrt(n_left n_right / n), the
// two-sample statistic, so that a single noisy sample does not win the way
// it would with the largest step alone. INVALID_ARGUMENT with fewer than 4
// samples with values.
absl::StatusOr<Bracket> BestSplit(std::vector<Sample> samples);

// The boundary the samples show as they are: BestSplit's bracket, or
// NOT_FOUND when its significance is below kMinSignificance or its relative
// change below kMinRelativeChange (there are not two regimes), or
// INVALID_ARGUMENT with fewer than 4 samples with values.
absl::StatusOr<Bracket> LocateBoundary(std::vector<Sample> samples);

// Evaluates the metric at new r values and returns every sample known after
// adding them (old ones too).
using EvaluateAt = std::function<absl::StatusOr<std::vector<Sample>>(const std::vector<double>&)>;

// Bisects the best split's bracket, adding its midpoint each round (the
// boundary may move to another gap as samples arrive; the split is chosen
// afresh each time), until the bracket is no wider than `tolerance` or
// `max_rounds` have run (then DEADLINE_EXCEEDED carrying the last bracket in
// the message). NOT_FOUND, before any point is added, when the best split's
// significance is below kMinSignificance or its relative change below
// kMinRelativeChange: there are not two regimes.
absl::StatusOr<Bracket> RefineBoundary(std::vector<Sample> samples, double tolerance,
                                       int max_rounds, const EvaluateAt& evaluate);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_REFINE_H_
