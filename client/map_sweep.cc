#include "client/map_sweep.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/csv.h"
#include "client/gnuplot.h"
#include "client/queries.h"
#include "common/file.h"
#include "engine/sweep.h"
#include "proto/convert.h"

namespace clpsweep::client {
namespace {

// A place's value on a map axis.
void SetPlace(const std::string& axis, double v, v1::GridPlace* place) {
  if (axis == "r") place->set_r(v);
  if (axis == "rho") place->set_rho(v);
  if (axis == "w0") place->set_w0(v);
  if (axis == "dls_lambda") place->set_dls_lambda(v);
  if (axis == "gp_gain") place->set_gp_gain(v);
  if (axis == "link_scale") place->set_link_scale(v);
}

// The plane's points as the surface gives them (client/map_plane.h).
absl::StatusOr<std::vector<MapPoint>> ReadPlane(ResultsSource& c, int64_t sweep_id, int robot,
                                                const SweepMapQuery& q) {
  v1::GetSurfaceResponse response;
  if (absl::Status s = c.GetSurface(PlaneRequest(sweep_id, q, robot), &response); !s.ok()) {
    return s;
  }
  return PlanePoints(response.surface(), q);
}

bool Near(double a, double b) { return std::abs(a - b) <= 1e-9 * std::max(std::abs(a), 1e-300); }

absl::StatusOr<int> DefaultBatch(Connection& c) {
  v1::GetStatsResponse stats;
  grpc::Status status = c.stub().GetStats(c.Context().get(), v1::GetStatsRequest(), &stats);
  if (!status.ok()) return CallError(status, c.server());
  return static_cast<int>(std::max<int64_t>(8, 4 * stats.workers_active()));
}

struct Plane {
  int robot = 0, joints = 0;
  MapOptions options;
};

absl::StatusOr<MapResult> LearnPlane(Connection& c, int64_t sweep_id, const SweepMapQuery& q,
                                     const Plane& plane,
                                     const std::map<std::string, double>& fixed) {
  absl::StatusOr<std::vector<MapPoint>> known = ReadPlane(c, sweep_id, plane.robot, q);
  if (!known.ok()) return known.status();
  MapEvaluator evaluate =
      [&](const std::vector<MapPoint>& at) -> absl::StatusOr<std::vector<std::optional<double>>> {
    v1::ExtendSweepRequest request;
    request.set_sweep_id(sweep_id);
    request.add_robot_indexes(plane.robot);
    for (const MapPoint& p : at) {
      v1::GridPlace* place = request.add_at();
      SetPlace(q.x_axis, p.x, place);
      SetPlace(q.y_axis, p.y, place);
      for (const auto& [axis, v] : fixed) SetPlace(axis, v, place);
    }
    v1::ExtendSweepResponse response;
    grpc::Status extended = c.stub().ExtendSweep(c.Context().get(), request, &response);
    if (!extended.ok()) return CallError(extended, c.server());
    absl::StatusOr<v1::SweepStatus> done = WaitForSweep(c, sweep_id);
    if (!done.ok()) return done.status();
    absl::StatusOr<std::vector<MapPoint>> now = ReadPlane(c, sweep_id, plane.robot, q);
    if (!now.ok()) return now.status();
    std::map<std::pair<double, double>, std::optional<double>> by_place;
    for (const MapPoint& p : *now) by_place[{p.x, p.y}] = p.value;
    std::vector<std::optional<double>> values;
    for (const MapPoint& p : at) {
      auto it = by_place.find({p.x, p.y});
      if (it == by_place.end()) {
        // The coordinator keeps the doubles sent; a tolerance only for safety.
        for (auto scan = by_place.begin(); scan != by_place.end(); ++scan) {
          if (Near(scan->first.first, p.x) && Near(scan->first.second, p.y)) it = scan;
        }
      }
      if (it == by_place.end()) {
        return absl::InternalError(absl::StrFormat(
            "the point %s = %g, %s = %g is not in the sweep after ExtendSweep", q.x_axis, p.x,
            q.y_axis, p.y));
      }
      values.push_back(it->second);
    }
    return values;
  };
  return LearnMap(plane.options, *known, evaluate);
}

// map-3R.png, or map-3R-1.png (the robot's index) when two robots of the
// maps have 3 joints.
std::string RobotFile(const RobotMap& m, bool by_index, const std::string& out_dir,
                      const std::string& suffix) {
  return (std::filesystem::path(out_dir) /
          absl::StrCat("map-", m.joints, "R", by_index ? absl::StrCat("-", m.robot) : "", suffix))
      .string();
}

std::string Num(double v) { return gnuplot::Full(v); }

}  // namespace

namespace {

// MapSweep, learning through `learner` (the coordinator `c` is) when it is
// set, else rebuilding from the points `c` has.
absl::StatusOr<std::vector<RobotMap>> MapSweepOn(ResultsSource& c, Connection* learner,
                                                 int64_t sweep_id, const SweepMapQuery& q) {
  const bool learn = learner != nullptr;
  if (absl::Status s = CheckMapQuery(q); !s.ok()) return s;
  v1::SweepSpec wire_spec;
  absl::StatusOr<v1::SweepStatus> status = GetStatus(c, sweep_id, &wire_spec);
  if (!status.ok()) return status.status();
  absl::StatusOr<engine::SweepSpec> spec = wire::SweepFromProto(wire_spec);
  if (!spec.ok()) return spec.status();
  absl::StatusOr<MapOptions> options = MapOptionsFor(*spec, q);
  if (!options.ok()) return options.status();
  // The other axes fixed by the filters: the new points take their values.
  absl::StatusOr<std::map<std::string, double>> fixed = FixedAxes(q);
  if (!fixed.ok()) return fixed.status();
  absl::StatusOr<std::vector<std::pair<int, int>>> robots = MapRobots(wire_spec, q);
  if (!robots.ok()) return robots.status();

  std::vector<Plane> planes;
  for (const auto& [robot, joints] : *robots) {
    // Asks for the plane once before anything is added: an unknown metric,
    // a bad filter or a plane that splits fails here, with nothing stored.
    absl::StatusOr<std::vector<MapPoint>> probe = ReadPlane(c, sweep_id, robot, q);
    if (!probe.ok()) return probe.status();
    planes.push_back({robot, joints, *options});
  }
  if (learn && q.batch == 0) {
    absl::StatusOr<int> batch = DefaultBatch(*learner);
    if (!batch.ok()) return batch.status();
    for (Plane& p : planes) p.options.batch = *batch;
  }
  if (learn) {
    absl::StatusOr<v1::SweepStatus> ended = WaitForSweep(*learner, sweep_id);
    if (!ended.ok()) return ended.status();
    if (ended->state() == v1::SWEEP_STATE_CANCELLED) {
      return absl::FailedPreconditionError(
          absl::StrCat("sweep ", sweep_id, " is cancelled: a map adds no points to it"));
    }
  }

  std::vector<RobotMap> out;
  for (const Plane& plane : planes) {
    absl::StatusOr<MapResult> map;
    if (learn) {
      map = LearnPlane(*learner, sweep_id, q, plane, *fixed);
    } else {
      absl::StatusOr<std::vector<MapPoint>> known = ReadPlane(c, sweep_id, plane.robot, q);
      if (!known.ok()) return known.status();
      map = RebuildMap(plane.options, *known);
    }
    if (!map.ok()) {
      return absl::Status(map.status().code(),
                          absl::StrCat(plane.joints, "R: ", map.status().message()));
    }
    out.push_back({plane.robot, plane.joints, plane.options, *std::move(map)});
  }
  return out;
}

}  // namespace

absl::StatusOr<std::vector<RobotMap>> MapSweep(Connection& c, int64_t sweep_id,
                                               const SweepMapQuery& q, bool learn) {
  return MapSweepOn(c, learn ? &c : nullptr, sweep_id, q);
}

absl::StatusOr<std::vector<RobotMap>> RebuildMaps(ResultsSource& c, int64_t sweep_id,
                                                  const SweepMapQuery& q) {
  return MapSweepOn(c, nullptr, sweep_id, q);
}

std::string FormatRobotMap(const RobotMap& m, const SweepMapQuery& q) {
  size_t vertices = 0;
  double dx = 0, dy = 0;
  for (const BoundaryLine& line : m.map.boundary) {
    vertices += line.vertices.size();
    dx = std::max(dx, line.max_dx);
    dy = std::max(dy, line.max_dy);
  }
  std::string text = absl::StrFormat("%dR: %d points (%d added in %d batches), stopped at the %s",
                                     m.joints, m.map.points.size(), m.map.evaluated,
                                     m.map.batches, MapStopName(m.map.stop));
  if (m.map.off_lattice > 0) {
    absl::StrAppend(&text, absl::StrFormat(" (%d points of the sweep off the map's lattice left out)",
                                           m.map.off_lattice));
  }
  absl::StrAppend(&text, absl::StrFormat(
                             "; boundary: %d lines, %d vertices, uncertainty <= %.4g in %s, "
                             "%.4g in %s",
                             m.map.boundary.size(), vertices, dx, q.x_axis, dy, q.y_axis));
  return text;
}

std::string MapPointsCsv(const RobotMap& m, const SweepMapQuery& q) {
  std::string out = absl::StrCat(q.x_axis, ",", q.y_axis, ",", q.metric, ",added\n");
  for (size_t i = 0; i < m.map.points.size(); ++i) {
    const MapPoint& p = m.map.points[i];
    absl::StrAppend(&out, Num(p.x), ",", Num(p.y), ",", p.value ? Num(*p.value) : "", ",",
                    m.map.added[i] ? 1 : 0, "\n");
  }
  return out;
}

std::string MapBoundaryCsv(const RobotMap& m, const SweepMapQuery& q) {
  std::string out = absl::StrCat("line,class_a,class_b,closed,vertex,", q.x_axis, ",", q.y_axis,
                                 ",d", q.x_axis, ",d", q.y_axis, "\n");
  for (size_t l = 0; l < m.map.boundary.size(); ++l) {
    const BoundaryLine& line = m.map.boundary[l];
    for (size_t k = 0; k < line.vertices.size(); ++k) {
      const BoundaryVertex& v = line.vertices[k];
      absl::StrAppend(&out, l, ",", MapClassName(q, line.a), ",", MapClassName(q, line.b), ",",
                      line.closed ? 1 : 0, ",", k, ",", Num(v.x), ",", Num(v.y), ",", Num(v.dx), ",",
                      Num(v.dy), "\n");
    }
  }
  return out;
}

absl::Status RenderMap(const RobotMap& m, const SweepMapQuery& q, const std::string& out_path) {
  using namespace gnuplot;
  absl::StatusOr<Format> format = FormatOf(out_path);
  if (!format.ok()) return format.status();
  Figure figure;
  figure.width = 1100;
  figure.height = 760;
  const std::string what =
      q.chaotic ? "CHAOTIC or not" : MetricLabel(q.metric, q.metric);
  std::string title = absl::StrCat(RobotName(m.joints), ": ", what, " over ",
                                   AxisLabel(q.x_axis), " and ", AxisLabel(q.y_axis), " (",
                                   m.map.points.size(), " points, ", m.map.evaluated,
                                   " added; stopped at the ", MapStopName(m.map.stop), ")");
  figure.script = StartPanel(figure, {85, figure.width - 240.0, 62, figure.height - 50.0});
  absl::StrAppend(&figure.script, "set title ", Quote(title), "\nset xlabel ",
                  Quote(AxisLabel(q.x_axis)), "\nset ylabel ", Quote(AxisLabel(q.y_axis)), "\n",
                  absl::StrFormat("set xrange [%s:%s]\nset yrange [%s:%s]\n",
                                  Full(m.options.x.values.front()), Full(m.options.x.values.back()),
                                  Full(m.options.y.values.front()), Full(m.options.y.values.back())),
                  "set key outside right top\n");
  std::vector<std::string> plots;
  std::string mesh;
  for (const auto& t : m.map.triangles) {
    for (int k : {t[0], t[1], t[2], t[0]}) {
      absl::StrAppend(&mesh, Full(m.map.points[k].x), " ", Full(m.map.points[k].y), "\n");
    }
    mesh += "\n";
  }
  if (!mesh.empty()) {
    plots.push_back(absl::StrCat(figure.AddFile(mesh),
                                 " using 1:2 with lines lw 0.5 lc rgb '#c8c8c8' title 'triangulation'"));
  }
  const bool classes = q.metric == "regime" || q.level;
  if (classes) {
    std::map<double, std::string> by_class;  // NaN sorts apart: kept as a key of its own
    std::string holes;
    for (const MapPoint& p : m.map.points) {
      const std::string line = absl::StrCat(Full(p.x), " ", Full(p.y), "\n");
      if (!p.value) {
        holes += line;
      } else {
        const double cls = q.level ? (*p.value >= *q.level ? 1.0 : 0.0) : *p.value;
        by_class[cls] += line;
      }
    }
    size_t colour = 0;
    for (const auto& [cls, data] : by_class) {
      plots.push_back(absl::StrCat(figure.AddFile(data), " using 1:2 with points pt 7 ps 0.7 lc rgb '",
                                   Color(colour++), "' title ", Quote(Escape(MapClassName(q, cls)))));
    }
    if (!holes.empty()) {
      plots.push_back(absl::StrCat(figure.AddFile(holes),
                                   " using 1:2 with points pt 6 ps 0.7 lc rgb '#7f7f7f' title "
                                   "'hole (not OK)'"));
    }
  } else {
    std::string data, holes;
    for (const MapPoint& p : m.map.points) {
      if (p.value && std::isfinite(*p.value)) {
        absl::StrAppend(&data, Full(p.x), " ", Full(p.y), " ", Full(*p.value), "\n");
      } else {
        absl::StrAppend(&holes, Full(p.x), " ", Full(p.y), "\n");
      }
    }
    absl::StrAppend(&figure.script, "set cblabel ", Quote(MetricLabel(q.metric, q.metric)),
                    "\nset palette rgb 33,13,10\n");
    if (!data.empty()) {
      plots.push_back(absl::StrCat(figure.AddFile(data),
                                   " using 1:2:3 with points pt 7 ps 0.7 lc palette title ",
                                   Quote(MetricLabel(q.metric, q.metric))));
    }
    if (!holes.empty()) {
      plots.push_back(absl::StrCat(figure.AddFile(holes),
                                   " using 1:2 with points pt 6 ps 0.7 lc rgb '#7f7f7f' title "
                                   "'hole (not OK)'"));
    }
  }
  std::string boundary;
  for (const BoundaryLine& line : m.map.boundary) {
    for (const BoundaryVertex& v : line.vertices) {
      absl::StrAppend(&boundary, Full(v.x), " ", Full(v.y), "\n");
    }
    if (line.closed && !line.vertices.empty()) {
      absl::StrAppend(&boundary, Full(line.vertices[0].x), " ", Full(line.vertices[0].y), "\n");
    }
    boundary += "\n";
  }
  if (!boundary.empty()) {
    plots.push_back(absl::StrCat(figure.AddFile(boundary),
                                 " using 1:2 with lines lw 2.5 lc rgb 'black' title 'boundary'"));
  }
  absl::StrAppend(&figure.script, "plot ", absl::StrJoin(plots, ", \\\n     "), "\n");
  return Render(figure, *format, out_path);
}

absl::Status WriteMaps(const std::vector<RobotMap>& maps, const SweepMapQuery& q,
                       const std::string& out_dir, bool picture,
                       std::vector<std::string>* written) {
  std::error_code error;
  std::filesystem::create_directories(out_dir, error);
  if (error) {
    return absl::PermissionDeniedError(
        absl::StrCat("cannot create ", out_dir, ": ", error.message()));
  }
  std::map<int, int> joints;
  for (const RobotMap& m : maps) ++joints[m.joints];
  for (const RobotMap& m : maps) {
    const bool by_index = joints[m.joints] > 1;
    const std::pair<std::string, std::string> files[] = {
        {RobotFile(m, by_index, out_dir, ".points.csv"), MapPointsCsv(m, q)},
        {RobotFile(m, by_index, out_dir, ".boundary.csv"), MapBoundaryCsv(m, q)},
        {RobotFile(m, by_index, out_dir, ".json"), MapJson(m, q).dump(1) + "\n"},
    };
    for (const auto& [path, text] : files) {
      if (absl::Status s = WriteFileAtomically(path, text); !s.ok()) return s;
      written->push_back(path);
    }
    if (picture) {
      for (const char* ext : {".png", ".svg"}) {
        const std::string path = RobotFile(m, by_index, out_dir, ext);
        if (absl::Status s = RenderMap(m, q, path); !s.ok()) return s;
        written->push_back(path);
      }
    }
  }
  return absl::OkStatus();
}

std::optional<SweepMapQuery> PresetMap(const std::string& preset, bool quick) {
  if (preset != "regime-map") return std::nullopt;
  SweepMapQuery q;
  q.metric = "regime";
  q.chaotic = true;
  // The full preset locates r_s to 0.02 m; the quick one to 0.1 m, with
  // few enough points for the tests.
  q.x_resolution = q.y_resolution = quick ? 0.1 : 0.02;
  q.budget = quick ? 110 : 1500;
  return q;
}

}  // namespace clpsweep::client
