#include "client/figures.h"

#include <filesystem>
#include <limits>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "client/boundaries.h"
#include "client/fit_tables.h"
#include "client/lyapunov_plot.h"
#include "client/map_sweep.h"
#include "client/plot.h"
#include "client/queries.h"
#include "common/file.h"
#include "proto/convert.h"

namespace clpsweep::client {
namespace {

absl::Status Phase(Connection& c, int64_t sweep_id, int64_t index, const std::string& out) {
  v1::GetPointRequest request;
  request.set_sweep_id(sweep_id);
  request.set_index(index);
  v1::GetPointResponse response;
  grpc::Status status = c.stub().GetPoint(c.Context().get(), request, &response);
  if (!status.ok()) return CallError(status, c.server());
  if (response.result().status() != v1::POINT_STATUS_OK) {
    return absl::FailedPreconditionError(
        absl::StrCat("point ", index, " has no phase plane (status ",
                     v1::PointStatus_Name(response.result().status()), ")"));
  }
  return plot::PhasePlanes(response.coordinates(), response.result(), out);
}

// Fig. 4 with its uncertainties, and each robot's r_s where the regimes
// stored show one (from the points the sweep has: `refine --metric regime`
// adds points to narrow it).
absl::Status Dims(Connection& c, int64_t sweep_id, int joint, const std::string& out) {
  auto surface = [&](const char* metric, int j) {
    return GetSurface(c, sweep_id, {metric, "r", "", j, {}});
  };
  absl::StatusOr<v1::Surface> dim_c = surface("dim_c", joint);
  if (!dim_c.ok()) return dim_c.status();
  absl::StatusOr<v1::Surface> dim_l = surface("dim_l", 1);
  if (!dim_l.ok()) return dim_l.status();
  plot::DimensionsExtras extras;
  absl::StatusOr<v1::Surface> stderr_dim = surface("dim_c_stderr", joint);
  absl::StatusOr<v1::Surface> dim_l_min = surface("dim_l_min", 1);
  absl::StatusOr<v1::Surface> dim_l_max = surface("dim_l_max", 1);
  absl::StatusOr<v1::Surface> regime = surface("regime", 1);
  for (const auto* s : {&stderr_dim, &dim_l_min, &dim_l_max, &regime}) {
    if (!s->ok()) return s->status();
  }
  extras.dim_c_stderr = *std::move(stderr_dim);
  extras.dim_l_min = *std::move(dim_l_min);
  extras.dim_l_max = *std::move(dim_l_max);
  extras.regime = *std::move(regime);
  absl::StatusOr<std::vector<RobotBoundary>> boundaries = LocateBoundaries(c, sweep_id, {});
  // A sweep over more than r (several rho, say) has no one boundary a robot.
  if (boundaries.ok()) {
    for (const RobotBoundary& b : *boundaries) {
      if (!b.bracket.ok()) continue;
      extras.boundaries.push_back(
          {absl::StrCat(b.joints, "R"), b.bracket->r_s, b.bracket->lo, b.bracket->hi});
    }
  } else if (boundaries.status().code() != absl::StatusCode::kFailedPrecondition) {
    return boundaries.status();
  }
  return plot::Dimensions(*dim_c, *dim_l, out, extras);
}

// The Fig. 4 companion: lambda_1 against r per robot, with its spread and
// each point's regime.
absl::Status Lyapunov(Connection& c, int64_t sweep_id, const std::string& out) {
  std::vector<v1::Surface> surfaces;
  for (const char* metric : {"lyap_max", "lyap_max_std", "regime"}) {
    absl::StatusOr<v1::Surface> surface = GetSurface(c, sweep_id, {metric, "r", "", 1, {}});
    if (!surface.ok()) return surface.status();
    surfaces.push_back(*std::move(surface));
  }
  return plot::LargestLyapunovExponent(surfaces[0], surfaces[1], surfaces[2], out);
}

absl::Status Bode(Connection& c, int64_t sweep_id, int robot, const std::string& out) {
  absl::StatusOr<std::vector<ExportedPoint>> points = ExportAll(c, sweep_id);
  if (!points.ok()) return points.status();
  std::vector<ExportedPoint> mine;
  int joints = 0;
  for (ExportedPoint& p : *points) {
    if (p.first.robot_index() != robot || p.second.status() != v1::POINT_STATUS_OK) continue;
    joints = p.first.robot();
    mine.push_back(std::move(p));
  }
  if (mine.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("robot ", robot, " of sweep ", sweep_id, " has no computed response"));
  }
  const v1::PointCoordinates& at = mine.front().first;
  const std::string title =
      absl::StrCat(joints, "R robot, r = ", at.r(), " m, w0 = ", at.w0(), " rad/s: |q_i / x_ref|");
  return plot::Bode(mine, joints, title, out);
}

absl::Status Spectrum(Connection& c, int64_t sweep_id, int robot, int joint, bool surface3d,
                      const std::string& out) {
  absl::StatusOr<v1::Surface> surface = GetSurface(
      c, sweep_id, {"spectrum", "r", "w_over_w0", joint, {{"robot", absl::StrCat("#", robot)}}});
  if (!surface.ok()) return surface.status();
  return plot::SpectrumMap(*surface, surface3d, out);
}

// How a sweep measured what its fit table holds, in one line: the
// protocol a table is read with.
std::string Protocol(const engine::SweepSpec& sweep, const std::string& kind) {
  const engine::TransientOptions& t = sweep.transient;
  const std::string transient =
      t.mode == engine::TransientMode::kFixed
          ? absl::StrCat("a fixed transient of ", t.fixed_cycles, " cycles")
          : absl::StrCat("a settling transient (at most ", t.max_cycles, " cycles)");
  if (kind == "dc_law") {
    return absl::StrCat("DC as ",
                        sweep.dc_scale == engine::DcScale::kIntegral
                            ? "T_record |mean qd_i| (INTEGRAL)"
                            : "|mean qd_i| (MEAN)",
                        ", over a window of ", sweep.cycles, " cycles after ", transient, ".");
  }
  const engine::ResponseOptions& r = sweep.experiment.response;
  const int record =
      sweep.experiment.record_cycles > 0 ? sweep.experiment.record_cycles : sweep.cycles;
  return absl::StrCat(engine::ResponseEstimatorName(r.estimator), " estimator in ", r.bands,
                      " bands from ",
                      r.w_min > 0 ? absl::StrCat(r.w_min, " rad/s") : "the lowest bin", " to ",
                      r.w_max, " rad/s, over a record of ", record, " cycles from t = 0.");
}

absl::Status Table(Connection& c, int64_t sweep_id, const std::string& kind,
                   const std::string& out) {
  absl::StatusOr<std::vector<v1::FitRow>> rows = GetFitTable(c, sweep_id);
  if (!rows.ok()) return rows.status();
  if (absl::EndsWith(out, ".csv")) return WriteFileAtomically(out, FitTableCsv(*rows, kind));
  v1::SweepSpec spec;
  absl::StatusOr<v1::SweepStatus> status = GetStatus(c, sweep_id, &spec);
  if (!status.ok()) return status.status();
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec);
  if (!sweep.ok()) return sweep.status();
  return WriteFileAtomically(
      out, absl::StrCat(FitTableMarkdown(*rows, kind), "\n", Protocol(*sweep, kind), "\n"));
}

}  // namespace

absl::Status RenderPlot(Connection& c, int64_t sweep_id, const PlotOptions& o,
                        const std::string& out) {
  const bool table = absl::EndsWith(out, ".md") || absl::EndsWith(out, ".csv");
  const bool picture = absl::EndsWith(out, ".png") || absl::EndsWith(out, ".svg");
  const bool wants_table = o.kind == "fractional-table" || o.kind == "dclaw-table";
  if (wants_table ? !table : !picture) {
    return absl::InvalidArgumentError(
        absl::StrCat("--out ", out, ": a ", o.kind,
                     wants_table ? " is written as .md or .csv" : " is drawn as .png or .svg"));
  }
  if (o.kind == "phase") return Phase(c, sweep_id, o.index, out);
  if (o.kind == "dims") return Dims(c, sweep_id, o.joint, out);
  if (o.kind == "bode") return Bode(c, sweep_id, o.robot, out);
  if (o.kind == "lyapunov") return Lyapunov(c, sweep_id, out);
  if (o.kind == "spectrum") return Spectrum(c, sweep_id, o.robot, o.joint, false, out);
  if (o.kind == "spectrum3d") return Spectrum(c, sweep_id, o.robot, o.joint, true, out);
  if (o.kind == "fractional-table") return Table(c, sweep_id, "fractional", out);
  if (o.kind == "dclaw-table") return Table(c, sweep_id, "dc_law", out);
  if (o.kind == "map") {
    SweepMapQuery query;
    query.x_axis = o.map_x;
    query.y_axis = o.map_y;
    query.metric = o.map_metric;
    query.chaotic = o.map_chaotic;
    query.joint = o.joint;
    query.robots = {o.robot};
    query.budget = std::numeric_limits<int64_t>::max();  // rebuilt, not learned
    absl::StatusOr<std::vector<RobotMap>> maps = MapSweep(c, sweep_id, query, /*learn=*/false);
    if (!maps.ok()) return maps.status();
    return RenderMap(maps->at(0), query, out);
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown plot kind '", o.kind,
                   "' (expected phase, dims, lyapunov, bode, spectrum, spectrum3d, "
                   "fractional-table, dclaw-table or map)"));
}

std::optional<PresetRefinement> RefinementOf(const std::string& preset) {
  // The fig4 grid's step is 0.05 m; three halvings bracket r_s to 0.00625 m.
  if (preset == "fig4") {
    BoundaryQuery query;
    query.metric = "regime";
    return PresetRefinement{query, 0.0125, 6};
  }
  return std::nullopt;
}

absl::Status RenderPreset(Connection& c, int64_t sweep_id, const std::string& preset,
                          const std::string& out_dir, std::vector<std::string>* written) {
  auto path = [&](const std::string& name) {
    return (std::filesystem::path(out_dir) / name).string();
  };
  // Each figure in both formats.
  auto both = [&](const std::string& stem, const PlotOptions& options) -> absl::Status {
    for (const char* ext : {".png", ".svg"}) {
      const std::string out = path(stem + ext);
      if (absl::Status s = RenderPlot(c, sweep_id, options, out); !s.ok()) return s;
      written->push_back(out);
    }
    return absl::OkStatus();
  };
  auto tables = [&](const std::string& stem, const std::string& kind) -> absl::Status {
    for (const char* ext : {".md", ".csv"}) {
      const std::string out = path(stem + ext);
      if (absl::Status s = RenderPlot(c, sweep_id, {kind}, out); !s.ok()) return s;
      written->push_back(out);
    }
    return absl::OkStatus();
  };
  absl::StatusOr<std::vector<std::pair<int, int>>> robots = SweepRobots(c, sweep_id);
  if (!robots.ok()) return robots.status();
  if (preset == "fig3") return both("fig3-phase-planes", {"phase", 0});
  if (preset == "fig4") return both("fig4-dimensions", {"dims"});
  if (preset == "fig4-lyapunov") return both("fig4-lyapunov", {"lyapunov"});
  if (preset == "doublet" || preset == "noise") {
    for (const auto& [index, joints] : *robots) {
      PlotOptions options{"bode"};
      options.robot = index;
      if (absl::Status s = both(absl::StrCat(preset, "-bode-", joints, "R"), options); !s.ok()) {
        return s;
      }
    }
    return tables(absl::StrCat(preset, "-table"), "fractional-table");
  }
  if (preset == "spectra") {
    for (const auto& [index, joints] : *robots) {
      PlotOptions options{"spectrum"};
      options.robot = index;
      if (absl::Status s = both(absl::StrCat("spectra-", joints, "R"), options); !s.ok()) return s;
      options.kind = "spectrum3d";
      if (absl::Status s = both(absl::StrCat("spectra-", joints, "R-3d"), options); !s.ok()) {
        return s;
      }
    }
    return absl::OkStatus();
  }
  if (preset == "dclaw" || preset == "dclaw-transient") {
    return tables(absl::StrCat(preset, "-table"), "dclaw-table");
  }
  if (preset == "regime-map") return absl::OkStatus();  // its maps: WriteMaps (map_sweep.h)
  return absl::InvalidArgumentError(absl::StrCat("no figures for preset '", preset, "'"));
}

}  // namespace clpsweep::client
