// The planar kR arm (docs/MODEL.md section 1) and the reachability of a reference
// circle in its workspace.
#ifndef CLPSWEEP_ENGINE_ARM_H_
#define CLPSWEEP_ENGINE_ARM_H_

#include <vector>

#include "absl/status/status.h"

namespace clpsweep::engine {

// Hyper-redundant arms up to this many joints are supported.
inline constexpr int kMaxJoints = 64;
// The longest link accepted, m: past it an arm is not a robot arm, and the
// sum of kMaxJoints such links stays far from overflowing a double.
inline constexpr double kMaxLinkLength = 1000.0;

// A planar arm of k revolute joints. Link j joins joint j to joint j+1 (the
// last one ends at the tip). Masses are recorded with the robot but no
// kinematic quantity uses them.
struct Arm {
  std::vector<double> links;   // l_j, m; size k
  std::vector<double> masses;  // m_j, kg; size k (may be empty)

  int joints() const { return static_cast<int>(links.size()); }
};

// k equal links of total length `total_length` and equal masses of total
// `total_mass`: the paper's robots (l_T = 3 m, m_T = 3 kg).
// REQUIRES: joints >= 1.
Arm EqualArm(int joints, double total_length = 3.0, double total_mass = 3.0);

// OK when 2 <= k <= kMaxJoints, every link is finite, > 0 and at most
// kMaxLinkLength (checked link by link, before anything is summed) and the masses
// are empty or one finite, non-negative value per link; InvalidArgument
// naming the first offence otherwise.
absl::Status ValidateArm(const Arm& arm);

// l_T = sum of the links, m.
double TotalLength(const Arm& arm);

// r_in = max(0, l_max - (l_T - l_max)): no point closer to the base than this
// can be reached, m.
double InnerRadius(const Arm& arm);

// OK when r and rho name a circle at all: both finite, r >= 0 and rho > 0 (m);
// InvalidArgument naming the violated bound otherwise.
absl::Status CheckCircle(double r, double rho);

// OK when the circle of radius rho centred at (r, 0) lies in the workspace:
// r >= 0, rho > 0, |r - rho| >= r_in and r + rho <= l_T (1 - 1e-6); InvalidArgument
// with the violated bound otherwise (also for non-finite r or rho).
// REQUIRES: ValidateArm(arm).ok().
absl::Status CheckReachable(const Arm& arm, double r, double rho);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_ARM_H_
