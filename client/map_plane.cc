#include "client/map_plane.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "client/surface_request.h"

namespace clpsweep::client {
namespace {

// The axes a map may be over: the grid's numbers and the optional axes.
const char* const kMapAxes[] = {"r", "rho", "w0", "dls_lambda", "gp_gain", "link_scale"};

bool IsMapAxis(const std::string& axis) {
  return std::find(std::begin(kMapAxes), std::end(kMapAxes), axis) != std::end(kMapAxes);
}

// The sweep's submitted values of a map axis (the coarse grid).
absl::StatusOr<std::vector<double>> AxisOf(const engine::SweepSpec& sweep,
                                           const std::string& axis) {
  const engine::AxisSpec& spec = axis == "r"            ? sweep.r
                                 : axis == "rho"        ? sweep.rho
                                 : axis == "w0"         ? sweep.w0
                                 : axis == "dls_lambda" ? sweep.dls_lambda
                                 : axis == "gp_gain"    ? sweep.gp_gain
                                                        : sweep.link_scale;
  if (!engine::AxisGiven(spec)) {
    if (axis == "link_scale") return std::vector<double>{1.0};  // one value: refused as such
    return absl::InvalidArgumentError(
        absl::StrCat("the sweep has no ", axis, " axis; submit it with one to map over ", axis));
  }
  return engine::ExpandAxis(spec, axis, engine::SweepLimits{}.max_points);
}

}  // namespace

absl::Status CheckMapQuery(const SweepMapQuery& q) {
  for (const std::string* axis : {&q.x_axis, &q.y_axis}) {
    if (!IsMapAxis(*axis)) {
      return absl::InvalidArgumentError(
          absl::StrCat("unknown map axis '", axis->substr(0, 64),
                       "' (expected r, rho, w0, dls_lambda, gp_gain or link_scale)"));
    }
  }
  if (q.x_axis == q.y_axis) {
    return absl::InvalidArgumentError(absl::StrCat("the map's two axes are both ", q.x_axis));
  }
  if (q.metric.empty()) return absl::InvalidArgumentError("the map needs a metric");
  if (q.batch < 0) {
    return absl::InvalidArgumentError(absl::StrCat("the batch must be >= 0, got ", q.batch));
  }
  if (q.metric == "spectrum") {
    return absl::InvalidArgumentError("spectrum is not a map metric (one value a point is)");
  }
  if (q.level && q.metric == "regime") {
    return absl::InvalidArgumentError("a level is for a numeric metric, not the regime");
  }
  if (q.chaotic && q.metric != "regime") {
    return absl::InvalidArgumentError("chaotic splits the regime; the metric is " +
                                      q.metric.substr(0, 64));
  }
  for (const auto& [axis, value] : q.where) {
    if (axis == q.x_axis || axis == q.y_axis || axis == "robot") {
      return absl::InvalidArgumentError(
          absl::StrCat("the map's filters may not fix ", axis,
                       axis == "robot" ? " (choose robots by index)" : " (a map axis)"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<MapOptions> MapOptionsFor(const engine::SweepSpec& sweep, const SweepMapQuery& q) {
  absl::StatusOr<std::vector<double>> xs = AxisOf(sweep, q.x_axis);
  if (!xs.ok()) return xs.status();
  absl::StatusOr<std::vector<double>> ys = AxisOf(sweep, q.y_axis);
  if (!ys.ok()) return ys.status();
  MapOptions options;
  options.x = {q.x_axis, *std::move(xs), q.x_resolution};
  options.y = {q.y_axis, *std::move(ys), q.y_resolution};
  options.metric = q.metric == "regime" ? MapMetric::kRegime : MapMetric::kNumeric;
  options.level = q.level;
  options.budget = q.budget;
  options.batch = std::max(1, q.batch);
  options.max_batches = q.max_batches;
  if (absl::Status s = ValidateMapOptions(options); !s.ok()) return s;
  return options;
}

absl::StatusOr<std::map<std::string, double>> FixedAxes(const SweepMapQuery& q) {
  std::map<std::string, double> fixed;
  for (const char* axis : kMapAxes) {
    auto it = q.where.find(axis);
    if (it == q.where.end()) continue;
    double v = 0;
    if (!absl::SimpleAtod(it->second, &v) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(
          absl::StrCat("the filter ", axis, "=", it->second.substr(0, 64), " is not a number"));
    }
    fixed[axis] = v;
  }
  return fixed;
}

absl::StatusOr<std::vector<std::pair<int, int>>> MapRobots(const v1::SweepSpec& spec,
                                                           const SweepMapQuery& q) {
  std::vector<int> robots = q.robots;
  if (robots.empty()) {
    for (int i = 0; i < spec.robots_size(); ++i) robots.push_back(i);
  }
  std::set<int> seen;
  std::vector<std::pair<int, int>> out;
  for (int robot : robots) {
    if (robot < 0 || robot >= spec.robots_size()) {
      return absl::InvalidArgumentError(absl::StrCat("robot ", robot, " is not in the sweep (it has ",
                                                     spec.robots_size(), ")"));
    }
    if (!seen.insert(robot).second) {
      return absl::InvalidArgumentError(absl::StrCat("robot ", robot, " is given twice"));
    }
    const v1::Robot& r = spec.robots(robot);
    out.push_back({robot, r.links_size() > 0 ? r.links_size() : r.joints()});
  }
  return out;
}

v1::GetSurfaceRequest PlaneRequest(int64_t sweep_id, const SweepMapQuery& q, int robot) {
  SurfaceQuery plane{q.metric, q.x_axis, q.y_axis, q.joint, q.where};
  plane.where["robot"] = absl::StrCat("#", robot);
  return SurfaceRequest(sweep_id, plane);
}

absl::StatusOr<std::vector<MapPoint>> PlanePoints(const v1::Surface& surface,
                                                  const SweepMapQuery& q) {
  if (surface.series_size() != 1) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the map's plane splits into ", surface.series_size(),
        " series for this robot; fix the other axes (--where w0=3 on the command line, "
        "the filter w0=3 on the dashboard)"));
  }
  const v1::Series& s = surface.series(0);
  const int nx = s.x_size(), ny = s.y_size();
  if (s.present_size() != nx * ny || s.done_size() != nx * ny || s.values_size() != nx * ny) {
    return absl::FailedPreconditionError(
        "the coordinator's surface has no present cells (a coordinator older than maps)");
  }
  std::vector<MapPoint> points;
  for (int iy = 0; iy < ny; ++iy) {
    for (int ix = 0; ix < nx; ++ix) {
      const int cell = iy * nx + ix;
      if (!s.present(cell)) continue;
      std::optional<double> value;
      if (s.done(cell)) {
        value = s.values(cell);
        if (q.chaotic) value = *value == 2 ? 1.0 : 0.0;
      }
      points.push_back({s.x(ix), s.y(iy), value});
    }
  }
  return points;
}

std::string MapClassName(const SweepMapQuery& q, double v) {
  if (std::isnan(v)) return "hole";
  if (q.metric == "regime") {
    if (q.chaotic) return v == 1 ? "CHAOTIC" : "not CHAOTIC";
    if (v == 0) return "PERIODIC";
    if (v == 1) return "UNSETTLED";
    if (v == 2) return "CHAOTIC";
  }
  if (q.level) return v == 1 ? "at or above the level" : "below the level";
  return absl::StrCat(v);
}

nlohmann::json MapJson(const RobotMap& m, const SweepMapQuery& q, bool learned) {
  using nlohmann::json;
  auto number = [](double v) { return std::isfinite(v) ? json(v) : json(); };
  json points = json::array();
  std::set<double> classes;
  for (size_t i = 0; i < m.map.points.size(); ++i) {
    const MapPoint& p = m.map.points[i];
    json point = {{"x", p.x}, {"y", p.y}, {"value", p.value ? number(*p.value) : json()}};
    if (learned) point["added"] = static_cast<bool>(m.map.added[i]);
    points.push_back(std::move(point));
    if (p.value && std::isfinite(*p.value) && (q.metric == "regime" || q.level)) {
      classes.insert(q.level ? (*p.value >= *q.level ? 1.0 : 0.0) : *p.value);
    }
  }
  json class_list = json::array();
  for (double c : classes) class_list.push_back({{"value", c}, {"name", MapClassName(q, c)}});
  json lines = json::array();
  for (const BoundaryLine& line : m.map.boundary) {
    json vertices = json::array();
    for (const BoundaryVertex& v : line.vertices) {
      vertices.push_back({{"x", v.x}, {"y", v.y}, {"dx", v.dx}, {"dy", v.dy}});
    }
    lines.push_back({{"a", MapClassName(q, line.a)},
                     {"b", MapClassName(q, line.b)},
                     {"closed", line.closed},
                     {"max_dx", line.max_dx},
                     {"max_dy", line.max_dy},
                     {"vertices", vertices}});
  }
  json out = {{"robot_index", m.robot},
              {"joints", m.joints},
              {"x_axis", q.x_axis},
              {"y_axis", q.y_axis},
              {"x_values", m.options.x.values},
              {"y_values", m.options.y.values},
              {"metric", q.metric},
              {"chaotic", q.chaotic},
              {"level", q.level ? json(*q.level) : json()},
              {"off_lattice", m.map.off_lattice},
              {"points", points},
              {"classes", class_list},
              {"triangles", m.map.triangles},
              {"boundary", lines}};
  if (learned) {
    out["x_resolution"] = m.options.x.resolution;
    out["y_resolution"] = m.options.y.resolution;
    out["budget"] = m.options.budget;
    out["stop"] = MapStopName(m.map.stop);
    out["batches"] = m.map.batches;
    out["evaluated"] = m.map.evaluated;
  }
  return out;
}

}  // namespace clpsweep::client
