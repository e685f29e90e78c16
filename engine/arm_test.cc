#include "engine/arm.h"

#include <cmath>
#include <limits>
#include <string>

#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

TEST(ArmTest, EqualArmSplitsLengthAndMass) {
  const Arm arm = EqualArm(4);
  ASSERT_EQ(arm.joints(), 4);
  for (int j = 0; j < 4; ++j) {
    EXPECT_DOUBLE_EQ(arm.links[j], 0.75);
    EXPECT_DOUBLE_EQ(arm.masses[j], 0.75);
  }
  EXPECT_DOUBLE_EQ(TotalLength(arm), 3.0);
  EXPECT_TRUE(ValidateArm(arm).ok());
}

TEST(ArmTest, RejectsBadArms) {
  EXPECT_FALSE(ValidateArm(EqualArm(1)).ok());
  EXPECT_FALSE(ValidateArm(EqualArm(kMaxJoints + 1)).ok());
  EXPECT_TRUE(ValidateArm(EqualArm(kMaxJoints)).ok());
  Arm arm = EqualArm(3);
  arm.links[1] = 0;
  EXPECT_EQ(ValidateArm(arm).code(), absl::StatusCode::kInvalidArgument);
  arm.links[1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(ValidateArm(arm).ok());
  arm = EqualArm(3);
  arm.masses.pop_back();
  EXPECT_FALSE(ValidateArm(arm).ok());
}

// Links whose sum overflows a double (to infinity) would make every circle
// look reachable; a link past the cap is refused before anything is summed.
TEST(ArmTest, RefusesLinksPastTheCapBeforeSummingThem) {
  Arm arm;
  arm.links = {1e308, 1e308, 1e308};
  const absl::Status s = ValidateArm(arm);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("at most"), std::string::npos) << s;
  arm.links = {kMaxLinkLength, kMaxLinkLength};
  EXPECT_TRUE(ValidateArm(arm).ok());
  arm.links[1] = std::nextafter(kMaxLinkLength, 2 * kMaxLinkLength);
  EXPECT_FALSE(ValidateArm(arm).ok());
  // Even unvalidated, a workspace that overflows reaches nothing.
  arm.links = {1e308, 1e308, 1e308};
  EXPECT_FALSE(CheckReachable(arm, 1.0, 0.1).ok());
}

TEST(ArmTest, InnerRadius) {
  EXPECT_DOUBLE_EQ(InnerRadius(EqualArm(2)), 0.0);
  Arm arm;
  arm.links = {2.0, 0.5, 0.25};
  EXPECT_DOUBLE_EQ(InnerRadius(arm), 1.25);
}

TEST(ArmTest, Reachability) {
  const Arm arm = EqualArm(3);
  EXPECT_TRUE(CheckReachable(arm, 1.0, 0.1).ok());
  EXPECT_TRUE(CheckReachable(arm, 2.89, 0.1).ok());
  EXPECT_FALSE(CheckReachable(arm, 2.95, 0.1).ok());  // beyond l_T
  EXPECT_FALSE(CheckReachable(arm, 2.9, 0.1).ok());   // on l_T exactly: outside the margin
  EXPECT_FALSE(CheckReachable(arm, 1.0, 0.0).ok());
  EXPECT_FALSE(CheckReachable(arm, 1.0, -0.1).ok());
  EXPECT_FALSE(CheckReachable(arm, -1.0, 0.1).ok());
  EXPECT_FALSE(CheckReachable(arm, std::nan(""), 0.1).ok());
  Arm unequal;
  unequal.links = {2.0, 0.5, 0.25};  // r_in = 1.25
  EXPECT_FALSE(CheckReachable(unequal, 1.0, 0.1).ok());
  EXPECT_TRUE(CheckReachable(unequal, 2.0, 0.1).ok());
}

}  // namespace
}  // namespace clpsweep::engine
