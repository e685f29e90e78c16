// Regime maps over a sweep's stored points, without any call to a
// coordinator: what a map's query means for a sweep (its coarse grid, the
// surface that is the map's plane, the points of that plane), and a map as
// JSON. `clpsweep map` and `plot --kind map` (client/map_sweep.h, through a
// coordinator or a file) and the dashboard's map route (server/http_api.h,
// on the coordinator's own points) build their maps with these and
// client/map.h's learner, so every one of them draws the same map from the
// same points.
#ifndef CLPSWEEP_CLIENT_MAP_PLANE_H_
#define CLPSWEEP_CLIENT_MAP_PLANE_H_

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/map.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "engine/sweep.h"
#include "nlohmann/json.hpp"

namespace clpsweep::client {

struct SweepMapQuery {
  std::string x_axis = "r", y_axis = "rho";  // two of r, rho, w0, dls_lambda, gp_gain, link_scale
  // A surface metric: "regime" (0 PERIODIC, 1 UNSETTLED, 2 CHAOTIC, each a
  // class), or a number (dim_c, drift, ...).
  std::string metric = "regime";
  bool chaotic = false;  // regime: CHAOTIC against PERIODIC and UNSETTLED together (r_s)
  int joint = 1;         // of per-joint metrics
  std::optional<double> level;                // a number's contour as the boundary
  std::map<std::string, std::string> where;   // the other axes fixed (not robot)
  double x_resolution = 0.02, y_resolution = 0.02;  // in the axes' units
  int64_t budget = 500;   // points of each robot's map at most, the sweep's grid included
  int batch = 0;          // points per ExtendSweep; 0: 4 per active worker, at least 8
  int max_batches = 0;    // > 0: stop after this many (resume later)
  std::vector<int> robots;  // indexes into the sweep's robots; empty: every robot
};

struct RobotMap {
  int robot = 0;   // index into the sweep's robots
  int joints = 0;
  MapOptions options;
  MapResult map;
};

// INVALID_ARGUMENT for an axis that is not r, rho, w0, dls_lambda, gp_gain
// or link_scale, the two axes the same, no metric, the spectrum, a batch <
// 0, a level with the regime, chaotic with a number, or a filter on x, y or
// the robot.
absl::Status CheckMapQuery(const SweepMapQuery& query);

// The map's options over `sweep`: its submitted values of the two axes as
// the coarse grid, the query's resolutions, budget and batch (at least 1).
// INVALID_ARGUMENT for an axis the sweep was not submitted with (dls_lambda,
// gp_gain), and what ValidateMapOptions refuses (an axis of one value, a
// budget below the coarse grid, a resolution <= 0).
absl::StatusOr<MapOptions> MapOptionsFor(const engine::SweepSpec& sweep,
                                         const SweepMapQuery& query);

// The axes the query's filters fix, as numbers (the values new points
// take); INVALID_ARGUMENT for a value that is not a finite number.
absl::StatusOr<std::map<std::string, double>> FixedAxes(const SweepMapQuery& query);

// The robots mapped, as (index into the sweep's robots, joints): the
// query's, or every robot of the sweep. INVALID_ARGUMENT for an index not
// in the sweep or given twice.
absl::StatusOr<std::vector<std::pair<int, int>>> MapRobots(const v1::SweepSpec& spec,
                                                           const SweepMapQuery& query);

// The surface that is one robot's plane: the metric over the two axes, the
// robot and the query's filters fixed.
v1::GetSurfaceRequest PlaneRequest(int64_t sweep_id, const SweepMapQuery& query, int robot);

// The plane's points as that surface gives them: every present cell, with
// its value (a hole when not done; with `chaotic`, 1 for CHAOTIC and 0 for
// the rest). FAILED_PRECONDITION when the surface splits into several
// series (the other axes leave more than one plane) or has no present
// cells (a coordinator older than maps).
absl::StatusOr<std::vector<MapPoint>> PlanePoints(const v1::Surface& surface,
                                                  const SweepMapQuery& query);

// A class's name: "CHAOTIC", "not CHAOTIC", "PERIODIC", "UNSETTLED",
// "below the level", "at or above the level", "hole" (NaN), or the number.
std::string MapClassName(const SweepMapQuery& query, double value);

// The map as JSON: the axes, the metric, the points (x, y, value), the
// triangles (indexes into the points), the boundary lines (the classes
// either side, closed, the vertices with their uncertainty dx, dy), and the
// classes the points fall in (value and name, for a regime or a level).
// With `learned`, what the learning did too (each point's `added`, the
// resolutions, the budget, the stop, the batches, the points evaluated);
// without, the map rebuilt from stored points, which has none of these.
nlohmann::json MapJson(const RobotMap& map, const SweepMapQuery& query, bool learned = true);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_MAP_PLANE_H_
