#include "client/map.h"

#include <cmath>
#include <functional>
#include <map>
#include <set>
#include <utility>
#include <vector>

#include "gtest/gtest.h"

namespace clpsweep::client {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A synthetic regime over the (r, rho) rectangle of the regime-map preset,
// with its true boundary as dense samples (for distances to it).
struct Synthetic {
  std::string name;
  std::function<double(double, double)> regime;  // class at (x, y)
  std::vector<std::pair<double, double>> curve;  // samples of every boundary
};

constexpr double kX0 = 0.5, kX1 = 2.5, kY0 = 0.05, kY1 = 0.5;

// x = f(y) over the rectangle, sampled every 0.45 / 40000 in y (so that the
// samples are far closer than any resolution asked below).
void SampleGraph(const std::function<double(double)>& f, Synthetic* s) {
  for (int i = 0; i <= 40000; ++i) {
    const double y = kY0 + (kY1 - kY0) * i / 40000;
    s->curve.push_back({f(y), y});
  }
}

Synthetic Circle() {
  Synthetic s{"circle", [](double x, double y) {
                return std::hypot(x - 1.5, y - 0.275) < 0.16 ? 2.0 : 0.0;
              }};
  for (int i = 0; i < 40000; ++i) {
    const double a = 2 * kPi * i / 40000;
    s.curve.push_back({1.5 + 0.16 * std::cos(a), 0.275 + 0.16 * std::sin(a)});
  }
  return s;
}

Synthetic Line() {
  auto f = [](double y) { return 1.0 + 1.5 * y; };
  Synthetic s{"line", [f](double x, double y) { return x < f(y) ? 2.0 : 0.0; }};
  SampleGraph(f, &s);
  return s;
}

// Two periods over rho, slope |dx/dy| up to 5.
Synthetic Wavy() {
  auto f = [](double y) { return 1.5 + 0.24 * std::sin(2 * kPi * (y - kY0) / 0.225); };
  Synthetic s{"wavy", [f](double x, double y) { return x < f(y) ? 2.0 : 0.0; }};
  SampleGraph(f, &s);
  return s;
}

// Three regimes in bands: two boundaries that do not meet.
Synthetic TwoBoundaries() {
  auto f = [](double y) { return 1.0 + 0.5 * y; };
  auto g = [](double y) { return 1.9 - 0.6 * y; };
  Synthetic s{"two", [f, g](double x, double y) {
                if (x < f(y)) return 0.0;
                return x > g(y) ? 2.0 : 1.0;
              }};
  SampleGraph(f, &s);
  SampleGraph(g, &s);
  return s;
}

double DistanceToCurve(const Synthetic& s, double x, double y) {
  double best = INFINITY;
  for (const auto& [cx, cy] : s.curve) best = std::min(best, std::hypot(x - cx, y - cy));
  return best;
}

double DistanceToSegment(double px, double py, const BoundaryVertex& a, const BoundaryVertex& b) {
  const double vx = b.x - a.x, vy = b.y - a.y;
  const double len2 = vx * vx + vy * vy;
  double t = len2 > 0 ? ((px - a.x) * vx + (py - a.y) * vy) / len2 : 0;
  t = std::clamp(t, 0.0, 1.0);
  return std::hypot(px - (a.x + t * vx), py - (a.y + t * vy));
}

double DistanceToBoundary(const std::vector<BoundaryLine>& lines, double x, double y) {
  double best = INFINITY;
  for (const BoundaryLine& line : lines) {
    const size_t n = line.vertices.size();
    if (n == 1) best = std::min(best, std::hypot(x - line.vertices[0].x, y - line.vertices[0].y));
    for (size_t i = 0; i + 1 < n + (line.closed ? 1 : 0); ++i) {
      best = std::min(best, DistanceToSegment(x, y, line.vertices[i], line.vertices[(i + 1) % n]));
    }
  }
  return best;
}

std::vector<double> Steps(double lo, double hi, int n) {
  std::vector<double> v;
  for (int i = 0; i < n; ++i) v.push_back(lo + (hi - lo) * i / (n - 1));
  return v;
}

MapOptions Options(double resolution, int64_t budget) {
  MapOptions o;
  o.x = {"r", Steps(kX0, kX1, 9), resolution};    // 0.25 m cells
  o.y = {"rho", Steps(kY0, kY1, 6), resolution};  // 0.09 m cells
  o.budget = budget;
  o.batch = 8;
  return o;
}

// A fake engine: the synthetic regime at each point asked for, counting how
// often each point was asked.
struct FakeEngine {
  explicit FakeEngine(std::function<double(double, double)> regime) : f(std::move(regime)) {}
  std::function<double(double, double)> f;
  std::map<std::pair<double, double>, int> asked;
  int calls = 0;
  MapEvaluator Evaluator() {
    return [this](const std::vector<MapPoint>& at)
               -> absl::StatusOr<std::vector<std::optional<double>>> {
      ++calls;
      std::vector<std::optional<double>> out;
      for (const MapPoint& p : at) {
        ++asked[{p.x, p.y}];
        out.push_back(f(p.x, p.y));
      }
      return out;
    };
  }
};

std::set<std::pair<double, double>> PointSet(const MapResult& r) {
  std::set<std::pair<double, double>> s;
  for (const MapPoint& p : r.points) s.insert({p.x, p.y});
  return s;
}

class SyntheticMapTest : public ::testing::TestWithParam<Synthetic (*)()> {};

TEST_P(SyntheticMapTest, LocatesTheBoundaryWithinTheResolution) {
  const Synthetic s = GetParam()();
  const double resolution = 0.02;
  FakeEngine engine{s.regime};
  absl::StatusOr<MapResult> map = LearnMap(Options(resolution, 100000), {}, engine.Evaluator());
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->stop, MapStop::kResolution) << s.name;
  ASSERT_FALSE(map->boundary.empty()) << s.name;

  // Every point evaluated once, each batch at most 8 points besides the
  // coarse grid's 54.
  for (const auto& [at, n] : engine.asked) EXPECT_EQ(n, 1) << s.name << " " << at.first;
  EXPECT_EQ(static_cast<int64_t>(engine.asked.size()), map->evaluated);
  EXPECT_EQ(map->points.size(), engine.asked.size());
  EXPECT_LE(map->evaluated, 54 + 8 * static_cast<int64_t>(map->batches - 1));

  // Each vertex lies on an edge whose ends are of different regimes, so the
  // true boundary crosses that edge: within half its length (hypot(dx, dy)),
  // which the resolution bounds by hypot(0.01, 0.01) < 0.02.
  int vertices = 0;
  for (const BoundaryLine& line : map->boundary) {
    for (const BoundaryVertex& v : line.vertices) {
      ++vertices;
      EXPECT_LE(v.dx, resolution / 2 + 1e-12);
      EXPECT_LE(v.dy, resolution / 2 + 1e-12);
      EXPECT_LE(DistanceToCurve(s, v.x, v.y), std::hypot(v.dx, v.dy) + 1e-6) << s.name;
      EXPECT_LE(DistanceToCurve(s, v.x, v.y), resolution) << s.name;
    }
  }
  EXPECT_GT(vertices, 20) << s.name;
  // And no part of the true boundary is missed: each sample of it is within
  // the diameter of a final boundary triangle (at most hypot(0.02, 0.02)) of
  // the polylines, which cross every such triangle.
  double worst = 0;
  for (size_t i = 0; i < s.curve.size(); i += 97) {
    const auto& [x, y] = s.curve[i];
    if (x < kX0 || x > kX1 || y < kY0 || y > kY1) continue;
    worst = std::max(worst, DistanceToBoundary(map->boundary, x, y));
  }
  EXPECT_LE(worst, std::hypot(resolution, resolution)) << s.name;
}

INSTANTIATE_TEST_SUITE_P(Regimes, SyntheticMapTest,
                         ::testing::Values(&Circle, &Line, &Wavy, &TwoBoundaries));

TEST(MapTest, CircleIsOneClosedLineAndTwoBoundariesTwoOpenOnes) {
  {
    FakeEngine engine{Circle().regime};
    absl::StatusOr<MapResult> map = LearnMap(Options(0.02, 100000), {}, engine.Evaluator());
    ASSERT_TRUE(map.ok()) << map.status();
    ASSERT_EQ(map->boundary.size(), 1u);
    EXPECT_TRUE(map->boundary[0].closed);
    EXPECT_EQ(map->boundary[0].a, 0);
    EXPECT_EQ(map->boundary[0].b, 2);
  }
  {
    FakeEngine engine{TwoBoundaries().regime};
    absl::StatusOr<MapResult> map = LearnMap(Options(0.02, 100000), {}, engine.Evaluator());
    ASSERT_TRUE(map.ok()) << map.status();
    ASSERT_EQ(map->boundary.size(), 2u);
    EXPECT_EQ(map->boundary[0].a, 0);  // regime 0 | 1, then 1 | 2
    EXPECT_EQ(map->boundary[0].b, 1);
    EXPECT_EQ(map->boundary[1].a, 1);
    EXPECT_EQ(map->boundary[1].b, 2);
    for (const BoundaryLine& line : map->boundary) EXPECT_FALSE(line.closed);
  }
}

TEST(MapTest, SpendsFarFewerPointsThanAUniformGridOfTheResolution) {
  // A uniform grid locating the line as well (to half its step, 0.01, along
  // each axis) has 101 x 24 points over the rectangle.
  FakeEngine engine{Line().regime};
  absl::StatusOr<MapResult> map = LearnMap(Options(0.02, 100000), {}, engine.Evaluator());
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_LT(static_cast<int64_t>(map->points.size()) * 5, 101 * 24);
}

TEST(MapTest, StoppedAfterSomeBatchesAndResumedAddsNoPointTwice) {
  const Synthetic s = Wavy();
  FakeEngine whole{s.regime};
  absl::StatusOr<MapResult> full = LearnMap(Options(0.02, 100000), {}, whole.Evaluator());
  ASSERT_TRUE(full.ok()) << full.status();

  MapOptions paused = Options(0.02, 100000);
  paused.max_batches = 5;
  FakeEngine first{s.regime};
  absl::StatusOr<MapResult> part = LearnMap(paused, {}, first.Evaluator());
  ASSERT_TRUE(part.ok()) << part.status();
  EXPECT_EQ(part->stop, MapStop::kBatches);
  EXPECT_EQ(part->batches, 5);
  ASSERT_LT(part->points.size(), full->points.size());

  FakeEngine second{s.regime};
  absl::StatusOr<MapResult> resumed = LearnMap(Options(0.02, 100000), part->points,
                                               second.Evaluator());
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ(resumed->stop, MapStop::kResolution);
  for (const auto& [at, n] : second.asked) {
    EXPECT_EQ(n, 1);
    EXPECT_EQ(first.asked.count(at), 0u) << "asked again: " << at.first << ", " << at.second;
  }
  // The mesh is a function of the points, so the resumed map goes on as
  // the whole one did: the same points, the same boundary.
  EXPECT_EQ(PointSet(*resumed), PointSet(*full));
  EXPECT_EQ(first.asked.size() + second.asked.size(), whole.asked.size());
  ASSERT_EQ(resumed->boundary.size(), full->boundary.size());
  for (size_t i = 0; i < full->boundary.size(); ++i) {
    ASSERT_EQ(resumed->boundary[i].vertices.size(), full->boundary[i].vertices.size());
    for (size_t k = 0; k < full->boundary[i].vertices.size(); ++k) {
      EXPECT_EQ(resumed->boundary[i].vertices[k].x, full->boundary[i].vertices[k].x);
      EXPECT_EQ(resumed->boundary[i].vertices[k].y, full->boundary[i].vertices[k].y);
    }
  }
}

TEST(MapTest, StoppedAtTheBudgetAndResumedWithMoreAddsNoPointTwice) {
  const Synthetic s = Circle();
  FakeEngine first{s.regime};
  absl::StatusOr<MapResult> part = LearnMap(Options(0.02, 120), {}, first.Evaluator());
  ASSERT_TRUE(part.ok()) << part.status();
  EXPECT_EQ(part->stop, MapStop::kBudget);
  EXPECT_LE(part->points.size(), 120u);
  EXPECT_GT(part->points.size(), 100u);  // stopped near the budget, not far before it

  FakeEngine second{s.regime};
  absl::StatusOr<MapResult> resumed =
      LearnMap(Options(0.02, 100000), part->points, second.Evaluator());
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ(resumed->stop, MapStop::kResolution);
  for (const auto& [at, n] : second.asked) {
    EXPECT_EQ(n, 1);
    EXPECT_EQ(first.asked.count(at), 0u);
  }
  EXPECT_EQ(resumed->points.size(), first.asked.size() + second.asked.size());
  for (const BoundaryLine& line : resumed->boundary) {
    for (const BoundaryVertex& v : line.vertices) {
      EXPECT_LE(DistanceToCurve(s, v.x, v.y), 0.02);
    }
  }
  // A resumed map with nothing left to do evaluates nothing.
  FakeEngine third{s.regime};
  absl::StatusOr<MapResult> again =
      LearnMap(Options(0.02, 100000), resumed->points, third.Evaluator());
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(third.calls, 0);
  EXPECT_EQ(again->evaluated, 0);
}

TEST(MapTest, KnownPointsOffTheLatticeAreLeftOutAndCounted) {
  FakeEngine engine{Line().regime};
  std::vector<MapPoint> known = {{0.5, 0.05, 2.0}, {0.5001234, 0.05, 2.0}, {9.0, 0.1, 0.0}};
  absl::StatusOr<MapResult> map = LearnMap(Options(0.05, 100000), known, engine.Evaluator());
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->off_lattice, 2);
  EXPECT_EQ(engine.asked.count({0.5, 0.05}), 0u);  // known, not asked again
}

TEST(MapTest, HolesAreAClassOfTheirOwn) {
  // Points right of x = 2 fail (a hole, as a SINGULAR point is): the map
  // draws the line between the regime and the holes too.
  FakeEngine engine{[](double x, double y) { return x < 1.2 ? 0.0 : 2.0; }};
  MapEvaluator holes = [&](const std::vector<MapPoint>& at)
      -> absl::StatusOr<std::vector<std::optional<double>>> {
    std::vector<std::optional<double>> out;
    for (const MapPoint& p : at) {
      out.push_back(p.x > 2.0 ? std::nullopt : std::optional<double>(engine.f(p.x, p.y)));
    }
    return out;
  };
  absl::StatusOr<MapResult> map = LearnMap(Options(0.02, 100000), {}, holes);
  ASSERT_TRUE(map.ok()) << map.status();
  ASSERT_EQ(map->boundary.size(), 2u);
  EXPECT_EQ(map->boundary[0].a, 0);
  EXPECT_EQ(map->boundary[0].b, 2);
  EXPECT_EQ(map->boundary[1].a, 2);
  EXPECT_TRUE(std::isnan(map->boundary[1].b));
  for (const BoundaryVertex& v : map->boundary[1].vertices) EXPECT_NEAR(v.x, 2.0, 0.01 + 1e-12);
}

TEST(MapTest, NumericMetricWithALevelTracesItsContour) {
  // f = distance from (1.5, 0.275): the level 0.16 is the circle above.
  const Synthetic s = Circle();
  MapOptions o = Options(0.02, 100000);
  o.metric = MapMetric::kNumeric;
  o.level = 0.16;
  FakeEngine engine{[](double x, double y) { return std::hypot(x - 1.5, y - 0.275); }};
  absl::StatusOr<MapResult> map = LearnMap(o, {}, engine.Evaluator());
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->stop, MapStop::kResolution);
  ASSERT_EQ(map->boundary.size(), 1u);
  EXPECT_TRUE(map->boundary[0].closed);
  // The crossing is the level's linear interpolation along an edge of at
  // most 0.01 x 0.01 half extents: within that of the true circle.
  for (const BoundaryVertex& v : map->boundary[0].vertices) {
    EXPECT_LE(DistanceToCurve(s, v.x, v.y), std::hypot(v.dx, v.dy) + 1e-6);
  }
}

TEST(MapTest, NumericLossPutsPointsWhereTheMetricBends) {
  // A steep step at x = 1.5 (width 0.02) and flat elsewhere: with a budget
  // of 400 the strip |x - 1.5| < 0.125 (1/8 of the map) gets most points.
  MapOptions o = Options(0.005, 400);
  o.metric = MapMetric::kNumeric;
  FakeEngine engine{[](double x, double) { return std::tanh((x - 1.5) / 0.02); }};
  absl::StatusOr<MapResult> map = LearnMap(o, {}, engine.Evaluator());
  ASSERT_TRUE(map.ok()) << map.status();
  EXPECT_EQ(map->stop, MapStop::kBudget);
  int near = 0, added = 0;
  for (size_t i = 0; i < map->points.size(); ++i) {
    if (!map->added[i]) continue;
    ++added;
    if (std::abs(map->points[i].x - 1.5) < 0.125) ++near;
  }
  EXPECT_GT(near * 2, added);
}

TEST(MapTest, BadOptionsAreRefusedBeforeAnyPointIsEvaluated) {
  struct Case {
    const char* what;
    std::function<void(MapOptions*)> spoil;
    const char* message;
  };
  const Case cases[] = {
      {"one value", [](MapOptions* o) { o->y.values = {0.1}; }, "axis rho has 1 value"},
      {"no values", [](MapOptions* o) { o->x.values.clear(); }, "axis r has 0 values"},
      {"unordered", [](MapOptions* o) { o->x.values = {1, 0.5}; }, "strictly increasing"},
      {"not finite", [](MapOptions* o) { o->x.values = {0.5, NAN}; }, "not finite"},
      {"budget", [](MapOptions* o) { o->budget = 53; }, "below the coarse grid's 54"},
      {"resolution 0", [](MapOptions* o) { o->x.resolution = 0; }, "resolution must be > 0"},
      {"resolution < 0", [](MapOptions* o) { o->y.resolution = -0.1; }, "resolution must be > 0"},
      {"resolution NaN", [](MapOptions* o) { o->y.resolution = NAN; }, "resolution must be > 0"},
      {"batch", [](MapOptions* o) { o->batch = 0; }, "batch must be >= 1"},
      {"level on regime", [](MapOptions* o) { o->level = 1.5; }, "level is for a numeric"},
  };
  for (const Case& c : cases) {
    MapOptions o = Options(0.02, 1000);
    c.spoil(&o);
    FakeEngine engine{Line().regime};
    absl::StatusOr<MapResult> map = LearnMap(o, {}, engine.Evaluator());
    ASSERT_FALSE(map.ok()) << c.what;
    EXPECT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument) << c.what;
    EXPECT_NE(map.status().message().find(c.message), std::string::npos)
        << c.what << ": " << map.status().message();
    EXPECT_EQ(engine.calls, 0) << c.what;
  }
}

TEST(MapTest, AnEvaluatorErrorStopsTheMap) {
  int calls = 0;
  FakeEngine engine{Line().regime};
  MapEvaluator inner = engine.Evaluator();
  MapEvaluator failing = [&](const std::vector<MapPoint>& at)
      -> absl::StatusOr<std::vector<std::optional<double>>> {
    if (++calls == 3) return absl::UnavailableError("coordinator gone");
    return inner(at);
  };
  absl::StatusOr<MapResult> map = LearnMap(Options(0.02, 1000), {}, failing);
  EXPECT_EQ(map.status().code(), absl::StatusCode::kUnavailable);
}

}  // namespace
}  // namespace clpsweep::client
