#include "engine/boxdim.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

BoxCountOptions Levels(int j_min, int j_max) {
  BoxCountOptions options;
  options.j_min = j_min;
  options.j_max = j_max;
  return options;
}

std::vector<int64_t> Counts(const BoxDimension& d) {
  std::vector<int64_t> out;
  for (const BoxCount& c : d.counts) out.push_back(c.count);
  return out;
}

// The least-squares slope of ln(counts) against j ln 2, computed independently
// of the library, for comparing against an expected count law.
double SlopeOf(int j_min, const std::vector<double>& counts) {
  const int levels = static_cast<int>(counts.size());
  double u_mean = 0;
  double v_mean = 0;
  for (int k = 0; k < levels; ++k) {
    u_mean += (j_min + k) * std::numbers::ln2;
    v_mean += std::log(counts[k]);
  }
  u_mean /= levels;
  v_mean /= levels;
  double suu = 0;
  double suv = 0;
  for (int k = 0; k < levels; ++k) {
    const double du = (j_min + k) * std::numbers::ln2 - u_mean;
    suu += du * du;
    suv += du * (std::log(counts[k]) - v_mean);
  }
  return suv / suu;
}

// ---------------------------------------------------------------------------
// An exact reference for polylines whose vertices lie on the lattice of
// spacing 2^-kLatticeBits (with both axes spanning [0, 1], so normalisation is
// the identity). It counts each level directly, with no bitmap and no
// coarse-from-fine reduction: along a segment the box is constant between the
// parameters where a coordinate crosses a multiple of the box side, so
// evaluating it exactly (in integers) at every such parameter and at the
// midpoint between consecutive ones finds every box holding a point of the
// segment, corners included.

constexpr int kLatticeBits = 14;
constexpr int64_t kLattice = int64_t{1} << kLatticeBits;

struct LatticePoint {
  int64_t x;
  int64_t y;
};

// A parameter t = num / den along a segment, den > 0, 0 <= t <= 1.
struct Param {
  int64_t num;
  int64_t den;
};

int64_t FloorDiv(int64_t a, int64_t b) {  // b > 0
  const int64_t q = a / b;
  return (a % b != 0 && a < 0) ? q - 1 : q;
}

int BoxAt(int64_t start, int64_t delta, Param t, int64_t side, int boxes) {
  const int64_t box = FloorDiv(start * t.den + delta * t.num, t.den * side);
  return static_cast<int>(std::min<int64_t>(box, boxes - 1));
}

int64_t ReferenceCount(const std::vector<LatticePoint>& v, int j) {
  const int64_t side = kLattice >> j;
  const int boxes = 1 << j;
  std::set<std::pair<int, int>> hit;
  for (size_t k = 0; k + 1 < v.size(); ++k) {
    const LatticePoint a = v[k];
    const LatticePoint b = v[k + 1];
    const int64_t dx = b.x - a.x;
    const int64_t dy = b.y - a.y;
    std::vector<Param> ts = {{0, 1}, {1, 1}};
    const auto add_crossings = [&](int64_t start, int64_t delta) {
      if (delta == 0) return;
      const int64_t lo = std::min(start, start + delta);
      const int64_t hi = std::max(start, start + delta);
      for (int64_t line = (lo + side - 1) / side * side; line <= hi; line += side) {
        Param t{line - start, delta};
        if (t.den < 0) t = {-t.num, -t.den};
        ts.push_back(t);
      }
    };
    add_crossings(a.x, dx);
    add_crossings(a.y, dy);
    const auto less = [](Param p, Param q) { return p.num * q.den < q.num * p.den; };
    const auto same = [](Param p, Param q) { return p.num * q.den == q.num * p.den; };
    std::sort(ts.begin(), ts.end(), less);
    ts.erase(std::unique(ts.begin(), ts.end(), same), ts.end());
    const auto mark = [&](Param t) {
      hit.insert({BoxAt(a.x, dx, t, side, boxes), BoxAt(a.y, dy, t, side, boxes)});
    };
    for (size_t m = 0; m < ts.size(); ++m) {
      mark(ts[m]);
      if (m + 1 < ts.size()) {
        const Param p = ts[m];
        const Param q = ts[m + 1];
        mark({p.num * q.den + q.num * p.den, 2 * p.den * q.den});
      }
    }
  }
  return static_cast<int64_t>(hit.size());
}

// A random lattice polyline from (0, 0) to (1, 1) mixing long and short
// steps, axis-parallel steps and vertices snapped to coarse grids, so that
// many segments run along grid lines or through grid corners.
std::vector<LatticePoint> RandomLatticePolyline(uint32_t seed, int vertices) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int64_t> coord(0, kLattice);
  std::uniform_int_distribution<int> kind(0, 5);
  std::uniform_int_distribution<int> snap_bits(kLatticeBits - 10, kLatticeBits - 1);
  std::uniform_int_distribution<int64_t> small(-40, 40);
  std::vector<LatticePoint> v = {{0, 0}};
  while (static_cast<int>(v.size()) < vertices - 1) {
    LatticePoint p = v.back();
    switch (kind(rng)) {
      case 0:  // Anywhere.
        p = {coord(rng), coord(rng)};
        break;
      case 1: {  // A vertex on a coarse grid: its corners are grid corners.
        const int64_t unit = int64_t{1} << snap_bits(rng);
        p = {coord(rng) / unit * unit, coord(rng) / unit * unit};
        break;
      }
      case 2:  // Horizontal.
        p.x = coord(rng);
        break;
      case 3:  // Vertical.
        p.y = coord(rng);
        break;
      case 4: {  // A diagonal through corners of every level.
        const int64_t d = small(rng) * (kLattice >> 6);
        p = {p.x + d, p.y + (d % 2 == 0 ? d : -d)};
        break;
      }
      default:  // A short step.
        p = {p.x + small(rng), p.y + small(rng)};
        break;
    }
    p.x = std::clamp<int64_t>(p.x, 0, kLattice);
    p.y = std::clamp<int64_t>(p.y, 0, kLattice);
    v.push_back(p);
  }
  v.push_back({kLattice, kLattice});
  return v;
}

void ToDoubles(const std::vector<LatticePoint>& v, std::vector<double>& x, std::vector<double>& y) {
  x.clear();
  y.clear();
  for (const LatticePoint& p : v) {
    x.push_back(static_cast<double>(p.x) / kLattice);
    y.push_back(static_cast<double>(p.y) / kLattice);
  }
}

// ---------------------------------------------------------------------------

TEST(BoxCountOptionsTest, DefaultsAreValid) {
  EXPECT_TRUE(ValidateBoxCountOptions(BoxCountOptions{}).ok());
  EXPECT_EQ(BoxCountOptions{}.j_min, 2);
  EXPECT_EQ(BoxCountOptions{}.j_max, 10);
  EXPECT_TRUE(ValidateBoxCountOptions(Levels(1, 12)).ok());
  EXPECT_TRUE(ValidateBoxCountOptions(Levels(1, 2)).ok());
}

TEST(BoxCountOptionsTest, RejectsBadLevels) {
  for (const BoxCountOptions& bad :
       {Levels(0, 10), Levels(-1, 10), Levels(2, 13), Levels(5, 5), Levels(6, 5)}) {
    const absl::Status s = ValidateBoxCountOptions(bad);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << bad.j_min << " " << bad.j_max;
  }
  EXPECT_TRUE(absl::StrContains(ValidateBoxCountOptions(Levels(0, 10)).message(), "j_min"));
  EXPECT_TRUE(absl::StrContains(ValidateBoxCountOptions(Levels(2, 13)).message(), "j_max"));
  EXPECT_TRUE(absl::StrContains(ValidateBoxCountOptions(Levels(5, 5)).message(), "two levels"));
}

TEST(BoxCountingDimensionTest, DiagonalCountsTwoToTheJ) {
  // Through every grid corner, moving +x +y: the off-diagonal boxes hold no
  // point of the segment under the half-open rule. Reversed, -x -y, the same.
  const std::vector<double> up = {0, 1};
  const std::vector<double> down = {1, 0};
  for (const auto& x : {up, down}) {
    absl::StatusOr<BoxDimension> d =
        BoxCountingDimension(x, x, BoxGeometry::kPolyline, Levels(1, 12));
    ASSERT_TRUE(d.ok()) << d.status();
    ASSERT_EQ(d->counts.size(), 12u);
    for (const BoxCount& c : d->counts) {
      EXPECT_EQ(c.count, int64_t{1} << c.j) << "j = " << c.j;
      EXPECT_EQ(c.eps, std::ldexp(1.0, -c.j));
    }
    EXPECT_EQ(d->dim, 1.0);
    EXPECT_NEAR(d->r2, 1.0, 1e-15);
  }
}

TEST(BoxCountingDimensionTest, AntiDiagonalKeepsTheCornerBoxes) {
  // Moving +x -y through a corner, the box (new x, current y) holds the corner
  // itself, so each of the 2^j - 1 interior corners adds one box.
  const std::vector<double> x = {0, 1};
  const std::vector<double> y = {1, 0};
  for (bool reverse : {false, true}) {
    std::vector<double> xs = x;
    std::vector<double> ys = y;
    if (reverse) {
      std::reverse(xs.begin(), xs.end());
      std::reverse(ys.begin(), ys.end());
    }
    absl::StatusOr<BoxDimension> d =
        BoxCountingDimension(xs, ys, BoxGeometry::kPolyline, Levels(1, 12));
    ASSERT_TRUE(d.ok()) << d.status();
    for (const BoxCount& c : d->counts) {
      EXPECT_EQ(c.count, (int64_t{2} << c.j) - 1) << "j = " << c.j << " reverse " << reverse;
    }
  }
}

TEST(BoxCountingDimensionTest, MixedDirectionCornerAtAnInteriorPoint) {
  // The V (0,0) -> (0.5,1) -> (1,0) on the 4 x 4 grid (worked by hand):
  //   first leg, slope 2, +x +y through corner (1,2): boxes (0,0) (0,1) (1,2)
  //     (1,3) (2,3), no off-diagonal box at the corner;
  //   second leg, +x -y through corner (3,2): boxes (2,3) (2,2) (3,2) (3,1)
  //     (3,0), where (3,2) holds the corner.
  // 9 distinct boxes at j = 2; on the 2 x 2 grid all 4.
  std::vector<double> x = {0, 0.5, 1};
  std::vector<double> y = {0, 1, 0};
  absl::StatusOr<BoxDimension> d = BoxCountingDimension(x, y, BoxGeometry::kPolyline, Levels(1, 2));
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(Counts(*d), (std::vector<int64_t>{4, 9}));
  // Reversed, the corners are passed -x +y and -x -y: the same boxes.
  std::reverse(x.begin(), x.end());
  std::reverse(y.begin(), y.end());
  d = BoxCountingDimension(x, y, BoxGeometry::kPolyline, Levels(1, 2));
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(Counts(*d), (std::vector<int64_t>{4, 9}));
}

TEST(BoxCountingDimensionTest, PassingAnUlpBelowACornerIsNotPassingThroughIt) {
  // (0,1) -> (0,1-d) -> (1,0) -> (1,0.25) on the 4 x 4 grid, d = 2^-53 (the
  // ulp below 1). In grid units the long leg runs from (0, 4 - 4d) to (4, 0),
  // 4d below the corner (3, 1) at x = 3, so it enters (2, 0) before (3, 0) and
  // never touches (3, 1); the last leg adds (3, 1): 8 boxes. Through the
  // corner (d = 0) the long leg holds (3, 1) itself: 7 boxes. Rounded double
  // arithmetic gets the first case wrong: both products in the orientation
  // test at (3, 1) round to -12 + 2^-49, a false tie.
  const std::vector<double> x = {0, 0, 1, 1};
  const double below_one = 1 - std::ldexp(1.0, -53);
  absl::StatusOr<BoxDimension> d =
      BoxCountingDimension(x, {1, below_one, 0, 0.25}, BoxGeometry::kPolyline, Levels(1, 2));
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(Counts(*d), (std::vector<int64_t>{3, 8}));
  d = BoxCountingDimension(x, {1, 1, 0, 0.25}, BoxGeometry::kPolyline, Levels(1, 2));
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(Counts(*d), (std::vector<int64_t>{3, 7}));
}

TEST(BoxCountingDimensionTest, SegmentsOnGridLinesCountTheUpperBoxes) {
  // (0,0) -> (0,0.5) -> (1,0.5) -> (1,1): the horizontal leg lies on the line
  // y = 0.5, which belongs to the upper row, and the last leg lies on x = 1,
  // which belongs to the last column. Rows 0 .. n/2 of column 0, all of row
  // n/2, rows n/2 .. n-1 of column n-1: 2n - 1 boxes with n = 2^j.
  const std::vector<double> x = {0, 0, 1, 1};
  const std::vector<double> y = {0, 0.5, 0.5, 1};
  absl::StatusOr<BoxDimension> d =
      BoxCountingDimension(x, y, BoxGeometry::kPolyline, Levels(1, 12));
  ASSERT_TRUE(d.ok()) << d.status();
  for (const BoxCount& c : d->counts) {
    EXPECT_EQ(c.count, (int64_t{2} << c.j) - 1) << "j = " << c.j;
  }
}

TEST(BoxCountingDimensionTest, DenseCircleHasDimensionNearOne) {
  // A circle inscribed in the unit square, as a polyline of 2^16 chords.
  //
  // Exact count: with n = 2^j, the circle has radius n/2 boxes about a grid
  // corner, and (x - n/2)^2 + (y - n/2)^2 = (n/2)^2 has only the four axis
  // points as integer solutions when n/2 is a power of 2, so the circle
  // passes through no interior grid corner. Walking the four quadrant arcs
  // (each monotone) and removing the boxes they share gives 4n - 4 boxes.
  // The polygon agrees: its chords sag by R (1 - cos(pi / M)) ~ 6e-10 in
  // normalised units, ~6e-7 boxes at j = 10, while a grid corner not on the
  // circle is at least ~1 / (2 * 512) ~ 1e-3 boxes from it at that level.
  //
  // Tolerance: ln(4n - 4) = ln 4 + j ln 2 + ln(1 - 2^-j), so the fitted slope
  // over j = 2..10 is 1 plus the slope of ln(1 - 2^-j) / ln 2, a finite-size
  // bias of 0.0406 (it vanishes only as j_min grows). The test pins the slope
  // of the exact law to 1e-12 and the distance from 1 to that bias plus 0.005.
  constexpr int kChords = 1 << 16;
  std::vector<double> x(kChords + 1);
  std::vector<double> y(kChords + 1);
  for (int k = 0; k <= kChords; ++k) {
    const double theta = 2 * std::numbers::pi * k / kChords;
    x[k] = 0.5 + 0.5 * std::cos(theta);
    y[k] = 0.5 + 0.5 * std::sin(theta);
  }
  absl::StatusOr<BoxDimension> d = BoxCountingDimension(x, y, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(d.ok()) << d.status();
  std::vector<double> law;
  for (const BoxCount& c : d->counts) {
    EXPECT_EQ(c.count, 4 * (int64_t{1} << c.j) - 4) << "j = " << c.j;
    law.push_back(4.0 * std::ldexp(1.0, c.j) - 4);
  }
  EXPECT_NEAR(d->dim, SlopeOf(2, law), 1e-12);
  EXPECT_NEAR(d->dim, 1.0, 0.0406 + 0.005);
  EXPECT_GT(d->r2, 0.999);
}

// The slope's standard error by the textbook's raw-sum formulas, on the
// circle's exact counts 4 2^j - 4: b = (n Suv - Su Sv) / (n Suu - Su^2),
// a = (Sv - b Su) / n, SE = sqrt(sum (v - a - b u)^2 / (n - 2) /
// (Suu - Su^2 / n)), with u = ln 2^j and v = ln N. Then two levels have no
// standard error, and an exact power law has none to rounding.
TEST(BoxCountingDimensionTest, SlopeStandardErrorMatchesAHandComputation) {
  constexpr int kChords = 1 << 14;
  std::vector<double> x(kChords + 1), y(kChords + 1);
  for (int k = 0; k <= kChords; ++k) {
    const double theta = 2 * std::numbers::pi * k / kChords;
    x[k] = 0.5 + 0.5 * std::cos(theta);
    y[k] = 0.5 + 0.5 * std::sin(theta);
  }
  absl::StatusOr<BoxDimension> d = BoxCountingDimension(x, y, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(d.ok());
  double su = 0, sv = 0, suu = 0, suv = 0;
  const double n = static_cast<double>(d->counts.size());
  for (const BoxCount& c : d->counts) {
    ASSERT_EQ(c.count, 4 * (int64_t{1} << c.j) - 4);
    const double u = c.j * std::numbers::ln2, v = std::log(4.0 * std::ldexp(1.0, c.j) - 4);
    su += u;
    sv += v;
    suu += u * u;
    suv += u * v;
  }
  const double b = (n * suv - su * sv) / (n * suu - su * su);
  const double a = (sv - b * su) / n;
  double ss = 0;
  for (const BoxCount& c : d->counts) {
    const double e = std::log(4.0 * std::ldexp(1.0, c.j) - 4) - a - b * c.j * std::numbers::ln2;
    ss += e * e;
  }
  const double se = std::sqrt(ss / (n - 2) / (suu - su * su / n));
  ASSERT_TRUE(d->stderr_dim);
  EXPECT_NEAR(*d->stderr_dim, se, 1e-6 * se);
  EXPECT_GT(se, 1e-3);  // the finite-size curvature of ln(1 - 2^-j)

  absl::StatusOr<BoxDimension> two = BoxCountingDimension(x, y, BoxGeometry::kPolyline, {2, 3});
  ASSERT_TRUE(two.ok());
  EXPECT_FALSE(two->stderr_dim);
  // The diagonal counts exactly 2^j boxes: a straight line in log-log, up to
  // the rounding of the logarithms.
  const std::vector<double> diagonal = {0.0, 1.0};
  absl::StatusOr<BoxDimension> line =
      BoxCountingDimension(diagonal, diagonal, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(line.ok() && line->stderr_dim);
  EXPECT_LT(*line->stderr_dim, 1e-15);
}

TEST(BoxCountingDimensionTest, FilledSquareCountsFourToTheJ) {
  // A boustrophedon over 1024 rows at y = k / 1023: row k lies in box row k
  // of the 1024 x 1024 grid (1024 k / 1023 is in [k, k + 1), and 1 is in the
  // last row), so every box at j = 10 is hit, and hence every box above.
  constexpr int kRows = 1024;
  std::vector<double> x;
  std::vector<double> y;
  for (int k = 0; k < kRows; ++k) {
    const double row = static_cast<double>(k) / (kRows - 1);
    x.push_back(k % 2 == 0 ? 0 : 1);
    y.push_back(row);
    x.push_back(k % 2 == 0 ? 1 : 0);
    y.push_back(row);
  }
  absl::StatusOr<BoxDimension> line = BoxCountingDimension(x, y, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(line.ok()) << line.status();
  for (const BoxCount& c : line->counts) EXPECT_EQ(c.count, int64_t{1} << (2 * c.j));
  EXPECT_NEAR(line->dim, 2.0, 1e-14);
  EXPECT_NEAR(line->r2, 1.0, 1e-14);

  // The same square as a dense lattice of points.
  x.clear();
  y.clear();
  for (int i = 0; i < kRows; ++i) {
    for (int k = 0; k < kRows; ++k) {
      x.push_back(static_cast<double>(i) / (kRows - 1));
      y.push_back(static_cast<double>(k) / (kRows - 1));
    }
  }
  absl::StatusOr<BoxDimension> points = BoxCountingDimension(x, y, BoxGeometry::kPoints, {});
  ASSERT_TRUE(points.ok()) << points.status();
  EXPECT_EQ(Counts(*points), Counts(*line));
  EXPECT_NEAR(points->dim, 2.0, 1e-14);
}

TEST(BoxCountingDimensionTest, SierpinskiTriangleHasDimensionLog3OverLog2) {
  // The cells (x, y) with x & y == 0 of the 4096 x 4096 grid, at their lower
  // left corners x / 4096, plus (1, 0) and (0, 1) so that each axis spans
  // exactly [0, 1] and normalisation is the identity. At level j a box (X, Y)
  // holds a point exactly when X & Y == 0 (the top j bits), 3^j boxes; the two
  // extra points fall in boxes (2^j - 1, 0) and (0, 2^j - 1), already counted.
  constexpr int kSide = 4096;
  std::vector<double> x;
  std::vector<double> y;
  for (int i = 0; i < kSide; ++i) {
    for (int k = 0; k < kSide; ++k) {
      if ((i & k) != 0) continue;
      x.push_back(static_cast<double>(i) / kSide);
      y.push_back(static_cast<double>(k) / kSide);
    }
  }
  x.push_back(1);
  y.push_back(0);
  x.push_back(0);
  y.push_back(1);
  absl::StatusOr<BoxDimension> d = BoxCountingDimension(x, y, BoxGeometry::kPoints, Levels(1, 12));
  ASSERT_TRUE(d.ok()) << d.status();
  int64_t power = 1;
  for (const BoxCount& c : d->counts) {
    power *= 3;
    EXPECT_EQ(c.count, power) << "j = " << c.j;
  }
  EXPECT_NEAR(d->dim, std::log(3.0) / std::log(2.0), 1e-12);
  EXPECT_NEAR(d->r2, 1.0, 1e-12);
}

TEST(BoxCountingDimensionTest, PointsCountOnlyTheirBoxesPolylinesTheWayBetween) {
  const std::vector<double> x = {0, 1};
  const std::vector<double> y = {0, 0.25};
  absl::StatusOr<BoxDimension> points = BoxCountingDimension(x, y, BoxGeometry::kPoints, {});
  absl::StatusOr<BoxDimension> line = BoxCountingDimension(x, y, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_TRUE(line.ok()) << line.status();
  for (size_t k = 0; k < points->counts.size(); ++k) {
    EXPECT_EQ(points->counts[k].count, 2);
    // Normalised, the segment is the diagonal of the unit square.
    EXPECT_EQ(line->counts[k].count, int64_t{1} << line->counts[k].j);
  }
  EXPECT_EQ(points->dim, 0.0);
  EXPECT_EQ(points->r2, 1.0);
  EXPECT_EQ(line->dim, 1.0);
}

TEST(BoxCountingDimensionTest, ValueOneFallsInTheLastBox) {
  // (0,0), (1,1) and (1,0) are three boxes at every level, not more.
  const std::vector<double> x = {0, 1, 1};
  const std::vector<double> y = {0, 1, 0};
  absl::StatusOr<BoxDimension> d = BoxCountingDimension(x, y, BoxGeometry::kPoints, Levels(1, 12));
  ASSERT_TRUE(d.ok()) << d.status();
  for (const BoxCount& c : d->counts) EXPECT_EQ(c.count, 3);
}

TEST(BoxCountingDimensionTest, DegenerateInputs) {
  // One point: one box at every level, a slope of 0 and an exact fit.
  const std::vector<double> one = {0.3};
  absl::StatusOr<BoxDimension> d = BoxCountingDimension(one, one, BoxGeometry::kPoints, {});
  ASSERT_TRUE(d.ok()) << d.status();
  for (const BoxCount& c : d->counts) EXPECT_EQ(c.count, 1);
  EXPECT_EQ(d->dim, 0.0);
  EXPECT_EQ(d->r2, 1.0);

  // A constant axis (range below 1e-12) maps to 0: the curve is the other
  // axis alone, a segment along the bottom row.
  const std::vector<double> x = {-2, 5, 1};
  const std::vector<double> y = {7, 7 + 1e-13, 7};
  d = BoxCountingDimension(x, y, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(d.ok()) << d.status();
  for (const BoxCount& c : d->counts) EXPECT_EQ(c.count, int64_t{1} << c.j);
  EXPECT_EQ(d->dim, 1.0);

  // A range too large to subtract still normalises.
  const double big = std::numeric_limits<double>::max();
  const std::vector<double> wide = {-big, big};
  d = BoxCountingDimension(wide, wide, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(d.ok()) << d.status();
  for (const BoxCount& c : d->counts) EXPECT_EQ(c.count, int64_t{1} << c.j);
}

TEST(BoxCountingDimensionTest, PolylinesLongerThanABlockOfGridCoordinatesCountExactly) {
  // The counter maps samples to the grid 2,048 at a time; the segments that
  // join one block to the next must count like any other.
  std::vector<double> x;
  std::vector<double> y;
  BoxCounter counter;
  for (uint32_t seed : {101u, 102u}) {
    const std::vector<LatticePoint> v = RandomLatticePolyline(seed, 5000);
    ToDoubles(v, x, y);
    absl::StatusOr<BoxDimension> d = counter.Count(x, y, BoxGeometry::kPolyline, Levels(3, 9));
    ASSERT_TRUE(d.ok()) << d.status();
    for (const BoxCount& c : d->counts) {
      EXPECT_EQ(c.count, ReferenceCount(v, c.j)) << "seed " << seed << " j " << c.j;
    }
  }
}

TEST(BoxCountingDimensionTest, LevelsMatchAnExactDirectCountOnRandomPolylines) {
  // The bitmap is traced once at j_max and reduced; the reference counts each
  // level on its own. Lattice vertices make segments along grid lines and
  // through corners common, where an inexact traversal would differ.
  std::vector<double> x;
  std::vector<double> y;
  BoxCounter counter;
  for (uint32_t seed = 1; seed <= 12; ++seed) {
    const std::vector<LatticePoint> v = RandomLatticePolyline(seed, 60);
    ToDoubles(v, x, y);
    for (const BoxCountOptions& options : {Levels(1, 12), Levels(3, 9)}) {
      absl::StatusOr<BoxDimension> d = counter.Count(x, y, BoxGeometry::kPolyline, options);
      ASSERT_TRUE(d.ok()) << d.status();
      for (const BoxCount& c : d->counts) {
        EXPECT_EQ(c.count, ReferenceCount(v, c.j)) << "seed " << seed << " j " << c.j;
      }
    }
  }
}

TEST(BoxCountingDimensionTest, DirectionDoesNotMatter) {
  // Whether a box holds a point of a segment is a property of the set, so a
  // reversed polyline must give the same counts, corners included.
  std::vector<double> x;
  std::vector<double> y;
  for (uint32_t seed = 100; seed < 110; ++seed) {
    ToDoubles(RandomLatticePolyline(seed, 200), x, y);
    absl::StatusOr<BoxDimension> forward =
        BoxCountingDimension(x, y, BoxGeometry::kPolyline, Levels(1, 12));
    std::reverse(x.begin(), x.end());
    std::reverse(y.begin(), y.end());
    absl::StatusOr<BoxDimension> backward =
        BoxCountingDimension(x, y, BoxGeometry::kPolyline, Levels(1, 12));
    ASSERT_TRUE(forward.ok() && backward.ok());
    EXPECT_EQ(Counts(*forward), Counts(*backward)) << "seed " << seed;
  }
}

// A random walk with smooth and jumpy steps, in general position.
void RandomCurve(uint32_t seed, int samples, std::vector<double>& x, std::vector<double>& y) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> step(0.0, 0.01);
  x.assign(1, 0.0);
  y.assign(1, 0.0);
  for (int k = 1; k < samples; ++k) {
    x.push_back(x.back() + step(rng));
    y.push_back(y.back() + (k % 97 == 0 ? 20 : 1) * step(rng));
  }
}

TEST(BoxCountingDimensionTest, InvariantUnderAffineRescaling) {
  // Exactly: lattice values scaled by a power of two and shifted by a small
  // integer stay exact, so the normalised values, and every bit of the
  // result, are the same.
  std::vector<double> x;
  std::vector<double> y;
  ToDoubles(RandomLatticePolyline(7, 300), x, y);
  absl::StatusOr<BoxDimension> base = BoxCountingDimension(x, y, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(base.ok());
  std::vector<double> xs(x.size());
  std::vector<double> ys(y.size());
  for (size_t k = 0; k < x.size(); ++k) {
    xs[k] = 8 * x[k] - 3;
    ys[k] = 0.25 * y[k] + 1;
  }
  absl::StatusOr<BoxDimension> scaled = BoxCountingDimension(xs, ys, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(scaled.ok());
  EXPECT_EQ(Counts(*scaled), Counts(*base));
  EXPECT_EQ(scaled->dim, base->dim);
  EXPECT_EQ(scaled->r2, base->r2);

  // Generic scales round the normalised values by an ulp or so; a box can
  // change only where the curve passes within that of a grid corner, which a
  // curve in general position does not.
  RandomCurve(11, 20000, x, y);
  base = BoxCountingDimension(x, y, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(base.ok());
  xs.resize(x.size());
  ys.resize(y.size());
  for (size_t k = 0; k < x.size(); ++k) {
    xs[k] = 3.7 * x[k] - 12.1;
    ys[k] = 1e-3 * y[k] + 5e3;
  }
  scaled = BoxCountingDimension(xs, ys, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(scaled.ok());
  EXPECT_EQ(Counts(*scaled), Counts(*base));
  EXPECT_NEAR(scaled->dim, base->dim, 1e-15);
}

TEST(BoxCounterTest, ReuseGivesTheSameResultAsAFreshCounter) {
  std::vector<double> big_x;
  std::vector<double> big_y;
  RandomCurve(3, 50000, big_x, big_y);
  std::vector<double> x;
  std::vector<double> y;
  RandomCurve(4, 500, x, y);
  BoxCounter counter;
  ASSERT_TRUE(counter.Count(big_x, big_y, BoxGeometry::kPolyline, Levels(1, 12)).ok());
  for (const BoxCountOptions& options : {Levels(1, 3), Levels(2, 10), Levels(4, 12)}) {
    for (BoxGeometry geometry : {BoxGeometry::kPolyline, BoxGeometry::kPoints}) {
      absl::StatusOr<BoxDimension> reused = counter.Count(x, y, geometry, options);
      absl::StatusOr<BoxDimension> fresh = BoxCountingDimension(x, y, geometry, options);
      ASSERT_TRUE(reused.ok() && fresh.ok());
      EXPECT_EQ(Counts(*reused), Counts(*fresh));
      EXPECT_EQ(reused->dim, fresh->dim);
      EXPECT_EQ(reused->r2, fresh->r2);
    }
  }
}

// Count against boxdim_internal::CountWithScalarBoxes, the counter as it
// found each sample's box before it found a block's at once: every count and
// every bit of the fit must agree.
void ExpectSameAsScalarBoxes(BoxCounter& counter, const std::vector<double>& x,
                             const std::vector<double>& y, BoxGeometry geometry,
                             const BoxCountOptions& options, const std::string& what) {
  absl::StatusOr<BoxDimension> block = counter.Count(x, y, geometry, options);
  absl::StatusOr<BoxDimension> scalar =
      boxdim_internal::CountWithScalarBoxes(x, y, geometry, options);
  ASSERT_TRUE(block.ok() && scalar.ok()) << what;
  EXPECT_EQ(Counts(*block), Counts(*scalar)) << what;
  EXPECT_EQ(std::bit_cast<uint64_t>(block->dim), std::bit_cast<uint64_t>(scalar->dim)) << what;
  EXPECT_EQ(std::bit_cast<uint64_t>(block->r2), std::bit_cast<uint64_t>(scalar->r2)) << what;
}

TEST(BoxCounterTest, BlockBoxesMatchBoxesFoundOneAtATime) {
  BoxCounter counter;
  std::vector<double> x;
  std::vector<double> y;
  const BoxGeometry geometries[] = {BoxGeometry::kPolyline, BoxGeometry::kPoints};
  const BoxCountOptions levels[] = {Levels(1, 2), Levels(2, 10), Levels(3, 9), Levels(1, 12)};
  // Random walks in general position, of lengths on both sides of a block
  // (2,048 samples) and of a pair of boxes found together.
  for (int samples : {2, 3, 4, 5, 2047, 2048, 2049, 4097, 30001}) {
    RandomCurve(static_cast<uint32_t>(samples), samples, x, y);
    for (BoxGeometry geometry : geometries) {
      for (const BoxCountOptions& options : levels) {
        ExpectSameAsScalarBoxes(counter, x, y, geometry, options,
                                absl::StrCat("walk of ", samples, " j_max ", options.j_max));
      }
    }
  }
  // Lattice polylines: vertices on grid lines and corners, the value 1 (the
  // last box's upper edge) at both ends.
  for (uint32_t seed = 200; seed < 206; ++seed) {
    ToDoubles(RandomLatticePolyline(seed, 3000), x, y);
    for (BoxGeometry geometry : geometries) {
      for (const BoxCountOptions& options : levels) {
        ExpectSameAsScalarBoxes(counter, x, y, geometry, options,
                                absl::StrCat("lattice seed ", seed, " j_max ", options.j_max));
      }
    }
  }
  // Steps of every size from a fraction of the finest box to the whole
  // range, and a constant axis (every sample in column 0).
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  x.clear();
  y.clear();
  for (int k = 0; k < 20000; ++k) {
    const double scale = std::ldexp(1.0, -static_cast<int>(unit(rng) * 16));
    x.push_back(k == 0 ? 0.0 : std::clamp(x.back() + scale * (unit(rng) - 0.5), 0.0, 1.0));
    y.push_back(k == 0 ? 1.0 : std::clamp(y.back() + scale * (unit(rng) - 0.5), 0.0, 1.0));
  }
  ExpectSameAsScalarBoxes(counter, x, y, BoxGeometry::kPolyline, Levels(2, 12), "mixed steps");
  const std::vector<double> constant(x.size(), 0.25);
  ExpectSameAsScalarBoxes(counter, constant, y, BoxGeometry::kPolyline, {}, "constant x");
}

TEST(BoxCountingDimensionTest, DeterministicBitForBit) {
  std::vector<double> x;
  std::vector<double> y;
  RandomCurve(5, 100000, x, y);
  absl::StatusOr<BoxDimension> a = BoxCountingDimension(x, y, BoxGeometry::kPolyline, {});
  absl::StatusOr<BoxDimension> b = BoxCountingDimension(x, y, BoxGeometry::kPolyline, {});
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(Counts(*a), Counts(*b));
  EXPECT_EQ(std::bit_cast<uint64_t>(a->dim), std::bit_cast<uint64_t>(b->dim));
  EXPECT_EQ(std::bit_cast<uint64_t>(a->r2), std::bit_cast<uint64_t>(b->r2));
}

TEST(BoxCountingDimensionTest, RejectsBadInput) {
  const std::vector<double> two = {0, 1};
  const std::vector<double> three = {0, 1, 2};
  const std::vector<double> one = {0};
  const std::vector<double> none;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<double> with_nan = {0, nan, 1};
  const std::vector<double> with_inf = {0, 1, -inf};

  struct Case {
    absl::Span<const double> x;
    absl::Span<const double> y;
    BoxGeometry geometry;
    BoxCountOptions options;
    const char* message;
  };
  const Case cases[] = {
      {two, three, BoxGeometry::kPolyline, {}, "samples but y has"},
      {none, none, BoxGeometry::kPoints, {}, "needs at least 1"},
      {one, one, BoxGeometry::kPolyline, {}, "needs at least 2"},
      {with_nan, three, BoxGeometry::kPolyline, {}, "x[1]"},
      {three, with_inf, BoxGeometry::kPoints, {}, "y[2]"},
      {two, two, static_cast<BoxGeometry>(7), {}, "geometry"},
      {two, two, BoxGeometry::kPolyline, Levels(0, 4), "j_min"},
      {two, two, BoxGeometry::kPolyline, Levels(2, 13), "j_max"},
  };
  BoxCounter counter;
  for (const Case& c : cases) {
    absl::StatusOr<BoxDimension> d = BoxCountingDimension(c.x, c.y, c.geometry, c.options);
    ASSERT_FALSE(d.ok()) << c.message;
    EXPECT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument) << c.message;
    EXPECT_TRUE(absl::StrContains(d.status().message(), c.message)) << d.status();
    EXPECT_EQ(counter.Count(c.x, c.y, c.geometry, c.options).status(), d.status());
  }
}

}  // namespace
}  // namespace clpsweep::engine
