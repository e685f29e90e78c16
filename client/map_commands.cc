// `clpsweep map`: a regime map over two axes of a coordinator's sweep.
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/commands.h"
#include "client/map_sweep.h"
#include "client/queries.h"

namespace clpsweep::client {
namespace {

struct MapFlags {
  ConnectionOptions connection;
  int64_t sweep_id = 0;
  SweepMapQuery query;
  double resolution = 0.02;
  double y_resolution = 0;  // 0: the resolution
  double level = 0;
  bool has_level = false;
  std::vector<std::string> where;
  std::string out_dir = "clpsweep-map";
  bool no_plot = false, json = false;
};

absl::Status MapCommand(const MapFlags& f, std::ostream& out) {
  SweepMapQuery q = f.query;
  absl::StatusOr<std::map<std::string, std::string>> where = ParseWhere(f.where);
  if (!where.ok()) return where.status();
  q.where = *std::move(where);
  q.x_resolution = f.resolution;
  q.y_resolution = f.y_resolution != 0 ? f.y_resolution : f.resolution;
  if (f.has_level) q.level = f.level;
  absl::StatusOr<std::unique_ptr<Connection>> c = Connection::Open(f.connection);
  if (!c.ok()) return c.status();
  absl::StatusOr<std::vector<RobotMap>> maps = MapSweep(**c, f.sweep_id, q, /*learn=*/true);
  if (!maps.ok()) return maps.status();
  std::vector<std::string> written;
  if (absl::Status s = WriteMaps(*maps, q, f.out_dir, !f.no_plot, &written); !s.ok()) return s;
  if (f.json) {
    nlohmann::json all = nlohmann::json::array();
    for (const RobotMap& m : *maps) all.push_back(MapJson(m, q));
    out << all.dump() << "\n";
    return absl::OkStatus();
  }
  for (const RobotMap& m : *maps) out << FormatRobotMap(m, q) << "\n";
  for (const std::string& path : written) out << "  output   " << path << "\n";
  return absl::OkStatus();
}

}  // namespace

void AddMapCommands(CLI::App& app, Action* action, std::ostream& out) {
  auto f = std::make_shared<MapFlags>();
  CLI::App* map = app.add_subcommand(
      "map",
      "Map where a metric changes over two axes of a sweep, adding points near the boundary "
      "(the sweep's grid is the coarse grid; run again to resume)");
  map->add_option("id", f->sweep_id, "Sweep id")->required()->check(Int64Text(1));
  map->add_option("--x", f->query.x_axis,
                  "Axis across: r, rho, w0, dls_lambda, gp_gain or link_scale")
      ->capture_default_str();
  map->add_option("--y", f->query.y_axis, "Axis up: r, rho, w0, dls_lambda, gp_gain or link_scale")
      ->capture_default_str();
  map->add_option("--metric", f->query.metric,
                  "regime (PERIODIC, UNSETTLED, CHAOTIC), or a surface metric (dim_c, drift, ...)")
      ->capture_default_str();
  map->add_flag("--chaotic", f->query.chaotic,
                "regime: CHAOTIC against PERIODIC and UNSETTLED together (the boundary r_s)");
  map->add_option("--level", f->level, "A numeric metric's contour drawn as the boundary")
      ->each([f](const std::string&) { f->has_level = true; });
  map->add_option("--joint", f->query.joint, "Joint of per-joint metrics")->capture_default_str();
  map->add_option("--resolution", f->resolution,
                  "Stop splitting triangles no larger than this along x (and y), in the axis's "
                  "units; the boundary is then located to half of it")
      ->capture_default_str();
  map->add_option("--y-resolution", f->y_resolution, "The resolution along y (default: --resolution)");
  map->add_option("--budget", f->query.budget,
                  "Points of each robot's map at most, the sweep's grid included")
      ->capture_default_str();
  map->add_option("--batch", f->query.batch,
                  "Points added per ExtendSweep (0: 4 per active worker, at least 8)")
      ->capture_default_str();
  map->add_option("--max-batches", f->query.max_batches,
                  "Stop after this many batches (0: no limit); run again to resume")
      ->capture_default_str();
  map->add_option("--robot", f->query.robots, "A robot's index in the sweep (repeatable; default all)");
  map->add_option("--where", f->where, "Fix another axis: AXIS=VALUE (repeatable)");
  map->add_option("--out", f->out_dir,
                  "Folder for map-<k>R.points.csv, .boundary.csv, .json and .png")
      ->capture_default_str();
  map->add_flag("--no-plot", f->no_plot, "Skip the picture");
  map->add_flag("--json", f->json, "Print the maps as JSON instead of a summary");
  AddConnectionFlags(map, &f->connection);
  map->callback([action, f, &out] { *action = [f, &out] { return MapCommand(*f, out); }; });
}

}  // namespace clpsweep::client
