#include "client/figures.h"

#include <algorithm>
#include <filesystem>
#include <limits>
#include <map>
#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/boundaries.h"
#include "client/fit_tables.h"
#include "client/gnuplot.h"
#include "client/lyapunov_plot.h"
#include "client/map_sweep.h"
#include "client/plot.h"
#include "client/queries.h"
#include "common/file.h"
#include "engine/sweep.h"
#include "proto/convert.h"

namespace clpsweep::client {
namespace {

using gnuplot::Escape;
using gnuplot::RobotName;
using gnuplot::Short;

// The transient a sweep ran before its window, in words.
std::string TransientText(const engine::TransientOptions& t) {
  return t.mode == engine::TransientMode::kFixed
             ? absl::StrCat("a fixed transient of ", t.fixed_cycles, " cycles")
             : absl::StrCat("a settling transient (at most ", t.max_cycles, " cycles)");
}

// "0.1 m", "0.1, 0.2 m", "0.1 .. 0.5 m (9 values)".
std::string ValuesText(const std::vector<double>& values, const std::string& unit) {
  if (values.empty()) return "?";
  std::vector<std::string> parts;
  for (double v : values) parts.push_back(Short(v));
  if (values.size() <= 4) return absl::StrCat(absl::StrJoin(parts, ", "), " ", unit);
  return absl::StrCat(parts.front(), " .. ", parts.back(), " ", unit, " (", values.size(),
                      " values)");
}

// What a picture shows, for its caption: `what` (the robots and joints
// drawn), then rho, w0, the cycles, the transient and the engine that
// computed the results. `at` fixes rho and w0 to one point's; `where` (the
// --where filters) to the values it names.
absl::StatusOr<std::string> Caption(ResultsSource& c, int64_t sweep_id, const std::string& what,
                                    const v1::PointCoordinates* at,
                                    const std::map<std::string, std::string>& where = {}) {
  v1::SweepSpec spec;
  absl::StatusOr<v1::SweepStatus> status = GetStatus(c, sweep_id, &spec);
  if (!status.ok()) return status.status();
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec);
  if (!sweep.ok()) return sweep.status();
  v1::GetStatsResponse stats;
  if (absl::Status s = c.GetStats(&stats); !s.ok()) return s;
  auto axis = [&](const engine::AxisSpec& a, const char* name, const char* unit) {
    if (auto it = where.find(name); it != where.end()) {
      return absl::StrCat(Escape(it->second), " ", unit);
    }
    absl::StatusOr<std::vector<double>> values = engine::ExpandAxis(a, name, 1 << 20);
    return values.ok() ? ValuesText(*values, unit) : std::string("?");
  };
  const std::string rho = at != nullptr ? absl::StrCat(Short(at->rho()), " m")
                                        : axis(sweep->rho, "rho", "m");
  const std::string w0 = at != nullptr ? absl::StrCat(Short(at->w0()), " rad/s")
                                       : axis(sweep->w0, "w0", "rad/s");
  return absl::StrCat("sweep ", sweep_id,
                      spec.name().empty() ? "" : absl::StrCat(" '", Escape(spec.name()), "'"),
                      ": ", what, "; ρ = ", rho, ", ω_0 = ", w0, "; ", sweep->cycles,
                      " cycles after ", TransientText(sweep->transient), "; engine ",
                      Escape(stats.engine_version()));
}

// "joints 1-4", "joint 2".
std::string JointsText(int first, int last) {
  return first == last ? absl::StrCat("joint ", first) : absl::StrCat("joints ", first, "-", last);
}

// The joints of a series' robot, from its label ("3", "3#1"); 0 if none.
int SeriesJoints(const v1::Series& series) {
  auto it = series.labels().find("robot");
  if (it == series.labels().end()) return 0;
  int joints = 0;
  const std::string value = it->second.substr(0, it->second.find('#'));
  return absl::SimpleAtoi(value, &joints) ? joints : 0;
}

absl::Status Phase(ResultsSource& c, int64_t sweep_id, int64_t index, const std::string& out) {
  v1::GetPointRequest request;
  request.set_sweep_id(sweep_id);
  request.set_index(index);
  v1::GetPointResponse response;
  if (absl::Status s = c.GetPoint(request, &response); !s.ok()) return s;
  if (response.result().status() != v1::POINT_STATUS_OK) {
    return absl::FailedPreconditionError(
        absl::StrCat("point ", index, " has no phase plane (status ",
                     v1::PointStatus_Name(response.result().status()), ")"));
  }
  const v1::PointCoordinates& at = response.coordinates();
  absl::StatusOr<std::string> caption = Caption(
      c, sweep_id,
      absl::StrCat("point ", index, ", ", RobotName(at.robot()), " (robot #", at.robot_index(),
                   "), ", JointsText(1, at.robot()), ", r = ", Short(at.r()), " m"),
      &at);
  if (!caption.ok()) return caption.status();
  return plot::PhasePlanes(at, response.result(), out, *caption);
}

// Fig. 4 with its uncertainties, every joint (or `o.joint`) of the robots
// `o.robot` names, and each robot's r_s where the regimes stored show one
// (from the points the sweep has: `refine --metric regime` adds points to
// narrow it).
absl::Status Dims(ResultsSource& c, int64_t sweep_id, const PlotOptions& o, const std::string& out) {
  absl::StatusOr<std::vector<std::pair<int, int>>> robots = SelectRobots(c, sweep_id, o.robot);
  if (!robots.ok()) return robots.status();
  std::map<std::string, std::string> where = o.where;
  if (!o.robot.empty()) where["robot"] = RobotFilter(o.robot);
  int most = 0;
  std::set<int> joint_counts;
  for (const auto& [index, joints] : *robots) {
    most = std::max(most, joints);
    joint_counts.insert(joints);
  }
  if (o.joint > most) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--joint ", o.joint, ": the robots drawn have at most ", most, " joints (joints count from 1)"));
  }
  const int first = o.joint > 0 ? o.joint : 1, last = o.joint > 0 ? o.joint : most;
  auto surface = [&](const char* metric, int j) {
    return GetSurface(c, sweep_id, {metric, "r", "", j, where});
  };
  // The robots' labels as the coordinator gives them ("3", or "3#1" where
  // two robots drawn have 3 joints), none when one robot is drawn.
  std::map<int, int> arms_of;  // joints -> robots drawn
  for (const auto& [index, joints] : *robots) ++arms_of[joints];
  auto label_of = [&](int index, int joints) {
    return arms_of[joints] > 1 ? absl::StrCat(joints, "#", index) : absl::StrCat(joints);
  };
  // A per-joint surface over the robots that have joint j (the coordinator
  // refuses a joint beyond a robot's): one query a robot, the series merged
  // under the labels a query over them all would give.
  auto joint_surface = [&](const char* metric, int j) -> absl::StatusOr<v1::Surface> {
    v1::Surface merged;
    for (const auto& [index, joints] : *robots) {
      if (joints < j) continue;
      std::map<std::string, std::string> one_robot = where;
      one_robot["robot"] = absl::StrCat("#", index);
      absl::StatusOr<v1::Surface> one = GetSurface(c, sweep_id, {metric, "r", "", j, one_robot});
      if (!one.ok()) return one.status();
      merged.set_metric(one->metric());
      merged.set_x_axis(one->x_axis());
      merged.set_y_axis(one->y_axis());
      for (v1::Series& series : *one->mutable_series()) {
        if (robots->size() > 1) (*series.mutable_labels())["robot"] = label_of(index, joints);
        *merged.add_series() = std::move(series);
      }
    }
    return merged;
  };
  plot::DimensionsByJointInput input;
  for (int j = first; j <= last; ++j) {
    absl::StatusOr<v1::Surface> dim_c = joint_surface("dim_c", j);
    if (!dim_c.ok()) return dim_c.status();
    absl::StatusOr<v1::Surface> stderr_dim = joint_surface("dim_c_stderr", j);
    if (!stderr_dim.ok()) return stderr_dim.status();
    input.dim_c.push_back(*std::move(dim_c));
    input.dim_c_stderr.push_back(*std::move(stderr_dim));
    input.joints.push_back(j);
  }
  absl::StatusOr<v1::Surface> dim_l = surface("dim_l", 1);
  if (!dim_l.ok()) return dim_l.status();
  input.dim_l = *std::move(dim_l);
  plot::DimensionsExtras& extras = input.extras;
  absl::StatusOr<v1::Surface> dim_l_min = surface("dim_l_min", 1);
  absl::StatusOr<v1::Surface> dim_l_max = surface("dim_l_max", 1);
  absl::StatusOr<v1::Surface> regime = surface("regime", 1);
  for (const auto* s : {&dim_l_min, &dim_l_max, &regime}) {
    if (!s->ok()) return s->status();
  }
  extras.dim_l_min = *std::move(dim_l_min);
  extras.dim_l_max = *std::move(dim_l_max);
  extras.regime = *std::move(regime);
  // The 2R arm beside redundant ones: two joints follow a planar circle
  // without redundancy, the reference the paper does not plot.
  if (joint_counts.count(2) > 0 && joint_counts.size() > 1) {
    for (const v1::Series& series : input.dim_l.series()) {
      if (SeriesJoints(series) == 2) input.reference.push_back(gnuplot::SeriesLabel(series));
    }
  }
  absl::StatusOr<std::vector<RobotBoundary>> boundaries = LocateBoundaries(c, sweep_id, {});
  // A sweep over more than r (several rho, say) has no one boundary a robot.
  if (boundaries.ok()) {
    for (const RobotBoundary& b : *boundaries) {
      if (!b.bracket.ok()) continue;
      if (std::none_of(robots->begin(), robots->end(),
                       [&](const auto& r) { return r.second == b.joints; })) {
        continue;
      }
      extras.boundaries.push_back(
          {absl::StrCat(b.joints, "R"), b.bracket->r_s, b.bracket->lo, b.bracket->hi});
    }
  } else if (boundaries.status().code() != absl::StatusCode::kFailedPrecondition) {
    return boundaries.status();
  }
  std::vector<std::string> names;
  for (const auto& [index, joints] : *robots) {
    names.push_back(absl::StrCat(RobotName(joints), joints == 2 && !input.reference.empty()
                                                        ? " (reference)"
                                                        : ""));
  }
  absl::StatusOr<std::string> caption =
      Caption(c, sweep_id, absl::StrCat(absl::StrJoin(names, ", "), ", ", JointsText(first, last)),
              nullptr, where);
  if (!caption.ok()) return caption.status();
  input.caption = *caption;
  return plot::DimensionsByJoint(input, out);
}

// The Fig. 4 companion: lambda_1 against r per robot, with its spread and
// each point's regime.
absl::Status Lyapunov(ResultsSource& c, int64_t sweep_id, const std::string& out) {
  std::vector<v1::Surface> surfaces;
  for (const char* metric : {"lyap_max", "lyap_max_std", "regime"}) {
    absl::StatusOr<v1::Surface> surface = GetSurface(c, sweep_id, {metric, "r", "", 1, {}});
    if (!surface.ok()) return surface.status();
    surfaces.push_back(*std::move(surface));
  }
  return plot::LargestLyapunovExponent(surfaces[0], surfaces[1], surfaces[2], out);
}

// The one robot `text` names, for the pictures of one robot; the sweep's
// first robot when `text` is empty.
absl::StatusOr<std::pair<int, int>> OneRobot(ResultsSource& c, int64_t sweep_id,
                                             const std::string& text) {
  absl::StatusOr<std::vector<std::pair<int, int>>> robots = SelectRobots(c, sweep_id, text);
  if (!robots.ok()) return robots.status();
  if (robots->size() > 1 && !text.empty()) {
    std::vector<std::string> named;
    for (const auto& [index, joints] : *robots) named.push_back(absl::StrCat("#", index));
    return absl::InvalidArgumentError(absl::StrCat("--robot ", text, ": sweep ", sweep_id,
                                                   " has ", robots->size(), " such robots; name one: ",
                                                   absl::StrJoin(named, ", ")));
  }
  return robots->front();
}

absl::Status Bode(ResultsSource& c, int64_t sweep_id, const PlotOptions& o, const std::string& out) {
  absl::StatusOr<std::pair<int, int>> robot = OneRobot(c, sweep_id, o.robot);
  if (!robot.ok()) return robot.status();
  absl::StatusOr<std::vector<ExportedPoint>> points = ExportAll(c, sweep_id);
  if (!points.ok()) return points.status();
  std::vector<ExportedPoint> mine;
  const int joints = robot->second;
  for (ExportedPoint& p : *points) {
    if (p.first.robot_index() != robot->first || p.second.status() != v1::POINT_STATUS_OK) {
      continue;
    }
    mine.push_back(std::move(p));
  }
  if (mine.empty()) {
    return absl::FailedPreconditionError(absl::StrCat("robot #", robot->first, " (",
                                                      RobotName(joints), ") of sweep ", sweep_id,
                                                      " has no computed response"));
  }
  const v1::PointCoordinates& at = mine.front().first;
  const std::string title =
      absl::StrCat(joints, "R robot, r = ", at.r(), " m, w0 = ", at.w0(), " rad/s: |q_i / x_ref|");
  absl::StatusOr<std::string> caption =
      Caption(c, sweep_id,
              absl::StrCat(RobotName(joints), " (robot #", robot->first, "), ",
                           JointsText(1, joints), ", r = ", Short(at.r()), " m"),
              nullptr);
  if (!caption.ok()) return caption.status();
  return plot::Bode(mine, joints, title, out, *caption);
}

absl::Status Spectrum(ResultsSource& c, int64_t sweep_id, const PlotOptions& o, bool surface3d,
                      const std::string& out) {
  absl::StatusOr<std::pair<int, int>> robot = OneRobot(c, sweep_id, o.robot);
  if (!robot.ok()) return robot.status();
  const int joint = o.joint > 0 ? o.joint : 1;
  if (joint > robot->second) {
    return absl::InvalidArgumentError(absl::StrCat("--joint ", joint, ": the ",
                                                   RobotName(robot->second), " arm has joints 1 to ",
                                                   robot->second));
  }
  std::map<std::string, std::string> where = o.where;
  where["robot"] = absl::StrCat("#", robot->first);
  absl::StatusOr<v1::Surface> surface =
      GetSurface(c, sweep_id, {"spectrum", "r", "w_over_w0", joint, where});
  if (!surface.ok()) return surface.status();
  const std::string what =
      absl::StrCat(RobotName(robot->second), " (robot #", robot->first, "), joint ", joint);
  absl::StatusOr<std::string> caption = Caption(c, sweep_id, what, nullptr, where);
  if (!caption.ok()) return caption.status();
  return plot::SpectrumMap(
      *surface, surface3d, out,
      absl::StrCat("Spectrum |X_", joint, "| of joint ", joint, "'s velocity, ", what), *caption);
}

// How a sweep measured what its fit table holds, in one line: the
// protocol a table is read with.
std::string Protocol(const engine::SweepSpec& sweep, const std::string& kind) {
  const std::string transient = TransientText(sweep.transient);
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

absl::Status Table(ResultsSource& c, int64_t sweep_id, const std::string& kind,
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

std::string RobotFilter(const std::string& text) {
  if (absl::StartsWith(text, "#")) return text;
  const size_t r = text.find_last_not_of("rR");
  return r == std::string::npos ? text : text.substr(0, r + 1);
}

absl::StatusOr<std::vector<std::pair<int, int>>> SelectRobots(ResultsSource& c, int64_t sweep_id,
                                                              const std::string& text) {
  absl::StatusOr<std::vector<std::pair<int, int>>> robots = SweepRobots(c, sweep_id);
  if (!robots.ok()) return robots.status();
  std::vector<std::string> known;
  for (const auto& [index, joints] : *robots) {
    known.push_back(absl::StrCat("#", index, " ", RobotName(joints)));
  }
  const std::string all = absl::StrJoin(known, ", ");
  if (robots->empty()) {
    return absl::FailedPreconditionError(absl::StrCat("sweep ", sweep_id, " has no robots"));
  }
  if (text.empty()) return robots;
  const std::string filter = RobotFilter(text);
  std::vector<std::pair<int, int>> chosen;
  int number = -1;
  const bool by_index = absl::StartsWith(filter, "#");
  if (!absl::SimpleAtoi(by_index ? filter.substr(1) : filter, &number) || number < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "robot '", text, "': name a robot by its joints (3 or 3R) or by its place in the sweep's "
        "robots, counted from 0 (#0); sweep ", sweep_id, " has ", all));
  }
  for (const auto& robot : *robots) {
    if ((by_index ? robot.first : robot.second) == number) chosen.push_back(robot);
  }
  if (chosen.empty()) {
    return absl::NotFoundError(
        absl::StrCat("robot '", text, "': sweep ", sweep_id, " has no such robot; it has ", all));
  }
  return chosen;
}

absl::Status RenderPlot(ResultsSource& c, int64_t sweep_id, const PlotOptions& o,
                        const std::string& out) {
  const bool table = absl::EndsWith(out, ".md") || absl::EndsWith(out, ".csv");
  const bool picture = absl::EndsWith(out, ".png") || absl::EndsWith(out, ".svg");
  const bool wants_table = o.kind == "fractional-table" || o.kind == "dclaw-table";
  if (wants_table ? !table : !picture) {
    return absl::InvalidArgumentError(
        absl::StrCat("--out ", out, ": a ", o.kind,
                     wants_table ? " is written as .md or .csv" : " is drawn as .png or .svg"));
  }
  if (!o.where.empty() && o.kind != "dims" && o.kind != "spectrum" && o.kind != "spectrum3d") {
    return absl::InvalidArgumentError(
        absl::StrCat("--where is for dims, spectrum and spectrum3d, not ", o.kind));
  }
  if (o.kind == "phase") return Phase(c, sweep_id, o.index, out);
  if (o.kind == "dims") return Dims(c, sweep_id, o, out);
  if (o.kind == "bode") return Bode(c, sweep_id, o, out);
  if (o.kind == "lyapunov") return Lyapunov(c, sweep_id, out);
  if (o.kind == "spectrum") return Spectrum(c, sweep_id, o, false, out);
  if (o.kind == "spectrum3d") return Spectrum(c, sweep_id, o, true, out);
  if (o.kind == "fractional-table") return Table(c, sweep_id, "fractional", out);
  if (o.kind == "dclaw-table") return Table(c, sweep_id, "dc_law", out);
  if (o.kind == "map") {
    SweepMapQuery query;
    query.x_axis = o.map_x;
    query.y_axis = o.map_y;
    query.metric = o.map_metric;
    query.chaotic = o.map_chaotic;
    query.joint = o.joint == 0 ? 1 : o.joint;
    absl::StatusOr<std::pair<int, int>> robot = OneRobot(c, sweep_id, o.robot);
    if (!robot.ok()) return robot.status();
    query.robots = {robot->first};
    query.budget = std::numeric_limits<int64_t>::max();  // rebuilt, not learned
    absl::StatusOr<std::vector<RobotMap>> maps = RebuildMaps(c, sweep_id, query);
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

void RenderSweep(ResultsSource& c, int64_t sweep_id, const v1::SweepSpec& spec,
                 const std::string& out_dir, std::vector<std::string>* written,
                 std::vector<std::string>* skipped) {
  std::set<int> analyses(spec.analyses().begin(), spec.analyses().end());
  if (analyses.empty()) analyses = {v1::ANALYSIS_DIMENSIONS, v1::ANALYSIS_SPECTRUM};
  size_t radii = 0;
  if (absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec); sweep.ok()) {
    absl::StatusOr<std::vector<double>> r = engine::ExpandAxis(sweep->r, "r", 1 << 20);
    if (r.ok()) radii = r->size();
  }
  auto draw = [&](const std::string& stem, const PlotOptions& options) {
    for (const char* ext : {".png", ".svg"}) {
      const std::string out = (std::filesystem::path(out_dir) / (stem + ext)).string();
      if (absl::Status s = RenderPlot(c, sweep_id, options, out); !s.ok()) {
        skipped->push_back(absl::StrCat(out, ": ", s.message()));
        return;
      }
      written->push_back(out);
    }
  };
  absl::StatusOr<std::vector<std::pair<int, int>>> robots = SweepRobots(c, sweep_id);
  if (!robots.ok()) {
    skipped->push_back(absl::StrCat("every picture: ", robots.status().message()));
    return;
  }
  if (analyses.count(v1::ANALYSIS_DIMENSIONS) > 0 && radii > 1) draw("dimensions", {"dims"});
  for (const auto& [index, joints] : *robots) {
    PlotOptions options{"spectrum"};
    options.robot = absl::StrCat("#", index);
    const std::string name = absl::StrCat(joints, "R", robots->size() > 1 ? absl::StrCat("-", index) : "");
    if (analyses.count(v1::ANALYSIS_SPECTRUM) > 0 && radii > 1) {
      draw(absl::StrCat("spectrum-", name), options);
    }
    if (analyses.count(v1::ANALYSIS_DOUBLET) > 0 || analyses.count(v1::ANALYSIS_NOISE) > 0) {
      options.kind = "bode";
      draw(absl::StrCat("bode-", name), options);
    }
  }
  if (analyses.count(v1::ANALYSIS_PHASE_PLANE) > 0) draw("phase-planes-0", {"phase", 0});
  if (analyses.count(v1::ANALYSIS_DOUBLET) > 0 || analyses.count(v1::ANALYSIS_NOISE) > 0) {
    for (const char* ext : {".md", ".csv"}) {
      const std::string out = (std::filesystem::path(out_dir) / absl::StrCat("fractional-table", ext)).string();
      if (absl::Status s = RenderPlot(c, sweep_id, {"fractional-table"}, out); !s.ok()) {
        skipped->push_back(absl::StrCat(out, ": ", s.message()));
      } else {
        written->push_back(out);
      }
    }
  }
}

absl::Status RenderPreset(ResultsSource& c, int64_t sweep_id, const std::string& preset,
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
      options.robot = absl::StrCat("#", index);
      if (absl::Status s = both(absl::StrCat(preset, "-bode-", joints, "R"), options); !s.ok()) {
        return s;
      }
    }
    return tables(absl::StrCat(preset, "-table"), "fractional-table");
  }
  if (preset == "spectra") {
    for (const auto& [index, joints] : *robots) {
      PlotOptions options{"spectrum"};
      options.robot = absl::StrCat("#", index);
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
