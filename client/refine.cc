#include "client/refine.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace clpsweep::client {

absl::StatusOr<Bracket> BestSplit(std::vector<Sample> samples) {
  std::vector<std::pair<double, double>> points;
  for (const Sample& s : samples) {
    if (s.value && std::isfinite(*s.value) && std::isfinite(s.r)) points.push_back({s.r, *s.value});
  }
  std::sort(points.begin(), points.end());
  const int n = static_cast<int>(points.size());
  if (n < 4) {
    return absl::InvalidArgumentError(
        absl::StrCat("the boundary needs at least 4 computed points along r, got ", n));
  }
  std::vector<double> prefix(n + 1, 0.0);
  for (int i = 0; i < n; ++i) prefix[i + 1] = prefix[i] + points[i].second;
  Bracket best;
  double best_score = -1;
  for (int split = 1; split < n; ++split) {  // left = [0, split)
    if (points[split].first == points[split - 1].first) continue;
    const double left = prefix[split] / split;
    const double right = (prefix[n] - prefix[split]) / (n - split);
    const double score =
        std::abs(left - right) * std::sqrt(static_cast<double>(split) * (n - split) / n);
    if (score > best_score) {
      best_score = score;
      best.lo = points[split - 1].first;
      best.hi = points[split].first;
      best.left_mean = left;
      best.right_mean = right;
    }
  }
  best.r_s = 0.5 * (best.lo + best.hi);
  best.samples = n;
  // Welch-free pooled t: sum of squares about each regime's own mean.
  double ss = 0;
  int left_n = 0;
  for (const auto& [r, v] : points) {
    const bool left = r <= best.lo;
    left_n += left;
    const double mean = left ? best.left_mean : best.right_mean;
    ss += (v - mean) * (v - mean);
  }
  const double pooled_sd = n > 2 ? std::sqrt(ss / (n - 2)) : 0;
  const double weight = std::sqrt(static_cast<double>(left_n) * (n - left_n) / n);
  const double difference = std::abs(best.left_mean - best.right_mean);
  best.significance =
      pooled_sd > 0 ? difference * weight / pooled_sd : (difference > 0 ? INFINITY : 0);
  return best;
}

absl::StatusOr<Bracket> LocateBoundary(std::vector<Sample> samples) {
  absl::StatusOr<Bracket> bracket = BestSplit(std::move(samples));
  if (!bracket.ok()) return bracket.status();
  const double larger = std::max(std::abs(bracket->left_mean), std::abs(bracket->right_mean));
  const double change =
      larger > 0 ? std::abs(bracket->left_mean - bracket->right_mean) / larger : 0.0;
  if (bracket->significance < kMinSignificance || !(change >= kMinRelativeChange)) {
    return absl::NotFoundError(absl::StrCat(
        "no boundary between two regimes: the best split, at r = ", bracket->r_s,
        " m, separates means ", bracket->left_mean, " and ", bracket->right_mean,
        " (relative change ", change, ", significance ", bracket->significance,
        "; a boundary needs >= ", kMinRelativeChange, " and >= ", kMinSignificance, ")"));
  }
  return bracket;
}

absl::StatusOr<Bracket> RefineBoundary(std::vector<Sample> samples, double tolerance,
                                       int max_rounds, const EvaluateAt& evaluate) {
  if (!(tolerance > 0) || !std::isfinite(tolerance)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the tolerance must be a finite length > 0 m, got ", tolerance));
  }
  for (int round = 0;; ++round) {
    absl::StatusOr<Bracket> bracket = round == 0 ? LocateBoundary(samples) : BestSplit(samples);
    if (!bracket.ok()) return bracket.status();
    if (bracket->hi - bracket->lo <= tolerance) return bracket;
    if (round == max_rounds) {
      return absl::DeadlineExceededError(absl::StrCat("not located to within ", tolerance,
                                                      " m after ", max_rounds, " rounds: r_s in [",
                                                      bracket->lo, ", ", bracket->hi, "] m"));
    }
    absl::StatusOr<std::vector<Sample>> next = evaluate({bracket->r_s});
    if (!next.ok()) return next.status();
    if (next->size() <= samples.size()) {
      return absl::FailedPreconditionError(
          absl::StrCat("no new point at r = ", bracket->r_s, " m; cannot refine further"));
    }
    samples = *std::move(next);
  }
}

}  // namespace clpsweep::client
