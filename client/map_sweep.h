// Regime maps over a coordinator's sweep (client/map.h's learner, with the
// sweep's own grid as the coarse grid): `clpsweep map`, `plot --kind map`
// and the regime-map preset of `run`.
//
// New points go through ExtendSweep's places (so the cache and exactly-once
// hold: a point the sweep already has is never computed again), the metric
// is read back from GetSurface over the two axes (its cells' `present`
// telling the sweep's points from combinations it has none at), and a map
// stopped anywhere resumes from the points the sweep holds.
#ifndef CLPSWEEP_CLIENT_MAP_SWEEP_H_
#define CLPSWEEP_CLIENT_MAP_SWEEP_H_

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/connection.h"
#include "client/map.h"
#include "client/map_plane.h"

namespace clpsweep::client {

// Each robot's map. With `learn`, waits for the sweep to end and adds
// points until the budget or the resolution; without, rebuilds the map from
// the points stored (for output and plots). Everything is checked before any
// point is added: INVALID_ARGUMENT for an axis that is not r, rho, w0,
// dls_lambda, gp_gain or link_scale (or both the same, or not an axis of
// the sweep: a dls_lambda or gp_gain it was not submitted with), a filter on x, y or robot, a level
// with the regime or chaotic with a number, an unknown metric (the coordinator's answer), an axis
// of the sweep with one value, a budget below the sweep's grid, a resolution <= 0;
// FAILED_PRECONDITION when the other axes leave more than one plane (fix them with where).
absl::StatusOr<std::vector<RobotMap>> MapSweep(Connection& c, int64_t sweep_id,
                                               const SweepMapQuery& query, bool learn);
// MapSweep without `learn`, from any source of results (a file too).
absl::StatusOr<std::vector<RobotMap>> RebuildMaps(ResultsSource& c, int64_t sweep_id,
                                                  const SweepMapQuery& query);

// "3R: 412 points (358 added in 23 batches), stopped at the resolution;
// boundary: 2 lines, 85 vertices, uncertainty <= 0.01 m in r, 0.01 m in rho".
std::string FormatRobotMap(const RobotMap& map, const SweepMapQuery& query);

// The map's points (x, y, value, added) and boundary (line, classes,
// closed, vertex, x, y, dx, dy) as CSV with a header naming the axes (the
// whole map as JSON is MapJson, client/map_plane.h).
std::string MapPointsCsv(const RobotMap& map, const SweepMapQuery& query);
std::string MapBoundaryCsv(const RobotMap& map, const SweepMapQuery& query);

// The picture: the points coloured by regime (or by the metric) over the
// triangulation, the boundary drawn, the axes with their units; .png or
// .svg by out_path's extension.
absl::Status RenderMap(const RobotMap& map, const SweepMapQuery& query,
                       const std::string& out_path);

// Writes map-<k>R.points.csv, .boundary.csv, .json and, with `picture`,
// .png and .svg into out_dir for each map (map-<k>R-<index> when two robots
// have k joints); appends the paths to `written`.
absl::Status WriteMaps(const std::vector<RobotMap>& maps, const SweepMapQuery& query,
                       const std::string& out_dir, bool picture,
                       std::vector<std::string>* written);

// The map a preset draws after its sweep (regime-map: CHAOTIC against the
// rest over r and rho, each robot), or none.
std::optional<SweepMapQuery> PresetMap(const std::string& preset, bool quick);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_MAP_SWEEP_H_
