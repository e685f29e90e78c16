#include "engine/posture.h"

#include <cmath>

#include "engine/kinematics.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

Eigen::Vector2d Tip(const Arm& arm, const std::vector<double>& q) {
  JointVector<Eigen::Dynamic> l = Eigen::Map<const Eigen::VectorXd>(arm.links.data(), arm.joints());
  JointVector<Eigen::Dynamic> qq = Eigen::Map<const Eigen::VectorXd>(q.data(), q.size());
  ArmState<Eigen::Dynamic> s;
  EvaluateArm<Eigen::Dynamic>(l, qq, &s);
  return s.tip;
}

TEST(PostureTest, ReachesTheStartOfTheCircle) {
  for (int k : {2, 3, 4, 5, 8, 16, 32, 64}) {
    const Arm arm = EqualArm(k);
    for (double distance : {0.05, 0.5, 1.1, 2.0, 2.6, 2.999}) {
      const Eigen::Vector2d target(distance, 0);
      absl::StatusOr<std::vector<double>> q = ArcPosture(arm, target);
      ASSERT_TRUE(q.ok()) << q.status();
      EXPECT_LT((Tip(arm, *q) - target).norm(), 1e-12) << "k=" << k << " d=" << distance;
      for (int j = 2; j < k; ++j) EXPECT_EQ((*q)[j], (*q)[1]);
      // Equal links: q1 = -(k - 1) theta / 2 for a target on the x axis.
      EXPECT_NEAR((*q)[0], -(k - 1) * (*q)[1] / 2, 1e-12);
      EXPECT_GT((*q)[1], 0);
      EXPECT_LE((*q)[1], 2 * M_PI / k + 1e-15);
    }
  }
}

TEST(PostureTest, EqualLinksSolveTheClosedForm) {
  const int k = 3;
  const double l = 1.0, distance = 1.1;
  absl::StatusOr<std::vector<double>> q = ArcPosture(EqualArm(k), {distance, 0});
  ASSERT_TRUE(q.ok());
  const double theta = (*q)[1];
  EXPECT_NEAR(l * std::sin(k * theta / 2) / std::sin(theta / 2), distance, 1e-13);
}

TEST(PostureTest, UnequalLinksAndTargetsOffTheAxis) {
  Arm arm;
  arm.links = {1.2, 0.9, 0.6, 0.3};
  for (double angle : {-2.0, 0.3, 1.5, 3.0}) {
    const Eigen::Vector2d target = 1.4 * Eigen::Vector2d(std::cos(angle), std::sin(angle));
    absl::StatusOr<std::vector<double>> q = ArcPosture(arm, target);
    ASSERT_TRUE(q.ok());
    EXPECT_LT((Tip(arm, *q) - target).norm(), 1e-12);
  }
}

TEST(PostureTest, IsDeterministic) {
  const Arm arm = EqualArm(7);
  const auto a = ArcPosture(arm, {1.234, 0.5});
  const auto b = ArcPosture(arm, {1.234, 0.5});
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(*a, *b);
}

TEST(PostureTest, RefusesUnreachableTargets) {
  EXPECT_FALSE(ArcPosture(EqualArm(3), {3.5, 0}).ok());
  EXPECT_FALSE(ArcPosture(EqualArm(3), {0, 0}).ok());
  EXPECT_FALSE(ArcPosture(EqualArm(3), {std::nan(""), 0}).ok());
}

}  // namespace
}  // namespace clpsweep::engine
