#include "engine/sweep.h"

#include <cmath>
#include <set>

#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

SweepSpec Small() {
  SweepSpec sweep;
  sweep.robots = {EqualArm(3), EqualArm(4)};
  sweep.resolvers = {ResolverOptions{}};
  sweep.r.start = 0.5;
  sweep.r.stop = 2.5;
  sweep.r.step = 0.5;
  sweep.rho.values = {0.1};
  sweep.w0.values = {3.0};
  sweep.cycles = 20;
  sweep.transient = FixedTransient(2);
  return sweep;
}

TEST(SweepTest, ExpandsAxes) {
  AxisSpec a;
  a.start = 0.5;
  a.stop = 2.5;
  a.step = 0.5;
  EXPECT_EQ(*ExpandAxis(a, "r", 100), (std::vector<double>{0.5, 1.0, 1.5, 2.0, 2.5}));
  a.step.reset();
  a.count = 3;
  EXPECT_EQ(*ExpandAxis(a, "r", 100), (std::vector<double>{0.5, 1.5, 2.5}));
  AxisSpec bad;
  EXPECT_FALSE(ExpandAxis(bad, "r", 100).ok());  // empty
  bad.values = {1.0};
  bad.start = 0.0;
  EXPECT_FALSE(ExpandAxis(bad, "r", 100).ok());  // both forms
  AxisSpec nan;
  nan.values = {std::nan("")};
  EXPECT_FALSE(ExpandAxis(nan, "r", 100).ok());
  AxisSpec huge;
  huge.start = 0;
  huge.stop = 1;
  huge.step = 1e-9;
  EXPECT_FALSE(ExpandAxis(huge, "r", 1000).ok());
  AxisSpec down;
  down.start = 1;
  down.stop = 0;
  down.step = 0.1;
  EXPECT_FALSE(ExpandAxis(down, "r", 1000).ok());
}

TEST(SweepTest, ExpandsTheGridInOrderWithDistinctKeys) {
  absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(Small(), {});
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 10u);
  EXPECT_EQ((*points)[0].spec.arm.joints(), 3);
  EXPECT_EQ((*points)[5].spec.arm.joints(), 4);
  EXPECT_DOUBLE_EQ((*points)[1].r, 1.0);
  std::set<std::string> keys;
  for (const SweepPoint& p : *points) {
    EXPECT_EQ(p.key.size(), 64u);
    keys.insert(p.key);
  }
  EXPECT_EQ(keys.size(), 10u);
  // The same inputs give the same key; masses and names change nothing.
  SweepSpec renamed = Small();
  renamed.name = "other";
  renamed.robots[0].masses = {5, 5, 5};
  EXPECT_EQ((*ExpandSweep(renamed, {}))[0].key, (*points)[0].key);
}

TEST(SweepTest, KeyChangesWithEveryInput) {
  PointSpec base;
  const std::string key = PointKey(base);
  std::vector<PointSpec> variants(10, base);
  variants[0].r = std::nextafter(base.r, 2.0);  // one ulp
  variants[1].rho = 0.2;
  variants[2].cycles = 499;
  variants[3].transient = FixedTransient(9);
  variants[4].resolver.kind = ResolverKind::kOlp;
  variants[5].analyses.box.j_max = 9;
  variants[6].experiment.excitation.kind = ExcitationKind::kDoublet;
  variants[7].q0 = {0.1, 0.2, 0.3};
  variants[8].arm.links[0] = 1.1;
  variants[9].analyses.spectrum_options.decimation = 2;
  std::set<std::string> keys{key};
  for (const PointSpec& v : variants) keys.insert(PointKey(v));
  EXPECT_EQ(keys.size(), 11u);
  // A DLS lambda matters only for DLS.
  PointSpec clp = base;
  clp.resolver.dls_lambda = 0.5;
  EXPECT_EQ(PointKey(clp), key);
}

TEST(SweepTest, RefusesWholeWithEveryReason) {
  SweepSpec sweep = Small();
  sweep.r.stop = 3.5;  // r = 3.0 and 3.5 unreachable for both robots
  absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(sweep, {});
  ASSERT_FALSE(points.ok());
  const std::string message(points.status().message());
  EXPECT_NE(message.find("4 of 14 points are invalid"), std::string::npos) << message;
  EXPECT_NE(message.find("r=3.5"), std::string::npos);
  EXPECT_NE(message.find("4R"), std::string::npos);

  SweepSpec many = Small();
  many.robots.clear();
  many.rho.values = {-1};
  many.w0.values.clear();
  points = ExpandSweep(many, {});
  ASSERT_FALSE(points.ok());
  const std::string m(points.status().message());
  EXPECT_NE(m.find("robots"), std::string::npos) << m;
  EXPECT_NE(m.find("w0"), std::string::npos) << m;
}

TEST(SweepTest, RefusesSweepsOverTheLimit) {
  SweepSpec sweep = Small();
  SweepLimits limits;
  limits.max_points = 9;
  absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(sweep, limits);
  ASSERT_FALSE(points.ok());
  EXPECT_NE(points.status().message().find("limit"), absl::string_view::npos);
}

}  // namespace
}  // namespace clpsweep::engine
