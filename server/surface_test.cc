#include "server/surface.h"

#include <cmath>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "engine/fit.h"
#include "engine/point.h"
#include "engine/simulate.h"
#include "gtest/gtest.h"

namespace clpsweep::server {
namespace {

namespace v1 = ::clpsweep::v1;

// The synthetic metrics of a point, chosen so every cell tells which point
// and joint it came from.
double DimC(int joints, double r, double rho, int joint) {
  return joints + r / 10 + rho + joint / 1000.0;
}
double DimL(int joints, double r, double rho) { return 1 + joints / 10.0 + r / 100 + rho; }
double Dc(double r, double rho, int joint) { return r * rho * joint; }
double Magnitude(double r, int k, int joint) { return r * (k + 1) + joint / 10.0; }

const std::vector<double> kRatio = {0, 0.5, 1, 1.5};

engine::PointResult OkResult(int joints, double r, double rho) {
  engine::PointResult result;
  result.status = engine::PointStatus::kOk;
  result.tracking_error_max = 1e-6 * r;
  result.mu_min = r;
  result.mu_mean = 2 * r;
  result.mu_max = 3 * r;
  result.drift_norm = rho;
  result.lambda1 = 0.5 * r;
  result.lambda2 = 2 * r;
  result.dim_l = DimL(joints, r, rho);
  for (int j = 1; j <= joints; ++j) {
    engine::JointMetrics& m = result.joints.emplace_back();
    m.drift = 0.01 * j + r;
    m.dc = Dc(r, rho, j);
    m.dim_c.emplace();
    m.dim_c->dim = DimC(joints, r, rho, j);
    m.dim_c->r2 = 0.99 - 0.01 * j;
    engine::Spectrum spectrum;
    spectrum.ratio = kRatio;
    for (int k = 0; k < static_cast<int>(kRatio.size()); ++k) {
      spectrum.magnitude.push_back(Magnitude(r, k, j));
    }
    m.spectrum = spectrum;
  }
  return result;
}

StoredPoint MakePoint(int64_t index, int robot, int joints, double r, double rho,
                      std::optional<engine::PointResult> result, int resolver = 0,
                      engine::ResolverKind kind = engine::ResolverKind::kClp, double w0 = 3) {
  StoredPoint p;
  p.ref.index = index;
  p.ref.robot_index = robot;
  p.ref.resolver = resolver;
  p.ref.joints = joints;
  p.ref.resolver_kind = kind;
  p.ref.r = r;
  p.ref.rho = rho;
  p.ref.w0 = w0;
  p.ref.key = "key" + std::to_string(index);
  p.result = std::move(result);
  return p;
}

// 2 robots (3R, 4R) x 1 resolver x r {1, 2, 3} x rho {0.05, 0.1}, in the
// store's index order, with three holes:
//   3R, r = 2, rho = 0.1: pending (no result);
//   4R, r = 3, rho = 0.05: SINGULAR (with metrics that must not show);
//   3R, r = 3, rho = 0.05: OK, but dim_l undefined.
std::vector<StoredPoint> Grid() {
  std::vector<StoredPoint> points;
  int64_t index = 0;
  for (int robot = 0; robot < 2; ++robot) {
    const int joints = 3 + robot;
    for (double r : {1.0, 2.0, 3.0}) {
      for (double rho : {0.05, 0.1}) {
        std::optional<engine::PointResult> result = OkResult(joints, r, rho);
        if (joints == 3 && r == 2 && rho == 0.1) result.reset();
        if (joints == 4 && r == 3 && rho == 0.05) {
          result->status = engine::PointStatus::kSingular;
          result->error = "det(J J^T) <= 1e-10";
        }
        if (joints == 3 && r == 3 && rho == 0.05) {
          result->dim_l.reset();
          result->dim_l_reason = "lambda2 == 1";
        }
        points.push_back(MakePoint(index++, robot, joints, r, rho, std::move(result)));
      }
    }
  }
  return points;
}

v1::GetSurfaceRequest Request(const std::string& metric, const std::string& x,
                              const std::string& y = "",
                              const std::map<std::string, std::string>& where = {}, int joint = 0) {
  v1::GetSurfaceRequest request;
  request.set_metric(metric);
  request.set_x_axis(x);
  request.set_y_axis(y);
  request.set_joint(joint);
  for (const auto& [axis, value] : where) (*request.mutable_where())[axis] = value;
  return request;
}

std::vector<double> Values(const v1::Series& s) { return {s.values().begin(), s.values().end()}; }
std::vector<double> Xs(const v1::Series& s) { return {s.x().begin(), s.x().end()}; }
std::vector<double> Ys(const v1::Series& s) { return {s.y().begin(), s.y().end()}; }
std::vector<bool> Done(const v1::Series& s) { return {s.done().begin(), s.done().end()}; }
std::map<std::string, std::string> Labels(const v1::Series& s) {
  return {s.labels().begin(), s.labels().end()};
}

TEST(BuildSurfaceTest, OneAxisWithFilterGivesOneSeriesPerRobot) {
  const absl::StatusOr<v1::Surface> surface =
      BuildSurface(Grid(), Request("dim_c", "r", "", {{"rho", "0.05"}}, 2));
  ASSERT_TRUE(surface.ok()) << surface.status();
  EXPECT_EQ(surface->metric(), "dim_c");
  EXPECT_EQ(surface->x_axis(), "r");
  EXPECT_EQ(surface->y_axis(), "");
  ASSERT_EQ(surface->series_size(), 2);

  const v1::Series& three = surface->series(0);
  EXPECT_EQ(Labels(three), (std::map<std::string, std::string>{{"robot", "3"}}));
  EXPECT_EQ(Xs(three), (std::vector<double>{1, 2, 3}));
  EXPECT_TRUE(three.y().empty());
  EXPECT_EQ(Values(three),
            (std::vector<double>{DimC(3, 1, 0.05, 2), DimC(3, 2, 0.05, 2), DimC(3, 3, 0.05, 2)}));
  EXPECT_EQ(Done(three), (std::vector<bool>{true, true, true}));

  // 4R at r = 3 is SINGULAR: a hole, not its stored dim_c and not 0.
  const v1::Series& four = surface->series(1);
  EXPECT_EQ(Labels(four), (std::map<std::string, std::string>{{"robot", "4"}}));
  EXPECT_EQ(Done(four), (std::vector<bool>{true, true, false}));
  EXPECT_EQ(four.values(0), DimC(4, 1, 0.05, 2));
  EXPECT_EQ(four.values(1), DimC(4, 2, 0.05, 2));
  EXPECT_TRUE(std::isnan(four.values(2)));
}

// A request's names are bounded before they are matched or echoed back.
TEST(BuildSurfaceTest, RefusesNamesOverTheirBound) {
  const std::string huge(1 << 20, 'm');
  for (const v1::GetSurfaceRequest& request :
       {Request(huge, "r"), Request("dim_c", huge), Request("dim_c", "r", huge),
        Request("dim_c", "r", "", {{huge, "1"}}), Request("dim_c", "r", "", {{"rho", huge}})}) {
    const absl::StatusOr<v1::Surface> surface = BuildSurface(Grid(), request);
    EXPECT_EQ(surface.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_LT(surface.status().message().size(), 300u);
  }
}

TEST(BuildSurfaceTest, PendingPointIsAHole) {
  const absl::StatusOr<v1::Surface> surface =
      BuildSurface(Grid(), Request("dim_l", "r", "", {{"rho", "0.1"}, {"robot", "3"}}));
  ASSERT_TRUE(surface.ok()) << surface.status();
  ASSERT_EQ(surface->series_size(), 1);
  const v1::Series& s = surface->series(0);
  EXPECT_TRUE(s.labels().empty());
  EXPECT_EQ(Done(s), (std::vector<bool>{true, false, true}));
  EXPECT_EQ(s.values(0), DimL(3, 1, 0.1));
  EXPECT_TRUE(std::isnan(s.values(1)));
  EXPECT_EQ(s.values(2), DimL(3, 3, 0.1));
}

TEST(BuildSurfaceTest, AbsentMetricIsAHole) {
  const absl::StatusOr<v1::Surface> surface =
      BuildSurface(Grid(), Request("dim_l", "r", "", {{"rho", "0.05"}, {"robot", "3"}}));
  ASSERT_TRUE(surface.ok()) << surface.status();
  ASSERT_EQ(surface->series_size(), 1);
  EXPECT_EQ(Done(surface->series(0)), (std::vector<bool>{true, true, false}));
  EXPECT_TRUE(std::isnan(surface->series(0).values(2)));

  // The same point's per-joint metrics exist.
  const absl::StatusOr<v1::Surface> dc =
      BuildSurface(Grid(), Request("dc", "r", "", {{"rho", "0.05"}, {"robot", "3"}}, 3));
  ASSERT_TRUE(dc.ok()) << dc.status();
  EXPECT_EQ(Values(dc->series(0)),
            (std::vector<double>{Dc(1, 0.05, 3), Dc(2, 0.05, 3), Dc(3, 0.05, 3)}));
}

TEST(BuildSurfaceTest, PerJointMetricsTakeTheJoint) {
  const auto where = std::map<std::string, std::string>{{"rho", "0.1"}, {"robot", "4"}};
  for (int joint = 1; joint <= 4; ++joint) {
    const absl::StatusOr<v1::Surface> drift =
        BuildSurface(Grid(), Request("drift", "r", "", where, joint));
    ASSERT_TRUE(drift.ok()) << drift.status();
    EXPECT_EQ(Values(drift->series(0)),
              (std::vector<double>{0.01 * joint + 1, 0.01 * joint + 2, 0.01 * joint + 3}));
    const absl::StatusOr<v1::Surface> r2 =
        BuildSurface(Grid(), Request("dim_c_r2", "r", "", where, joint));
    ASSERT_TRUE(r2.ok()) << r2.status();
    EXPECT_EQ(r2->series(0).values(0), 0.99 - 0.01 * joint);
  }
  // Joint 0 means joint 1.
  const absl::StatusOr<v1::Surface> first = BuildSurface(Grid(), Request("dc", "r", "", where));
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(first->series(0).values(0), Dc(1, 0.1, 1));
}

TEST(BuildSurfaceTest, PerPointMetrics) {
  const auto where = std::map<std::string, std::string>{{"rho", "0.1"}, {"robot", "4"}};
  const std::map<std::string, double> at_r2 = {
      {"lambda1", 1.0}, {"lambda2", 4.0}, {"drift_norm", 0.1},          {"mu_min", 2.0},
      {"mu_mean", 4.0}, {"mu_max", 6.0},  {"tracking_error_max", 2e-6}, {"dim_l", DimL(4, 2, 0.1)},
  };
  for (const auto& [metric, want] : at_r2) {
    // The joint is ignored by per-point metrics, even one past every robot.
    const absl::StatusOr<v1::Surface> surface =
        BuildSurface(Grid(), Request(metric, "r", "", where, 9));
    ASSERT_TRUE(surface.ok()) << metric << ": " << surface.status();
    EXPECT_EQ(surface->series(0).values(1), want) << metric;
  }
}

// Each metric of `want` over r, one series, cell i holding values[i] or a
// hole where it is empty.
void ExpectMetricsAlongR(const std::vector<StoredPoint>& points,
                         const std::map<std::string, std::vector<std::optional<double>>>& want) {
  for (const auto& [metric, values] : want) {
    const absl::StatusOr<v1::Surface> surface = BuildSurface(points, Request(metric, "r"));
    ASSERT_TRUE(surface.ok()) << metric << ": " << surface.status();
    ASSERT_EQ(surface->series_size(), 1);
    for (size_t i = 0; i < values.size(); ++i) {
      EXPECT_EQ(surface->series(0).done(i), values[i].has_value()) << metric << " " << i;
      if (values[i]) {
        EXPECT_EQ(surface->series(0).values(i), *values[i]) << metric << " " << i;
      }
    }
  }
}

// The transient's and the uncertainties' metrics: the regime as 0
// (PERIODIC), 1 (UNSETTLED), 2 (CHAOTIC); an absent standard error or dim_L
// spread is a hole.
TEST(BuildSurfaceTest, TransientAndUncertaintyMetrics) {
  std::vector<StoredPoint> points;
  const engine::Regime regimes[] = {engine::Regime::kChaotic, engine::Regime::kUnsettled,
                                    engine::Regime::kPeriodic};
  for (int i = 0; i < 3; ++i) {
    engine::PointResult result = OkResult(3, 1.0 + i, 0.1);
    result.regime = regimes[i];
    result.settled = regimes[i] == engine::Regime::kPeriodic;
    result.transient_cycles = 100 * (i + 1);
    if (i > 0) result.settle_step = std::pow(10.0, -3 - 2 * i);
    if (i < 2) {
      result.dim_l_blocks = engine::BlockSpread{{1.0, 2.0}, 1.0 - i, 2.0 + i, 0.5 * (i + 1)};
      result.joints[1].dim_c->stderr_dim = 0.01 * (i + 1);
    }
    points.push_back(MakePoint(i, 0, 3, 1.0 + i, 0.1, result));
  }
  const std::map<std::string, std::vector<std::optional<double>>> want = {
      {"regime", {2, 1, 0}},
      {"settled", {0, 0, 1}},
      {"transient_cycles", {100, 200, 300}},
      {"settle_step", {std::nullopt, 1e-5, 1e-7}},
      {"dim_l_min", {1.0, 0.0, std::nullopt}},
      {"dim_l_max", {2.0, 3.0, std::nullopt}},
      {"dim_l_std", {0.5, 1.0, std::nullopt}},
  };
  ExpectMetricsAlongR(points, want);
  const absl::StatusOr<v1::Surface> stderr_dim =
      BuildSurface(points, Request("dim_c_stderr", "r", "", {}, 2));
  ASSERT_TRUE(stderr_dim.ok());
  EXPECT_EQ(Done(stderr_dim->series(0)), (std::vector<bool>{true, true, false}));
  EXPECT_EQ(stderr_dim->series(0).values(1), 0.02);
}

// LYAPUNOV's metrics: the largest exponent wherever the QR put it, per
// second (/dt) and per cycle (x steps a cycle), its block spread, the sum,
// Kaplan-Yorke; a point without LYAPUNOV is a hole.
TEST(BuildSurfaceTest, LyapunovMetrics) {
  std::vector<StoredPoint> points;
  for (int i = 0; i < 3; ++i) {
    engine::PointResult result = OkResult(3, 1.0 + i, 0.1);
    if (i < 2) {
      engine::LyapunovResult l;
      // Exponents per step; the largest second in the first point.
      l.spectrum.exponents = i == 0 ? std::vector<double>{-0.5, 0.25, -4.0}
                                    : std::vector<double>{-0.125, -1.0, -3.0};
      l.spectrum.block_std = {0.5, 0.0625, 0.25};
      l.spectrum.kaplan_yorke = 1.5 - i;
      l.step_seconds = 0.5;
      l.steps_per_cycle = 8;
      result.lyapunov = l;
    }
    points.push_back(MakePoint(i, 0, 3, 1.0 + i, 0.1, result));
  }
  const std::map<std::string, std::vector<std::optional<double>>> want = {
      {"lyap_max", {0.5, -0.25, std::nullopt}},
      {"lyap_max_cycle", {2.0, -1.0, std::nullopt}},
      {"lyap_max_std", {0.125, 1.0, std::nullopt}},
      {"lyap_sum", {-8.5, -8.25, std::nullopt}},
      {"kaplan_yorke", {1.5, 0.5, std::nullopt}},
  };
  ExpectMetricsAlongR(points, want);
}

TEST(BuildSurfaceTest, TwoAxesRByRho) {
  const absl::StatusOr<v1::Surface> surface =
      BuildSurface(Grid(), Request("dc", "r", "rho", {{"robot", "4"}}, 4));
  ASSERT_TRUE(surface.ok()) << surface.status();
  ASSERT_EQ(surface->series_size(), 1);
  const v1::Series& s = surface->series(0);
  EXPECT_EQ(Xs(s), (std::vector<double>{1, 2, 3}));
  EXPECT_EQ(Ys(s), (std::vector<double>{0.05, 0.1}));
  ASSERT_EQ(s.values_size(), 6);
  for (int iy = 0; iy < 2; ++iy) {
    for (int ix = 0; ix < 3; ++ix) {
      const int cell = iy * 3 + ix;
      if (ix == 2 && iy == 0) {  // SINGULAR
        EXPECT_FALSE(s.done(cell));
        EXPECT_TRUE(std::isnan(s.values(cell)));
        continue;
      }
      EXPECT_TRUE(s.done(cell)) << cell;
      EXPECT_EQ(s.values(cell), Dc(s.x(ix), s.y(iy), 4)) << cell;
    }
  }
}

// A sweep over (r, dls_lambda) with a CLP resolver beside the DLS one:
// 3R, resolver 0 CLP and 1 DLS at lambda {0.01, 0.1}, r {1, 2}; the DLS
// points' dim_l tells their lambda (DimL's rho slot carries it).
std::vector<StoredPoint> LambdaGrid() {
  std::vector<StoredPoint> points;
  int64_t index = 0;
  for (double r : {1.0, 2.0}) {
    points.push_back(MakePoint(index++, 0, 3, r, 0.1, OkResult(3, r, 0.1)));
  }
  for (double lambda : {0.01, 0.1}) {
    for (double r : {1.0, 2.0}) {
      StoredPoint p =
          MakePoint(index++, 0, 3, r, 0.1, OkResult(3, r, lambda), 1, engine::ResolverKind::kDls);
      p.ref.dls_lambda = lambda;
      points.push_back(std::move(p));
    }
  }
  return points;
}

TEST(BuildSurfaceTest, OverDlsLambda) {
  const absl::StatusOr<v1::Surface> surface =
      BuildSurface(LambdaGrid(), Request("dim_l", "r", "dls_lambda"));
  ASSERT_TRUE(surface.ok()) << surface.status();
  // The CLP points have no lambda: the surface is over the DLS ones alone.
  ASSERT_EQ(surface->series_size(), 1);
  const v1::Series& s = surface->series(0);
  EXPECT_EQ(Xs(s), (std::vector<double>{1, 2}));
  EXPECT_EQ(Ys(s), (std::vector<double>{0.01, 0.1}));
  for (int iy = 0; iy < 2; ++iy) {
    for (int ix = 0; ix < 2; ++ix) {
      EXPECT_EQ(s.values(iy * 2 + ix), DimL(3, s.x(ix), s.y(iy))) << ix << "," << iy;
    }
  }

  // Over r alone, the DLS points split by lambda (the sweep's axis), and
  // the CLP one is a series of its own, labelled "none".
  const absl::StatusOr<v1::Surface> over_r = BuildSurface(LambdaGrid(), Request("dim_l", "r"));
  ASSERT_TRUE(over_r.ok()) << over_r.status();
  ASSERT_EQ(over_r->series_size(), 3);
  EXPECT_EQ(Labels(over_r->series(0)),
            (std::map<std::string, std::string>{{"resolver", "clp"}, {"dls_lambda", "none"}}));
  EXPECT_EQ(Labels(over_r->series(2)),
            (std::map<std::string, std::string>{{"resolver", "dls"}, {"dls_lambda", "0.1"}}));
  EXPECT_EQ(Values(over_r->series(2)), (std::vector<double>{DimL(3, 1, 0.1), DimL(3, 2, 0.1)}));

  // A filter on dls_lambda, within the filters' tolerance.
  const absl::StatusOr<v1::Surface> filtered =
      BuildSurface(LambdaGrid(), Request("dim_l", "r", "", {{"dls_lambda", "0.0100000000001"}}));
  ASSERT_TRUE(filtered.ok()) << filtered.status();
  ASSERT_EQ(filtered->series_size(), 1);
  EXPECT_EQ(Values(filtered->series(0)), (std::vector<double>{DimL(3, 1, 0.01), DimL(3, 2, 0.01)}));
  const absl::StatusOr<v1::Surface> missing =
      BuildSurface(LambdaGrid(), Request("dim_l", "r", "", {{"dls_lambda", "0.5"}}));
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("dls_lambda takes none, 0.01, 0.1"), std::string::npos)
      << missing.status();

  // No point with a gain: a surface over gp_gain finds none.
  const absl::StatusOr<v1::Surface> gains =
      BuildSurface(LambdaGrid(), Request("dim_l", "r", "gp_gain"));
  EXPECT_EQ(gains.status().code(), absl::StatusCode::kNotFound);

  // A sweep with two DLS resolvers of their own lambdas (no axis) splits
  // by resolver, as before, with no dls_lambda label.
  std::vector<StoredPoint> two = LambdaGrid();
  for (StoredPoint& p : two) {
    if (p.ref.dls_lambda == 0.1) p.ref.resolver = 2;
  }
  const absl::StatusOr<v1::Surface> by_resolver = BuildSurface(two, Request("dim_l", "r"));
  ASSERT_TRUE(by_resolver.ok()) << by_resolver.status();
  ASSERT_EQ(by_resolver->series_size(), 3);
  EXPECT_EQ(Labels(by_resolver->series(2)),
            (std::map<std::string, std::string>{{"resolver", "dls#2"}}));
}

TEST(BuildSurfaceTest, OverLinkScale) {
  std::vector<StoredPoint> points;
  int64_t index = 0;
  for (double scale : {0.5, 1.0}) {
    for (double r : {0.5, 1.0}) {
      StoredPoint p = MakePoint(index++, 0, 3, r, 0.1, OkResult(3, r, scale));
      p.ref.link_scale = scale;
      points.push_back(std::move(p));
    }
  }
  const absl::StatusOr<v1::Surface> surface =
      BuildSurface(points, Request("dim_l", "link_scale", "r"));
  ASSERT_TRUE(surface.ok()) << surface.status();
  ASSERT_EQ(surface->series_size(), 1);
  EXPECT_EQ(Xs(surface->series(0)), (std::vector<double>{0.5, 1.0}));
  EXPECT_EQ(Values(surface->series(0)), (std::vector<double>{DimL(3, 0.5, 0.5), DimL(3, 0.5, 1),
                                                             DimL(3, 1, 0.5), DimL(3, 1, 1)}));
  // Without link_scale on x or y or a filter, the two scales are two series.
  const absl::StatusOr<v1::Surface> over_r = BuildSurface(points, Request("dim_l", "r"));
  ASSERT_TRUE(over_r.ok()) << over_r.status();
  ASSERT_EQ(over_r->series_size(), 2);
  EXPECT_EQ(Labels(over_r->series(0)), (std::map<std::string, std::string>{{"link_scale", "0.5"}}));
}

TEST(BuildSurfaceTest, UnfilteredAxesSplitInOrder) {
  const absl::StatusOr<v1::Surface> surface = BuildSurface(Grid(), Request("dim_l", "r"));
  ASSERT_TRUE(surface.ok()) << surface.status();
  ASSERT_EQ(surface->series_size(), 4);
  const std::vector<std::map<std::string, std::string>> want = {
      {{"robot", "3"}, {"rho", "0.05"}},
      {{"robot", "3"}, {"rho", "0.1"}},
      {{"robot", "4"}, {"rho", "0.05"}},
      {{"robot", "4"}, {"rho", "0.1"}},
  };
  for (int i = 0; i < 4; ++i) EXPECT_EQ(Labels(surface->series(i)), want[i]) << i;
  EXPECT_EQ(surface->series(3).values(0), DimL(4, 1, 0.1));

  // Robot as the x axis carries the joints.
  const absl::StatusOr<v1::Surface> by_robot =
      BuildSurface(Grid(), Request("dim_l", "robot", "", {{"r", "1"}, {"rho", "0.1"}}));
  ASSERT_TRUE(by_robot.ok()) << by_robot.status();
  EXPECT_EQ(Xs(by_robot->series(0)), (std::vector<double>{3, 4}));
  EXPECT_EQ(Values(by_robot->series(0)), (std::vector<double>{DimL(3, 1, 0.1), DimL(4, 1, 0.1)}));
}

TEST(BuildSurfaceTest, SpectrumOverRAndFrequency) {
  const absl::StatusOr<v1::Surface> surface = BuildSurface(
      Grid(), Request("spectrum", "r", "w_over_w0", {{"robot", "4"}, {"rho", "0.1"}}, 2));
  ASSERT_TRUE(surface.ok()) << surface.status();
  ASSERT_EQ(surface->series_size(), 1);
  const v1::Series& s = surface->series(0);
  EXPECT_EQ(Xs(s), (std::vector<double>{1, 2, 3}));
  EXPECT_EQ(Ys(s), kRatio);
  ASSERT_EQ(s.values_size(), 12);
  for (int k = 0; k < 4; ++k) {
    for (int ix = 0; ix < 3; ++ix) {
      EXPECT_TRUE(s.done(k * 3 + ix));
      EXPECT_EQ(s.values(k * 3 + ix), Magnitude(s.x(ix), k, 2)) << k << " " << ix;
    }
  }

  // Transposed, and with the pending 3R point a column of holes.
  const absl::StatusOr<v1::Surface> flipped =
      BuildSurface(Grid(), Request("spectrum", "w_over_w0", "r", {{"robot", "3"}, {"rho", "0.1"}}));
  ASSERT_TRUE(flipped.ok()) << flipped.status();
  const v1::Series& f = flipped->series(0);
  EXPECT_EQ(Xs(f), kRatio);
  EXPECT_EQ(Ys(f), (std::vector<double>{1, 2, 3}));
  for (int iy = 0; iy < 3; ++iy) {
    for (int k = 0; k < 4; ++k) {
      const int cell = iy * 4 + k;
      if (iy == 1) {
        EXPECT_FALSE(f.done(cell));
        EXPECT_TRUE(std::isnan(f.values(cell)));
      } else {
        EXPECT_EQ(f.values(cell), Magnitude(f.y(iy), k, 1));
      }
    }
  }
}

TEST(BuildSurfaceTest, SpectrumAloneGivesOneSeriesPerPoint) {
  const absl::StatusOr<v1::Surface> surface =
      BuildSurface(Grid(), Request("spectrum", "w_over_w0", "", {{"robot", "4"}}));
  ASSERT_TRUE(surface.ok()) << surface.status();
  ASSERT_EQ(surface->series_size(), 6);
  EXPECT_EQ(Labels(surface->series(0)),
            (std::map<std::string, std::string>{{"r", "1"}, {"rho", "0.05"}}));
  EXPECT_EQ(Values(surface->series(5)),
            (std::vector<double>{Magnitude(3, 0, 1), Magnitude(3, 1, 1), Magnitude(3, 2, 1),
                                 Magnitude(3, 3, 1)}));
  // The SINGULAR point's series: no spectrum, so no grid and no cells.
  EXPECT_EQ(surface->series(4).x_size(), 0);
  EXPECT_EQ(surface->series(4).values_size(), 0);
}

TEST(BuildSurfaceTest, SpectraOnDifferentGridsAreRefused) {
  std::vector<StoredPoint> points = Grid();
  points[9].result->joints[0].spectrum->ratio[1] = 0.6;  // 4R, r = 2, rho = 0.1
  const absl::StatusOr<v1::Surface> surface =
      BuildSurface(points, Request("spectrum", "r", "w_over_w0", {{"robot", "4"}, {"rho", "0.1"}}));
  EXPECT_EQ(surface.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(surface.status().message().find("point #9"), std::string::npos) << surface.status();
  // Within 1e-9 relative is the same grid.
  points[9].result->joints[0].spectrum->ratio[1] = 0.5 * (1 + 1e-12);
  EXPECT_TRUE(
      BuildSurface(points, Request("spectrum", "r", "w_over_w0", {{"robot", "4"}, {"rho", "0.1"}}))
          .ok());
}

TEST(BuildSurfaceTest, FiltersMatchWithinATolerance) {
  std::vector<StoredPoint> points;
  for (int i = 1; i <= 3; ++i) {
    const double r = 0.1 * i;  // 0.1, 0.2, 0.30000000000000004
    points.push_back(MakePoint(i - 1, 0, 3, r, 0.1, OkResult(3, r, 0.1)));
  }
  const absl::StatusOr<v1::Surface> surface =
      BuildSurface(points, Request("dim_l", "rho", "", {{"r", "0.3"}}));
  ASSERT_TRUE(surface.ok()) << surface.status();
  EXPECT_EQ(Values(surface->series(0)), (std::vector<double>{DimL(3, 0.1 * 3, 0.1)}));
}

TEST(BuildSurfaceTest, ResolverAxisCarriesIndicesAndNames) {
  std::vector<StoredPoint> points;
  int64_t index = 0;
  for (int resolver = 0; resolver < 2; ++resolver) {
    const engine::ResolverKind kind =
        resolver == 0 ? engine::ResolverKind::kClp : engine::ResolverKind::kOlp;
    for (double r : {1.0, 2.0}) {
      engine::PointResult result = OkResult(3, r, 0.1);
      result.dim_l = 10 * resolver + r;
      points.push_back(MakePoint(index++, 0, 3, r, 0.1, result, resolver, kind));
    }
  }
  const absl::StatusOr<v1::Surface> surface = BuildSurface(points, Request("dim_l", "resolver"));
  ASSERT_TRUE(surface.ok()) << surface.status();
  ASSERT_EQ(surface->series_size(), 2);
  EXPECT_EQ(Xs(surface->series(0)), (std::vector<double>{0, 1}));
  EXPECT_EQ(Values(surface->series(1)), (std::vector<double>{2, 12}));
  EXPECT_EQ(Labels(surface->series(1)),
            (std::map<std::string, std::string>{
                {"r", "2"}, {"resolver.0", "clp"}, {"resolver.1", "olp"}}));

  const absl::StatusOr<v1::Surface> olp =
      BuildSurface(points, Request("dim_l", "r", "", {{"resolver", "OLP"}}));
  ASSERT_TRUE(olp.ok()) << olp.status();
  EXPECT_EQ(Values(olp->series(0)), (std::vector<double>{11, 12}));
  const absl::StatusOr<v1::Surface> by_index =
      BuildSurface(points, Request("dim_l", "r", "", {{"resolver", "#0"}}));
  ASSERT_TRUE(by_index.ok()) << by_index.status();
  EXPECT_EQ(Values(by_index->series(0)), (std::vector<double>{1, 2}));

  // Split by resolver: labelled by name.
  const absl::StatusOr<v1::Surface> split = BuildSurface(points, Request("dim_l", "r"));
  ASSERT_TRUE(split.ok()) << split.status();
  EXPECT_EQ(Labels(split->series(1)), (std::map<std::string, std::string>{{"resolver", "olp"}}));
}

TEST(BuildSurfaceTest, RobotsWithTheSameJoints) {
  std::vector<StoredPoint> points;
  for (int robot = 0; robot < 2; ++robot) {
    for (double r : {1.0, 2.0}) {
      engine::PointResult result = OkResult(3, r, 0.1);
      result.dim_l = 10 * robot + r;
      points.push_back(MakePoint(robot * 2 + (r == 2), robot, 3, r, 0.1, result));
    }
  }
  // Split: told apart by index.
  const absl::StatusOr<v1::Surface> split = BuildSurface(points, Request("dim_l", "r"));
  ASSERT_TRUE(split.ok()) << split.status();
  ASSERT_EQ(split->series_size(), 2);
  EXPECT_EQ(Labels(split->series(0)), (std::map<std::string, std::string>{{"robot", "3#0"}}));
  EXPECT_EQ(Labels(split->series(1)), (std::map<std::string, std::string>{{"robot", "3#1"}}));

  // As the x axis both are x = 3: one cell, refused.
  const absl::StatusOr<v1::Surface> x = BuildSurface(points, Request("dim_l", "robot"));
  EXPECT_EQ(x.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(x.status().message().find("robot=#1"), std::string::npos) << x.status();

  const absl::StatusOr<v1::Surface> one =
      BuildSurface(points, Request("dim_l", "r", "", {{"robot", "#1"}}));
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_EQ(Values(one->series(0)), (std::vector<double>{11, 12}));
}

TEST(BuildSurfaceTest, Errors) {
  const std::vector<StoredPoint> points = Grid();
  const auto code = [&](const v1::GetSurfaceRequest& request) {
    return BuildSurface(points, request).status().code();
  };
  const absl::StatusOr<v1::Surface> unknown = BuildSurface(points, Request("dim_x", "r"));
  EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(unknown.status().message().find("dim_c, dim_c_r2, dim_c_stderr, dim_l"),
            std::string::npos)
      << unknown.status();

  EXPECT_EQ(code(Request("dim_l", "")), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Request("dim_l", "radius")), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Request("dim_l", "r", "theta")), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Request("dim_l", "r", "r")), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Request("dim_l", "r", "", {{"mass", "1"}})), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Request("dim_l", "r", "", {{"rho", "tenth"}})),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Request("dim_l", "r", "", {{"resolver", "xyz"}})),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Request("dim_l", "r", "", {{"robot", "#x"}})), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Request("spectrum", "r", "rho")), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Request("dim_c", "r", "w_over_w0")), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(Request("dim_c", "r", "", {}, -1)), absl::StatusCode::kInvalidArgument);

  const absl::StatusOr<v1::Surface> absent =
      BuildSurface(points, Request("dim_l", "r", "", {{"rho", "0.2"}}));
  EXPECT_EQ(absent.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(absent.status().message().find("rho takes 0.05, 0.1"), std::string::npos)
      << absent.status();

  // Joint 4 exists for the 4R only.
  const absl::StatusOr<v1::Surface> joint = BuildSurface(points, Request("dim_c", "r", "", {}, 4));
  EXPECT_EQ(joint.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(joint.status().message().find("3 joints"), std::string::npos) << joint.status();
  EXPECT_TRUE(BuildSurface(points, Request("dim_c", "r", "", {{"robot", "4"}}, 4)).ok());
  EXPECT_EQ(code(Request("spectrum", "r", "w_over_w0", {}, 5)), absl::StatusCode::kInvalidArgument);
}

TEST(BuildSurfaceTest, NoPointsNoSeries) {
  const absl::StatusOr<v1::Surface> surface = BuildSurface({}, Request("dim_l", "r"));
  ASSERT_TRUE(surface.ok()) << surface.status();
  EXPECT_EQ(surface->series_size(), 0);
}

// ---------------------------------------------------------------- fit table

double RelativeError(double got, double want) { return std::abs(got - want) / std::abs(want); }

const engine::DcLawModel kJointLaws[] = {
    {.a = 465, .b = 0.14, .c = 4.2, .d = 2.2},
    {.a = 375, .b = 1.96, .c = 2.2, .d = 2.1},
    {.a = 385, .b = 1.93, .c = 1.2, .d = 2.3},
};
const std::vector<double> kRhos = {0.005, 0.01, 0.05, 0.1};

// One 3R over r {0.5 .. 2.5} x the rhos of Table V, dc exactly (22); the
// last point pending.
std::vector<StoredPoint> DcGrid() {
  std::vector<StoredPoint> points;
  int64_t index = 0;
  for (int i = 0; i < 5; ++i) {
    const double r = 0.5 + 0.5 * i;
    for (double rho : kRhos) {
      engine::PointResult result = OkResult(3, r, rho);
      for (int j = 0; j < 3; ++j) result.joints[j].dc = engine::DcLaw(kJointLaws[j], r, rho);
      points.push_back(MakePoint(index++, 0, 3, r, rho, result));
    }
  }
  points.back().result.reset();
  return points;
}

void ExpectLaw(const v1::FitRow& row, const engine::DcLawModel& want, int points) {
  ASSERT_TRUE(row.error().empty()) << row.error();
  EXPECT_EQ(row.kind(), "dc_law");
  EXPECT_EQ(row.robot(), 3);
  const auto& p = row.params();
  EXPECT_LT(RelativeError(p.at("a"), want.a), 1e-6);
  EXPECT_LT(RelativeError(p.at("b"), want.b), 1e-6);
  EXPECT_LT(RelativeError(p.at("c"), want.c), 1e-6);
  EXPECT_LT(RelativeError(p.at("d"), want.d), 1e-6);
  EXPECT_LT(p.at("rms_ln"), 1e-8);
  EXPECT_EQ(p.at("points"), points);
  EXPECT_EQ(p.at("robot_index"), 0);
  EXPECT_EQ(p.at("resolver_index"), 0);
  EXPECT_EQ(p.at("w0"), 3);
}

TEST(BuildFitTableTest, RecoversTheDcLawAndItsRhoSlices) {
  const absl::StatusOr<std::vector<v1::FitRow>> rows = BuildFitTable(DcGrid());
  ASSERT_TRUE(rows.ok()) << rows.status();
  // Per joint: the all-rho fit and one slice per rho.
  ASSERT_EQ(rows->size(), 3u * (1 + kRhos.size()));
  for (int j = 0; j < 3; ++j) {
    const v1::FitRow& all = (*rows)[j * 5];
    SCOPED_TRACE(j);
    EXPECT_EQ(all.joint(), j + 1);
    EXPECT_EQ(all.rho(), 0);
    ExpectLaw(all, kJointLaws[j], 19);  // the pending point is skipped
    for (int k = 0; k < 4; ++k) {
      const v1::FitRow& slice = (*rows)[j * 5 + 1 + k];
      SCOPED_TRACE(k);
      EXPECT_EQ(slice.joint(), j + 1);
      EXPECT_EQ(slice.rho(), kRhos[k]);
      ExpectLaw(slice, kJointLaws[j], k == 3 ? 4 : 5);
      EXPECT_EQ(slice.params().at("d"), all.params().at("d"));
    }
  }
}

// With the INTEGRAL scale the law is fitted to dc T_record: the same law
// with a multiplied by T_record = N dt (N of 500 cycles at w0 = 3), every
// other parameter unchanged.
TEST(BuildFitTableTest, IntegralScaleMultipliesTheDcByTheRecordLength) {
  FitTableOptions options;
  options.dc_scale = engine::DcScale::kIntegral;
  options.cycles = 500;
  options.dt = 0.001;
  const absl::StatusOr<std::vector<v1::FitRow>> rows = BuildFitTable(DcGrid(), options);
  ASSERT_TRUE(rows.ok()) << rows.status();
  const double record = static_cast<double>(engine::SamplesForCycles(500, 3.0, 0.001)) * 0.001;
  for (int j = 0; j < 3; ++j) {
    engine::DcLawModel law = kJointLaws[j];
    law.a *= record;
    ExpectLaw((*rows)[j * 5], law, 19);
    EXPECT_EQ((*rows)[j * 5].params().at("dc_integral"), 1);
  }
  const absl::StatusOr<std::vector<v1::FitRow>> mean = BuildFitTable(DcGrid());
  EXPECT_EQ((*mean)[0].params().at("dc_integral"), 0);
}

TEST(BuildFitTableTest, SmallGridsHaveNoDcLaw) {
  // Fig. 4's grid at one rho: (22) is not determined.
  std::vector<StoredPoint> grid = Grid();
  std::vector<StoredPoint> one_rho;
  for (StoredPoint& p : grid) {
    if (p.ref.rho == 0.1) one_rho.push_back(p);
  }
  const absl::StatusOr<std::vector<v1::FitRow>> rows = BuildFitTable(one_rho);
  ASSERT_TRUE(rows.ok()) << rows.status();
  EXPECT_TRUE(rows->empty());

  // A full grid whose points are all pending: rows with the error.
  std::vector<StoredPoint> pending = DcGrid();
  for (StoredPoint& p : pending) p.result.reset();
  const absl::StatusOr<std::vector<v1::FitRow>> failed = BuildFitTable(pending);
  ASSERT_TRUE(failed.ok()) << failed.status();
  ASSERT_EQ(failed->size(), 15u);
  EXPECT_FALSE((*failed)[0].error().empty());
  EXPECT_EQ((*failed)[0].params().at("points"), 0);
  EXPECT_EQ((*failed)[0].params().count("a"), 0u);
  EXPECT_NE((*failed)[1].error().find("no all-rho fit"), std::string::npos) << (*failed)[1].error();
}

TEST(BuildFitTableTest, FractionalFitsCopiedPerJoint) {
  std::vector<StoredPoint> points;
  // Point 0: responses on joints 1 and 3; joint 3's fit failed.
  engine::PointResult with_response = OkResult(3, 1.5, 0.1);
  engine::JointResponse fitted;
  fitted.fit = engine::FractionalFit{.model = {.k = 0.96, .a = 0.18, .b = 0.05, .alpha = 1.02},
                                     .rms_db = 0.3};
  with_response.joints[0].response = fitted;
  engine::JointResponse unfitted;
  unfitted.fit_error = "no convergence";
  with_response.joints[2].response = unfitted;
  points.push_back(MakePoint(0, 0, 3, 1.5, 0.1, with_response));
  // Point 1: pending; point 2: SINGULAR with a response that must not show.
  points.push_back(MakePoint(1, 0, 3, 2.0, 0.1, std::nullopt));
  engine::PointResult singular = with_response;
  singular.status = engine::PointStatus::kSingular;
  points.push_back(MakePoint(2, 0, 3, 2.5, 0.1, singular));

  const absl::StatusOr<std::vector<v1::FitRow>> rows = BuildFitTable(points);
  ASSERT_TRUE(rows.ok()) << rows.status();
  ASSERT_EQ(rows->size(), 2u);
  const v1::FitRow& first = (*rows)[0];
  EXPECT_EQ(first.kind(), "fractional");
  EXPECT_EQ(first.robot(), 3);
  EXPECT_EQ(first.joint(), 1);
  EXPECT_EQ(first.r(), 1.5);
  EXPECT_EQ(first.rho(), 0.1);
  EXPECT_TRUE(first.error().empty());
  EXPECT_EQ(first.params().at("k"), 0.96);
  EXPECT_EQ(first.params().at("a"), 0.18);
  EXPECT_EQ(first.params().at("b"), 0.05);
  EXPECT_EQ(first.params().at("alpha"), 1.02);
  EXPECT_EQ(first.params().at("rms_db"), 0.3);
  EXPECT_EQ(first.params().at("index"), 0);
  const v1::FitRow& third = (*rows)[1];
  EXPECT_EQ(third.joint(), 3);
  EXPECT_EQ(third.error(), "no convergence");
  EXPECT_EQ(third.params().count("k"), 0u);
}

}  // namespace
}  // namespace clpsweep::server
