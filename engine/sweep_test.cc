#include "engine/sweep.h"

#include <cmath>
#include <cstdlib>
#include <set>

#include "absl/strings/str_format.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

// The key of Small()'s first point (3R, CLP, r 0.5, rho 0.1, w0 3), and of
// the same with a DLS resolver, as the build before the optional axes
// computed them (main at c72854a, engine 5; a key holds the engine version,
// so each version has its own): a sweep without them keeps its keys, so its
// cached results.
constexpr char kSmallFirstKey[] =
    "867ff5e29f667840f53c7deead73f44b7aa78543aeb90706c40c0a543e0eb50d";
constexpr char kSmallDlsFirstKey[] =
    "b1f25c41965431dda34f7f6a2c91f398e716b47e2fb16348b8b019cec380d87c";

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

TEST(SweepTest, RangesAreTheDecimalGridTheyDenote) {
  // 0.1 + 4 * 0.05 in doubles is 0.30000000000000004; the grid the range
  // denotes has 0.3 there, the double a hand-written 0.3 reads as. Every
  // value must equal the double nearest its decimal, which strtod gives.
  AxisSpec a;
  a.start = 0.1;
  a.stop = 2.85;
  a.step = 0.05;
  const std::vector<double> values = *ExpandAxis(a, "r", 100);
  ASSERT_EQ(values.size(), 56u);
  ASSERT_NE(0.1 + 4 * 0.05, 0.3);  // what the sum in doubles gives, for contrast
  EXPECT_EQ(values[4], 0.3);
  for (size_t i = 0; i < values.size(); ++i) {
    const std::string decimal = absl::StrFormat("%d.%02d", (10 + 5 * i) / 100, (10 + 5 * i) % 100);
    EXPECT_EQ(values[i], std::strtod(decimal.c_str(), nullptr)) << decimal;
  }
  // Places of the step beyond the start's, and small steps in exponent form.
  AxisSpec fine;
  fine.start = 1;
  fine.stop = 1.0003;
  fine.step = 1e-4;
  EXPECT_EQ(*ExpandAxis(fine, "rho", 100), (std::vector<double>{1, 1.0001, 1.0002, 1.0003}));
  AxisSpec negative;
  negative.start = -0.3;
  negative.stop = 0.3;
  negative.step = 0.1;
  EXPECT_EQ(*ExpandAxis(negative, "r", 100),
            (std::vector<double>{-0.3, -0.2, -0.1, 0, 0.1, 0.2, 0.3}));
  // A start with more digits than a double's shortest form keeps: the sum.
  AxisSpec odd;
  odd.start = 1.0 / 3;
  odd.stop = 1;
  odd.step = 1.0 / 3;
  EXPECT_EQ(*ExpandAxis(odd, "r", 100), (std::vector<double>{1.0 / 3, 2.0 / 3, 1.0}));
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

// With unreachable = kSkip the same sweep expands whole: the points the
// arms cannot reach are kept in their places, each with the reason
// ValidatePointSpec gives for it, and every other point is as it would be.
TEST(SweepTest, SkipKeepsUnreachablePointsAsHolesWithTheirReasons) {
  SweepSpec sweep = Small();
  sweep.r.stop = 3.5;  // r = 3.0 and 3.5 unreachable for both robots (l_T < 3.1 m)
  sweep.unreachable = UnreachablePoints::kSkip;
  absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(sweep, {});
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 14u);
  int holes = 0;
  for (size_t i = 0; i < points->size(); ++i) {
    const SweepPoint& p = (*points)[i];
    EXPECT_EQ(p.index, static_cast<int64_t>(i));  // grid order, holes included
    EXPECT_EQ(p.key, PointKey(p.spec));
    const absl::Status full = ValidatePointSpec(p.spec);
    if (p.r >= 3.0) {
      ++holes;
      ASSERT_FALSE(full.ok());
      EXPECT_EQ(p.unreachable, full.message());
      EXPECT_NE(p.unreachable.find("unreachable: r + rho = "), std::string::npos) << p.unreachable;
    } else {
      EXPECT_TRUE(full.ok()) << full;
      EXPECT_EQ(p.unreachable, "");
    }
  }
  EXPECT_EQ(holes, 4);
  // The reachable points are those of the sweep that stops at 2.5, key for key.
  SweepSpec reachable = Small();
  const std::vector<SweepPoint> expected = *ExpandSweep(reachable, {});
  std::vector<std::string> keys, expected_keys;
  for (const SweepPoint& p : *points) {
    if (p.unreachable.empty()) keys.push_back(p.key);
  }
  for (const SweepPoint& p : expected) expected_keys.push_back(p.key);
  EXPECT_EQ(keys, expected_keys);

  // The inner radius too: a 2R arm of links 1 and 0.5 reaches nothing
  // closer than 0.5 m.
  SweepSpec inner = Small();
  inner.robots = {Arm{{1.0, 0.5}, {}}};
  inner.r = AxisSpec{};
  inner.r.values = {0.3, 1.0};
  inner.unreachable = UnreachablePoints::kSkip;
  points = ExpandSweep(inner, {});
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 2u);
  EXPECT_NE((*points)[0].unreachable.find("inside the inner radius 0.5 m"), std::string::npos)
      << (*points)[0].unreachable;
  EXPECT_EQ((*points)[1].unreachable, "");
}

// kSkip excuses only the reach: a point wrong for another reason refuses
// the sweep as before, unreachable or not, and so does a bad axis.
TEST(SweepTest, SkipStillRefusesPointsWrongForAnotherReason) {
  SweepSpec sweep = Small();
  sweep.unreachable = UnreachablePoints::kSkip;
  sweep.r.stop = 3.5;
  sweep.w0.values = {3.0, 3000.0};  // 2 pi / (3000 * 0.001) < 4 samples a cycle
  absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(sweep, {});
  ASSERT_FALSE(points.ok());
  const std::string message(points.status().message());
  // Every w0 = 3000 point, the 4 unreachable ones among them.
  EXPECT_NE(message.find("14 of 28 points are invalid"), std::string::npos) << message;
  EXPECT_NE(message.find("samples a cycle"), std::string::npos) << message;

  SweepSpec bad_rho = Small();
  bad_rho.unreachable = UnreachablePoints::kSkip;
  bad_rho.rho.values = {-0.1};
  points = ExpandSweep(bad_rho, {});
  ASSERT_FALSE(points.ok());
  EXPECT_NE(points.status().message().find("rho must be > 0 m"), std::string::npos)
      << points.status();
}

SweepSpec OneRobotAt(std::vector<double> r) {
  SweepSpec sweep = Small();
  sweep.robots = {EqualArm(3)};
  sweep.r = AxisSpec{};
  sweep.r.values = std::move(r);
  return sweep;
}

// -0.0 and 0.0 are the same distance: one point, one key, computed from +0.0.
TEST(SweepTest, MinusZeroIsTheSamePointAsZero) {
  absl::StatusOr<std::vector<SweepPoint>> minus = ExpandSweep(OneRobotAt({-0.0}), {});
  absl::StatusOr<std::vector<SweepPoint>> plus = ExpandSweep(OneRobotAt({0.0}), {});
  ASSERT_TRUE(minus.ok()) << minus.status();
  ASSERT_TRUE(plus.ok()) << plus.status();
  EXPECT_EQ((*minus)[0].key, (*plus)[0].key);
  EXPECT_FALSE(std::signbit((*minus)[0].r));
  EXPECT_FALSE(std::signbit((*minus)[0].spec.r));
  SweepSpec with_q0 = OneRobotAt({0.5});
  with_q0.q0 = {-0.0, 0.5, 0.5};
  SweepSpec with_plus_q0 = with_q0;
  with_plus_q0.q0[0] = 0.0;
  const std::vector<SweepPoint> a = *ExpandSweep(with_q0, {});
  EXPECT_EQ(a[0].key, (*ExpandSweep(with_plus_q0, {}))[0].key);
  EXPECT_FALSE(std::signbit(a[0].spec.q0[0]));
  EXPECT_EQ(PointKey(a[0].spec), a[0].key);
}

// A value repeated on an axis, or a robot or resolver given twice, would be
// the same point twice: refused, with the reason.
TEST(SweepTest, RefusesWhatWouldRepeatAPoint) {
  auto message = [](const SweepSpec& sweep) {
    absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(sweep, {});
    EXPECT_EQ(points.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(points.status().message());
  };
  EXPECT_NE(message(OneRobotAt({1.25, 1.0, 1.25})).find("r: 1.25 is given twice"),
            std::string::npos)
      << message(OneRobotAt({1.25, 1.0, 1.25}));
  EXPECT_NE(message(OneRobotAt({0.0, -0.0})).find("given twice"), std::string::npos);
  SweepSpec range = OneRobotAt({});
  range.r.start = range.r.stop = 1.0;
  range.r.count = 3;
  EXPECT_NE(message(range).find("given twice"), std::string::npos) << message(range);
  SweepSpec robots = Small();
  robots.robots = {EqualArm(3), EqualArm(4), EqualArm(3)};
  robots.robots[2].masses = {9, 9, 9};  // masses change no result
  EXPECT_NE(message(robots).find("robots[2]: the same arm as robots[0]"), std::string::npos)
      << message(robots);
  SweepSpec resolvers = Small();
  resolvers.resolvers = {ResolverOptions{}, ResolverOptions{}};
  EXPECT_NE(message(resolvers).find("resolvers[1]: the same resolver as resolvers[0]"),
            std::string::npos)
      << message(resolvers);
  // Two DLS resolvers of different damping are two resolvers.
  ResolverOptions dls{ResolverKind::kDls, 0.01, 0.1};
  ResolverOptions other_dls{ResolverKind::kDls, 0.02, 0.1};
  resolvers.resolvers = {dls, other_dls};
  EXPECT_TRUE(ExpandSweep(resolvers, {}).ok());
}

// ExtendSweep's points: the same grid at new r values, numbered on from
// first_index, with the same keys and the same refusals as a submission.
TEST(SweepTest, ExpandsNewRValuesAsASubmissionWould) {
  const SweepSpec sweep = Small();
  absl::StatusOr<std::vector<SweepPoint>> added = ExpandSweepAtR(sweep, {}, {1.25, 1.75}, 10, {});
  ASSERT_TRUE(added.ok()) << added.status();
  ASSERT_EQ(added->size(), 4u);  // 2 robots x 2 r
  SweepSpec submitted = sweep;
  submitted.r = AxisSpec{};
  submitted.r.values = {1.25, 1.75};
  const std::vector<SweepPoint> whole = *ExpandSweep(submitted, {});
  for (size_t i = 0; i < added->size(); ++i) {
    EXPECT_EQ((*added)[i].index, 10 + static_cast<int64_t>(i));
    EXPECT_EQ((*added)[i].key, whole[i].key);
    EXPECT_EQ((*added)[i].robot_index, whole[i].robot_index);
  }
  added = ExpandSweepAtR(sweep, {1}, {1.25}, 0, {});
  ASSERT_TRUE(added.ok()) << added.status();
  ASSERT_EQ(added->size(), 1u);
  EXPECT_EQ((*added)[0].spec.arm.joints(), 4);

  auto refused = [&](std::vector<int> robots, std::vector<double> r) {
    absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweepAtR(sweep, robots, r, 0, {});
    EXPECT_EQ(points.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(points.status().message());
  };
  EXPECT_NE(refused({}, {1.25, 1.25}).find("r: 1.25 is given twice"), std::string::npos);
  EXPECT_NE(refused({0, 0}, {1.25}).find("robot 0 is given twice"), std::string::npos);
  EXPECT_NE(refused({2}, {1.25}).find("robot 2"), std::string::npos);
  EXPECT_NE(refused({}, {}).find("r: no values"), std::string::npos);
  EXPECT_NE(refused({}, {2.95}).find("unreachable"), std::string::npos);
}

// A regime map's points: places off the grid along r and rho at once, each
// the point a submission with those values would have.
TEST(SweepTest, ExpandsPlacesAsASubmissionWould) {
  SweepSpec sweep = Small();
  sweep.w0.values = {2.0, 3.0};
  const std::vector<GridPlace> at = {{1.125, 0.2, std::nullopt}, {0.875, 0.3, 3.0}};
  absl::StatusOr<std::vector<SweepPoint>> added = ExpandSweepAt(sweep, {1}, at, 7, {});
  ASSERT_TRUE(added.ok()) << added.status();
  ASSERT_EQ(added->size(), 3u);  // the first place at both w0, the second at its own
  SweepSpec submitted = sweep;
  submitted.robots = {EqualArm(4)};
  submitted.r = AxisSpec{};
  submitted.r.values = {1.125};
  submitted.rho.values = {0.2};
  const std::vector<SweepPoint> first = *ExpandSweep(submitted, {});
  ASSERT_EQ(first.size(), 2u);
  EXPECT_EQ((*added)[0].key, first[0].key);
  EXPECT_EQ((*added)[1].key, first[1].key);
  submitted.r.values = {0.875};
  submitted.rho.values = {0.3};
  submitted.w0.values = {3.0};
  EXPECT_EQ((*added)[2].key, ExpandSweep(submitted, {})->at(0).key);
  EXPECT_EQ((*added)[2].robot_index, 1);
  for (size_t i = 0; i < added->size(); ++i) {
    EXPECT_EQ((*added)[i].index, 7 + static_cast<int64_t>(i));
  }

  auto refused = [&](std::vector<int> robots, std::vector<GridPlace> places) {
    absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweepAt(sweep, robots, places, 0, {});
    EXPECT_EQ(points.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(points.status().message());
  };
  EXPECT_NE(refused({}, {}).find("no place"), std::string::npos);
  EXPECT_NE(refused({}, {{1.0, 0.2, {}}, {1.0, 0.2, {}}}).find("the same place"),
            std::string::npos);
  EXPECT_NE(refused({}, {{1.0, {}, 3.0}, {1.0, 0.1, 3.0}}).find("of an earlier place"),
            std::string::npos);
  EXPECT_NE(refused({}, {{NAN, 0.2, {}}}).find("not finite"), std::string::npos);
  EXPECT_NE(refused({5}, {{1.0, 0.2, {}}}).find("robot 5"), std::string::npos);
  EXPECT_NE(refused({}, {{2.95, 0.2, {}}}).find("unreachable"), std::string::npos);
}

// The axes over a resolver's parameter and the arms' size (docs/MODEL.md
// section 7): a dls_lambda axis expands the DLS resolver only, link_scale
// every robot, in the order robot, link_scale, resolver, parameter, r, rho,
// w0; each point's spec has the axis' value, so its key does.
TEST(SweepTest, ExpandsTheOptionalAxes) {
  SweepSpec sweep = Small();
  sweep.robots = {EqualArm(3)};
  sweep.r = AxisSpec{};
  sweep.r.values = {1.0, 1.5};
  ResolverOptions dls;
  dls.kind = ResolverKind::kDls;
  sweep.resolvers = {ResolverOptions{}, dls};  // CLP, DLS
  sweep.dls_lambda.values = {0.01, 0.1, 0.5};
  sweep.link_scale.values = {1.0, 0.9};
  absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(sweep, {});
  ASSERT_TRUE(points.ok()) << points.status();
  // 1 robot x 2 scales x (CLP + 3 lambdas of DLS) x 2 r.
  ASSERT_EQ(points->size(), 2u * (1 + 3) * 2);
  std::set<std::string> keys;
  for (size_t i = 0; i < points->size(); ++i) {
    const SweepPoint& p = (*points)[i];
    EXPECT_EQ(p.index, static_cast<int64_t>(i));
    keys.insert(p.key);
    EXPECT_EQ(p.key, PointKey(p.spec));
    // The spec carries the point's values: links scaled, lambda set.
    for (double l : p.spec.arm.links) EXPECT_EQ(l, 1.0 * p.link_scale);
    if (p.resolver == 1) {
      ASSERT_TRUE(p.dls_lambda);
      EXPECT_EQ(p.spec.resolver.dls_lambda, *p.dls_lambda);
    } else {
      EXPECT_FALSE(p.dls_lambda);
    }
    EXPECT_FALSE(p.gp_gain);
  }
  EXPECT_EQ(keys.size(), points->size());
  // Grid order: link_scale, then resolver, then lambda, then r.
  const auto at = [&](size_t i) { return (*points)[i]; };
  EXPECT_EQ(at(0).link_scale, 1.0);
  EXPECT_EQ(at(0).resolver, 0);
  EXPECT_EQ(at(1).r, 1.5);
  EXPECT_EQ(at(2).resolver, 1);
  EXPECT_EQ(*at(2).dls_lambda, 0.01);
  EXPECT_EQ(*at(4).dls_lambda, 0.1);
  EXPECT_EQ(*at(6).dls_lambda, 0.5);
  EXPECT_EQ(at(8).link_scale, 0.9);
  EXPECT_EQ(at(8).spec.arm.links[0], 0.9);

  // A point of the axis is the point of a sweep without it that names the
  // same value: same key, so the cache holds across the two.
  SweepSpec plain = Small();
  plain.robots = {EqualArm(3)};
  plain.r = sweep.r;
  dls.dls_lambda = 0.1;
  plain.resolvers = {dls};
  EXPECT_EQ(ExpandSweep(plain, {})->at(0).key, at(4).key);
  plain.robots = {Arm{{0.9, 0.9, 0.9}, {}}};
  plain.resolvers = {ResolverOptions{}};
  EXPECT_EQ(ExpandSweep(plain, {})->at(0).key, at(8).key);

  // gp_gain expands the GP resolver alone.
  SweepSpec gp = Small();
  ResolverOptions gp_resolver;
  gp_resolver.kind = ResolverKind::kGp;
  gp.resolvers = {ResolverOptions{}, gp_resolver};
  gp.gp_gain.start = 0.05;
  gp.gp_gain.stop = 0.2;
  gp.gp_gain.step = 0.05;
  absl::StatusOr<std::vector<SweepPoint>> gp_points = ExpandSweep(gp, {});
  ASSERT_TRUE(gp_points.ok()) << gp_points.status();
  EXPECT_EQ(gp_points->size(), 2u * (1 + 4) * 5);
  EXPECT_EQ(*gp_points->at(5 + 3 * 5).gp_gain, 0.2);
  EXPECT_EQ(gp_points->at(5 + 3 * 5).spec.resolver.gp_gain, 0.2);
}

// Without the new axes a sweep expands as it did, keys included: the key of
// Small()'s first point, as the build before these axes computed it.
TEST(SweepTest, KeysWithoutTheOptionalAxesAreUnchanged) {
  absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(Small(), {});
  ASSERT_TRUE(points.ok()) << points.status();
  EXPECT_EQ((*points)[0].key, kSmallFirstKey);
  // An axis of the default value alone is the same point too.
  SweepSpec scaled = Small();
  scaled.link_scale.values = {1.0};
  EXPECT_EQ(ExpandSweep(scaled, {})->at(0).key, kSmallFirstKey);
  SweepSpec dls = Small();
  dls.resolvers[0].kind = ResolverKind::kDls;
  EXPECT_EQ(ExpandSweep(dls, {})->at(0).key, kSmallDlsFirstKey);
  // A dls_lambda axis of the resolver's default lambda alone: the same point.
  dls.dls_lambda.values = {ResolverOptions{}.dls_lambda};
  EXPECT_EQ(ExpandSweep(dls, {})->at(0).key, kSmallDlsFirstKey);
}

TEST(SweepTest, RefusesBadOptionalAxes) {
  auto refused = [](const SweepSpec& sweep) {
    absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(sweep, {});
    EXPECT_EQ(points.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(points.status().message());
  };
  SweepSpec sweep = Small();  // CLP only
  sweep.dls_lambda.values = {0.1};
  EXPECT_NE(refused(sweep).find("dls_lambda: an axis over a parameter of dls, but no resolver of "
                                "the sweep is dls"),
            std::string::npos);
  sweep = Small();
  sweep.gp_gain.values = {0.1};
  EXPECT_NE(refused(sweep).find("gp_gain: an axis over a parameter of gp"), std::string::npos);

  SweepSpec dls = Small();
  dls.resolvers[0].kind = ResolverKind::kDls;
  sweep = dls;
  sweep.dls_lambda.values = {0.1, 0.0};
  EXPECT_NE(refused(sweep).find("dls_lambda: a value must be finite and > 0, got 0"),
            std::string::npos);
  sweep.dls_lambda.values = {-0.5};
  EXPECT_NE(refused(sweep).find("got -0.5"), std::string::npos);
  sweep.dls_lambda.values = {INFINITY};
  EXPECT_NE(refused(sweep).find("dls_lambda: non-finite value"), std::string::npos);
  ResolverOptions second = dls.resolvers[0];
  second.dls_lambda = 0.2;
  sweep = dls;
  sweep.resolvers.push_back(second);
  sweep.dls_lambda.values = {0.1};
  EXPECT_NE(refused(sweep).find("the sweep has 2 dls resolvers"), std::string::npos);

  sweep = Small();
  ResolverOptions gp;
  gp.kind = ResolverKind::kGp;
  sweep.resolvers = {gp};
  sweep.gp_gain.values = {NAN};
  EXPECT_NE(refused(sweep).find("gp_gain: non-finite value"), std::string::npos);

  sweep = Small();
  sweep.link_scale.values = {1.0, -1.0};
  EXPECT_NE(refused(sweep).find("link_scale: a value must be finite and > 0, got -1"),
            std::string::npos);
  sweep.link_scale.values = {0.0};
  EXPECT_NE(refused(sweep).find("got 0"), std::string::npos);
  // Two robots that one scale makes alike would be the same points.
  sweep = Small();
  sweep.robots = {EqualArm(3), EqualArm(3, 6.0)};
  sweep.link_scale.values = {1.0, 2.0};
  EXPECT_NE(refused(sweep).find("robots[1] at link_scale 1: the same arm as robots[0] at "
                                "link_scale 2"),
            std::string::npos);
}

// A regime map's places on the optional axes: a place at a dls_lambda has
// the DLS resolver's point alone, the same as the submitted axis's.
TEST(SweepTest, ExpandsPlacesOnTheOptionalAxes) {
  SweepSpec sweep = Small();
  sweep.robots = {EqualArm(3)};
  ResolverOptions dls;
  dls.kind = ResolverKind::kDls;
  sweep.resolvers = {ResolverOptions{}, dls};
  sweep.dls_lambda.values = {0.01, 0.1};
  GridPlace place;
  place.r = 1.25;
  place.dls_lambda = 0.05;
  absl::StatusOr<std::vector<SweepPoint>> added = ExpandSweepAt(sweep, {}, {place}, 40, {});
  ASSERT_TRUE(added.ok()) << added.status();
  ASSERT_EQ(added->size(), 1u);
  EXPECT_EQ((*added)[0].resolver, 1);
  EXPECT_EQ(*(*added)[0].dls_lambda, 0.05);
  EXPECT_EQ((*added)[0].index, 40);
  SweepSpec submitted = sweep;
  submitted.r = AxisSpec{};
  submitted.r.values = {1.25};
  submitted.dls_lambda.values = {0.05};
  EXPECT_EQ((*added)[0].key, ExpandSweep(submitted, {})->at(1).key);
  // A place without a parameter has every resolver over the axis.
  GridPlace r_only;
  r_only.r = 1.25;
  EXPECT_EQ(ExpandSweepAt(sweep, {}, {r_only}, 0, {})->size(), 1u + 2u);
  GridPlace scaled = r_only;
  scaled.link_scale = 0.5;
  absl::StatusOr<std::vector<SweepPoint>> small = ExpandSweepAt(sweep, {}, {scaled}, 0, {});
  ASSERT_TRUE(small.ok()) << small.status();
  EXPECT_EQ(small->at(0).spec.arm.links[0], 0.5);
  EXPECT_EQ(small->at(0).link_scale, 0.5);

  auto refused = [&](const GridPlace& p) {
    absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweepAt(sweep, {}, {p}, 0, {});
    EXPECT_EQ(points.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(points.status().message());
  };
  GridPlace bad = place;
  bad.dls_lambda = -1;
  EXPECT_NE(refused(bad).find("at[0]: dls_lambda must be finite and > 0"), std::string::npos);
  bad = place;
  bad.link_scale = 0;
  EXPECT_NE(refused(bad).find("at[0]: link_scale must be finite and > 0"), std::string::npos);
  bad = r_only;
  bad.gp_gain = 0.1;
  EXPECT_NE(refused(bad).find("at[0]: sets a parameter of gp, but no resolver of the sweep is gp"),
            std::string::npos);
}

// A hostile spec is refused at the sweep's level, before its lists are
// copied into every point or compared pair by pair, with a bounded message.
TEST(SweepTest, RefusesHugeListsUpFrontWithABoundedMessage) {
  SweepSpec q0 = Small();
  q0.q0.assign(1 << 20, 0.1);
  absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(q0, {});
  EXPECT_EQ(points.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(points.status().message().find("q0: 1048576 angles"), absl::string_view::npos)
      << points.status().message().substr(0, 300);
  SweepSpec robots = Small();
  for (int i = 0; i < 50000; ++i) robots.robots.push_back(EqualArm(3, 3.0 + 1e-9 * (i % 2)));
  points = ExpandSweep(robots, {});
  EXPECT_EQ(points.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_LT(points.status().message().size(), 4000u);
  EXPECT_NE(points.status().message().find("more"), absl::string_view::npos);
}

TEST(SweepTest, RefusesSweepsOverTheLimit) {
  SweepSpec sweep = Small();
  SweepLimits limits;
  limits.max_points = 9;
  absl::StatusOr<std::vector<SweepPoint>> points = ExpandSweep(sweep, limits);
  ASSERT_FALSE(points.ok());
  EXPECT_NE(points.status().message().find("limit"), absl::string_view::npos);
}

// The same point: index, place, key and hole.
void ExpectSamePoint(const SweepPoint& a, const SweepPoint& b) {
  EXPECT_EQ(a.index, b.index);
  EXPECT_EQ(a.robot_index, b.robot_index);
  EXPECT_EQ(a.r, b.r);
  EXPECT_EQ(a.rho, b.rho);
  EXPECT_EQ(a.w0, b.w0);
  EXPECT_EQ(a.key, b.key) << "point " << a.index;
  EXPECT_EQ(a.unreachable, b.unreachable);
}

// In chunks, a sweep gives the same points (indexes, places, keys, holes)
// in the same order as whole, whatever the chunk's size; an invalid one
// the same error, with no chunk handed over after its first invalid point.
TEST(SweepTest, ExpandsInChunksTheSamePointsAsWhole) {
  SweepSpec sweep = Small();
  sweep.r.stop = 3.5;  // holes at r = 3.0 and 3.5
  sweep.unreachable = UnreachablePoints::kSkip;
  absl::StatusOr<std::vector<SweepPoint>> whole = ExpandSweep(sweep, {});
  ASSERT_TRUE(whole.ok()) << whole.status();
  ASSERT_EQ(whole->size(), 14u);
  EXPECT_EQ((*whole)[0].key, kSmallFirstKey);
  for (size_t chunk : {size_t{1}, size_t{3}, size_t{14}, size_t{100}}) {
    std::vector<SweepPoint> got;
    int chunks = 0;
    const absl::Status s = ExpandSweepInChunks(sweep, {}, chunk, [&](std::vector<SweepPoint>& c) {
      EXPECT_LE(c.size(), chunk);
      ++chunks;
      for (SweepPoint& p : c) got.push_back(std::move(p));
      return absl::OkStatus();
    });
    ASSERT_TRUE(s.ok()) << s;
    EXPECT_EQ(chunks, static_cast<int>((14 + chunk - 1) / chunk));
    ASSERT_EQ(got.size(), whole->size());
    for (size_t i = 0; i < got.size(); ++i) ExpectSamePoint((*whole)[i], got[i]);
  }
  // An error from the sink stops it.
  int calls = 0;
  EXPECT_EQ(ExpandSweepInChunks(sweep, {}, 2,
                                [&](std::vector<SweepPoint>&) {
                                  ++calls;
                                  return absl::UnavailableError("full");
                                })
                .code(),
            absl::StatusCode::kUnavailable);
  EXPECT_EQ(calls, 1);

  sweep.unreachable = UnreachablePoints::kRefuse;
  const absl::Status refused = ExpandSweep(sweep, {}).status();
  int64_t handed = 0;
  const absl::Status chunked = ExpandSweepInChunks(sweep, {}, 2, [&](std::vector<SweepPoint>& c) {
    handed += static_cast<int64_t>(c.size());
    return absl::OkStatus();
  });
  EXPECT_EQ(chunked, refused);
  EXPECT_LT(handed, 14);  // what came before the first unreachable point, at most
}

// A sweep too large for one transaction is checked whole without keys,
// then made a range at a time: the count is ExpandSweep's, the error an
// invalid sweep's from ExpandSweep, and each range the slice of the whole
// expansion with the same indexes and keys.
TEST(SweepTest, ChecksWithoutKeysAndExpandsRangesOfTheWhole) {
  SweepSpec sweep = Small();
  sweep.r.stop = 3.5;  // holes at r = 3.0 and 3.5
  sweep.unreachable = UnreachablePoints::kSkip;
  absl::StatusOr<std::vector<SweepPoint>> whole = ExpandSweep(sweep, {});
  ASSERT_TRUE(whole.ok()) << whole.status();
  ASSERT_EQ(whole->size(), 14u);
  absl::StatusOr<int64_t> count = CheckSweepPoints(sweep, {});
  ASSERT_TRUE(count.ok()) << count.status();
  EXPECT_EQ(*count, 14);

  for (const auto& [begin, end] : std::vector<std::pair<int64_t, int64_t>>{
           {0, 14}, {0, 5}, {5, 6}, {6, 14}, {9, 1000}, {13, 14}, {14, 20}, {3, 3}}) {
    std::vector<SweepPoint> got;
    const absl::Status s = ExpandSweepRange(sweep, {}, begin, end, 4, [&](std::vector<SweepPoint>& c) {
      EXPECT_LE(c.size(), 4u);
      for (SweepPoint& p : c) got.push_back(std::move(p));
      return absl::OkStatus();
    });
    ASSERT_TRUE(s.ok()) << s;
    const int64_t want = std::max<int64_t>(0, std::min<int64_t>(end, 14) - begin);
    ASSERT_EQ(static_cast<int64_t>(got.size()), want) << begin << " to " << end;
    for (size_t i = 0; i < got.size(); ++i) ExpectSamePoint((*whole)[begin + i], got[i]);
  }

  sweep.unreachable = UnreachablePoints::kRefuse;
  EXPECT_EQ(CheckSweepPoints(sweep, {}).status(), ExpandSweep(sweep, {}).status());
  EXPECT_EQ(CheckSweepPoints(sweep, {.max_points = 10}).status(),
            ExpandSweep(sweep, {.max_points = 10}).status());
  sweep.rho.values.clear();
  EXPECT_EQ(CheckSweepPoints(sweep, {}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(CheckSweepPoints(sweep, {}).status(), ExpandSweep(sweep, {}).status());
}

}  // namespace
}  // namespace clpsweep::engine
