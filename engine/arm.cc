#include "engine/arm.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace clpsweep::engine {

Arm EqualArm(int joints, double total_length, double total_mass) {
  Arm arm;
  arm.links.assign(joints, total_length / joints);
  arm.masses.assign(joints, total_mass / joints);
  return arm;
}

absl::Status ValidateArm(const Arm& arm) {
  const int k = arm.joints();
  if (k < 2 || k > kMaxJoints) {
    return absl::InvalidArgumentError(
        absl::StrCat("the arm needs 2 to ", kMaxJoints, " joints, got ", k));
  }
  for (int j = 0; j < k; ++j) {
    if (!std::isfinite(arm.links[j]) || arm.links[j] <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("link ", j + 1, " must be a finite length > 0 m, got ", arm.links[j]));
    }
    if (arm.links[j] > kMaxLinkLength) {
      return absl::InvalidArgumentError(absl::StrCat(
          "link ", j + 1, " is ", arm.links[j], " m; a link is at most ", kMaxLinkLength, " m"));
    }
  }
  if (!arm.masses.empty()) {
    if (static_cast<int>(arm.masses.size()) != k) {
      return absl::InvalidArgumentError(
          absl::StrCat("the arm has ", k, " links but ", arm.masses.size(), " masses"));
    }
    for (int j = 0; j < k; ++j) {
      if (!std::isfinite(arm.masses[j]) || arm.masses[j] < 0) {
        return absl::InvalidArgumentError(
            absl::StrCat("mass ", j + 1, " must be finite and >= 0 kg, got ", arm.masses[j]));
      }
    }
  }
  return absl::OkStatus();
}

double TotalLength(const Arm& arm) {
  double total = 0;
  for (double l : arm.links) total += l;
  return total;
}

double InnerRadius(const Arm& arm) {
  const double l_max = *std::max_element(arm.links.begin(), arm.links.end());
  return std::max(0.0, l_max - (TotalLength(arm) - l_max));
}

absl::Status CheckCircle(double r, double rho) {
  if (!std::isfinite(r) || !std::isfinite(rho)) {
    return absl::InvalidArgumentError(
        absl::StrCat("r and rho must be finite, got r = ", r, ", rho = ", rho));
  }
  if (r < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("r is a radial distance and must be >= 0 m, got ", r));
  }
  if (rho <= 0) {
    return absl::InvalidArgumentError(absl::StrCat("rho must be > 0 m, got ", rho));
  }
  return absl::OkStatus();
}

absl::Status CheckReachable(const Arm& arm, double r, double rho) {
  if (absl::Status s = CheckCircle(r, rho); !s.ok()) return s;
  const double outer = TotalLength(arm) * (1 - 1e-6);
  // Only an arm that skipped ValidateArm can get here with an overflowed sum.
  if (!std::isfinite(outer)) {
    return absl::InvalidArgumentError("unreachable: the arm's total length is not finite");
  }
  if (r + rho > outer) {
    return absl::InvalidArgumentError(absl::StrCat(
        "unreachable: r + rho = ", r + rho, " m exceeds the workspace radius ", outer, " m"));
  }
  const double inner = InnerRadius(arm);
  if (std::abs(r - rho) < inner) {
    return absl::InvalidArgumentError(absl::StrCat("unreachable: |r - rho| = ", std::abs(r - rho),
                                                   " m is inside the inner radius ", inner, " m"));
  }
  return absl::OkStatus();
}

}  // namespace clpsweep::engine
