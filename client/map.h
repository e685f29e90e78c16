// Regime maps: where a metric changes over two axes of a sweep, learned with
// few points.
//
// A map starts from a coarse grid over its two axes (each cell split into
// two right triangles along one diagonal) and refines the triangles that say
// most about the boundary, by newest-vertex bisection: a triangle is split
// at the midpoint of its longest edge (in the grid's own coordinates, where a
// cell is a unit square), its neighbour across that edge with it, and the
// neighbour's neighbour first where the neighbour's longest edge is another
// (so the mesh never has a hanging vertex). Every point is therefore on a
// dyadic lattice of the coarse cells, and the mesh is a function of the set
// of points alone: a map stopped at any batch and started again from the
// points stored rebuilds the same mesh and goes on as if never stopped,
// adding no point twice.
//
// Which triangles are split:
//   regime   a triangle whose corners disagree (two values differ; a hole,
//            a point with no value, is a class of its own) while an edge
//            the boundary crosses (between corners of different classes) is
//            longer than the resolution along either axis (its half extents
//            are the uncertainty of the boundary's vertex on it: an edge
//            whose ends agree locates nothing, however long), and one edge-ring
//            around it (triangles sharing an edge with such a triangle, while
//            they are larger than ring_factor times the resolution: the
//            boundary may cross an edge twice and leave both corners agreeing,
//            and the ring finds such a bulge as the boundary's triangles
//            shrink). The larger (relative to the resolution) first.
//   numeric with a level: as the regime, the classes being below and at or
//            above the level.
//   numeric  python-adaptive's Learner2D loss: the deviation of the
//            neighbours' values from the triangle's linear interpolation
//            (over the range of the values) times the square root of its area,
//            plus 0.3 times its area (areas over the whole map, so 1 is the
//            map). Every triangle has a loss, so such a map runs to its budget
//            or until every triangle is within the resolution.
// A triangle no larger than the resolution along either axis is never split,
// nor a boundary triangle whose crossed edges are within it.
// The map stops when no triangle is left to split (the resolution is
// reached), when the next split would pass the budget, or after max_batches.
//
// The boundary: for each pair of classes (regimes, or below/above the
// level), polylines through the crossings on the edges whose ends are of the
// two classes (the edge's midpoint for a regime, the level's linear
// interpolation for a number), joined across triangles; three classes in
// one triangle meet at its centroid. Each vertex carries the half extents of
// the edge it lies on (the true crossing is somewhere on that edge): once the
// resolution is reached they are at most half the resolution along each
// axis.
//
// Pure: no RPC, store or clock; the points are computed by the evaluator
// passed in. Thread-compatible.
#ifndef CLPSWEEP_CLIENT_MAP_H_
#define CLPSWEEP_CLIENT_MAP_H_

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace clpsweep::client {

struct MapAxis {
  std::string name;            // for messages and output ("r")
  std::vector<double> values;  // the coarse grid: >= 2, finite, strictly increasing
  double resolution = 0;       // > 0, in the axis's units
};

enum class MapMetric {
  kRegime,   // a class per distinct value (the surface's regime: 0, 1, 2)
  kNumeric,  // a number (dim_c, drift, ...)
};

struct MapOptions {
  MapAxis x, y;
  MapMetric metric = MapMetric::kRegime;
  std::optional<double> level;  // numeric only: the contour drawn as the boundary
  int64_t budget = 0;           // lattice points of the map at most, the coarse grid's included
  int batch = 8;                // new points per evaluation at most, >= 1
  int max_batches = 0;          // > 0: stop after this many batches of refinement (a pause)
  double ring_factor = 4;       // regime: the ring is split while larger than this x resolution
};

struct MapPoint {
  double x = 0, y = 0;
  std::optional<double> value;  // empty: a hole (not OK, or the metric absent)
};

// The values at `at`, in order (a hole where the point has none). An error
// stops the map; the points evaluated before it stay wherever the evaluator
// keeps them, and a later map resumes from them.
using MapEvaluator =
    std::function<absl::StatusOr<std::vector<std::optional<double>>>(const std::vector<MapPoint>& at)>;

struct BoundaryVertex {
  double x = 0, y = 0;
  double dx = 0, dy = 0;  // the uncertainty: half the extents of the edge it lies on
};

struct BoundaryLine {
  // The classes either side: the regimes' values, or 0 (below the level)
  // and 1 (at or above); a hole's class is NaN, ordered last.
  double a = 0, b = 0;
  std::vector<BoundaryVertex> vertices;
  bool closed = false;  // a loop: the last vertex joins the first
  double max_dx = 0, max_dy = 0;
};

enum class MapStop {
  kResolution,  // nothing left to split
  kBudget,      // the next split would pass the budget
  kBatches,     // max_batches ran
};

struct MapResult {
  // Every lattice point of the map, the coarse grid's first; `added` marks
  // those this call evaluated.
  std::vector<MapPoint> points;
  std::vector<bool> added;
  std::vector<std::array<int, 3>> triangles;  // into points
  std::vector<BoundaryLine> boundary;
  int64_t evaluated = 0;    // points this call evaluated
  int batches = 0;          // evaluations this call made
  int64_t off_lattice = 0;  // known points not on the map's lattice (left out)
  MapStop stop = MapStop::kResolution;
};

// INVALID_ARGUMENT naming the first problem: an axis with fewer than 2
// values, one not finite or not increasing, a resolution that is not > 0, a
// budget below the coarse grid's points, a batch < 1, max_batches < 0, a
// ring_factor < 1, or a level that is not finite or given with kRegime.
absl::Status ValidateMapOptions(const MapOptions& options);

// Learns the map. `known` are points computed before (a resumed map, or the
// sweep's own grid): those on the map's lattice (each coordinate within a
// relative 1e-9 of a lattice value) are never evaluated again. The
// evaluator is called with batches of new points only, each point once;
// nothing is evaluated when the options are invalid.
absl::StatusOr<MapResult> LearnMap(const MapOptions& options, const std::vector<MapPoint>& known,
                                   const MapEvaluator& evaluate);

// The boundary of a set of points with its mesh, as LearnMap computes it:
// exposed for output that rebuilds a stored map without evaluating.
// REQUIRES: options valid.
absl::StatusOr<MapResult> RebuildMap(const MapOptions& options, const std::vector<MapPoint>& known);

std::string MapStopName(MapStop stop);  // "resolution", "budget", "batches"

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_MAP_H_
