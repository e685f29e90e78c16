// The initial "arc posture" of docs/MODEL.md section 2.
#ifndef CLPSWEEP_ENGINE_POSTURE_H_
#define CLPSWEEP_ENGINE_POSTURE_H_

#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "engine/arm.h"

namespace clpsweep::engine {

// Joint angles (rad) that put the tip of `arm` on `target` (m) with joints
// 2..k all equal to one angle theta, the arm bent as a circular arc:
// theta is the first root from 0 of |sum_j l_j e^{i (j-1) theta}| = |target|
// (found by a scan, then bisection to the last bit), and
// q1 = atan2(target) - arg(sum_j l_j e^{i (j-1) theta}).
// Deterministic: the same inputs give the same bits.
// InvalidArgument when |target| lies outside (0, l_T] or no root exists.
// REQUIRES: ValidateArm(arm).ok().
absl::StatusOr<std::vector<double>> ArcPosture(const Arm& arm, const Eigen::Vector2d& target);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_POSTURE_H_
