#include "engine/posture.h"

#include <cmath>
#include <complex>
#include <numbers>

#include "absl/strings/str_cat.h"

namespace clpsweep::engine {
namespace {

// sum_j l_j e^{i (j-1) theta}: the tip, in the frame of link 1, of an arc
// posture with relative angle theta at joints 2..k.
std::complex<double> ArcTip(const std::vector<double>& links, double theta) {
  std::complex<double> sum = 0;
  for (size_t j = 0; j < links.size(); ++j) {
    const double angle = static_cast<double>(j) * theta;
    sum += links[j] * std::complex<double>(std::cos(angle), std::sin(angle));
  }
  return sum;
}

}  // namespace

absl::StatusOr<std::vector<double>> ArcPosture(const Arm& arm, const Eigen::Vector2d& target) {
  const double distance = target.norm();
  const double total = TotalLength(arm);
  if (!(distance > 0) || !(distance <= total)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the arc posture needs a target at a distance in (0, ", total,
                     "] m from the base, got ", distance, " m"));
  }
  // g(theta) = |ArcTip(theta)| - distance is >= 0 at theta = 0. The first
  // sign change is bracketed by a scan over (0, pi], since for unequal links g
  // need not be monotonic; for equal links it is decreasing on (0, 2 pi / k]
  // and the scan only finds the bracket.
  auto g = [&](double theta) { return std::abs(ArcTip(arm.links, theta)) - distance; };
  constexpr int kScanSteps = 4096;
  double lo = 0, hi = -1;
  for (int s = 1; s <= kScanSteps; ++s) {
    const double theta = std::numbers::pi * s / kScanSteps;
    if (g(theta) <= 0) {
      hi = theta;
      break;
    }
    lo = theta;
  }
  if (hi < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("no arc posture reaches a distance of ", distance, " m"));
  }
  if (g(0) <= 0) hi = lo = 0;  // the arm stretched straight (distance == l_T)
  // Bisection until the bracket cannot shrink: a fixed, input-determined
  // sequence of operations, so the root is reproducible bit for bit.
  while (true) {
    const double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    (g(mid) > 0 ? lo : hi) = mid;
  }
  const double theta = std::abs(g(lo)) <= std::abs(g(hi)) ? lo : hi;
  const std::complex<double> tip = ArcTip(arm.links, theta);
  std::vector<double> q(arm.links.size(), theta);
  q[0] = std::atan2(target.y(), target.x()) - std::arg(tip);
  return q;
}

}  // namespace clpsweep::engine
