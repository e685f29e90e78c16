#include "client/plot.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>
#include <thread>
#include <tuple>

#include "absl/status/statusor.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "client/csv.h"

extern char** environ;

namespace clpsweep::client::plot {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// The colour scale of a spectrum spans at most this many decades below its
// largest value: round-off floors (1e-17 and below) would squash the rest.
constexpr double kSpectrumFloor = 1e-12;

}  // namespace

using gnuplot::AxisLabel;
using gnuplot::Box;
using gnuplot::CheckSeries;
using gnuplot::Color;
using gnuplot::CurveData;
using gnuplot::EmptyPanel;
using gnuplot::Escape;
using gnuplot::Figure;
using gnuplot::Format;
using gnuplot::FormatOf;
using gnuplot::Full;
using gnuplot::GridCell;
using gnuplot::LegendEntry;
using gnuplot::LegendPanel;
using gnuplot::LegendWidth;
using gnuplot::MetricLabel;
using gnuplot::Pad;
using gnuplot::PageTitle;
using gnuplot::Quote;
using gnuplot::RegimePointType;
using gnuplot::Render;
using gnuplot::ResolverLabel;
using gnuplot::RobotName;
using gnuplot::SeriesLabel;
using gnuplot::Short;
using gnuplot::Start3dPanel;
using gnuplot::StartPanel;
using gnuplot::TwinSeries;

// ---------------------------------------------------------------- Fig. 3

absl::Status PhasePlanes(const v1::PointCoordinates& at, const v1::PointResult& point,
                         const std::string& out_path, const std::string& caption) {
  absl::StatusOr<Format> format = FormatOf(out_path);
  if (!format.ok()) return format.status();
  const int joints = point.joints_size();
  bool any = false;
  for (int j = 0; j < joints; ++j) {
    const v1::JointResult& joint = point.joints(j);
    if (joint.phase_q_size() != joint.phase_qd_size()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("joint %d has %d phase_q but %d phase_qd samples", j + 1,
                          joint.phase_q_size(), joint.phase_qd_size()));
    }
    any = any || joint.phase_q_size() > 0;
  }
  if (!any) {
    return absl::FailedPreconditionError(
        absl::StrCat("point #", at.index(), " has no phase plane (status ",
                     v1::PointStatus_Name(point.status()), "); run it with ANALYSIS_PHASE_PLANE"));
  }

  Figure figure;
  const int cols = joints <= 3 ? joints : (joints == 4 ? 2 : 3);
  const int rows = (joints + cols - 1) / cols;
  const double title_px = 50;
  const double caption_px = caption.empty() ? 0 : gnuplot::kCaptionPx;
  figure.width = std::max(1000, cols * 430 + 30);
  figure.height = static_cast<int>(rows * 400 + title_px + caption_px);

  std::string title =
      absl::StrCat("Phase planes: ", RobotName(at.robot() > 0 ? at.robot() : joints));
  if (const std::string resolver = ResolverLabel(at.resolver()); !resolver.empty()) {
    absl::StrAppend(&title, ", ", resolver);
  }
  absl::StrAppend(&title, ", r = ", Short(at.r()), " m, ρ = ", Short(at.rho()),
                  " m, ω_0 = ", Short(at.w0()),
                  " rad/s, dim_L = ", point.has_dim_l() ? Short(point.dim_l()) : "n/a");
  if (!point.has_dim_l() && !point.dim_l_reason().empty()) {
    absl::StrAppend(&title, " (", Escape(point.dim_l_reason()), ")");
  }
  if (point.status() != v1::POINT_STATUS_OK) {
    absl::StrAppend(&title, " [", Escape(v1::PointStatus_Name(point.status())), "]");
  }
  figure.script = PageTitle(title);

  const Box area = {0, static_cast<double>(figure.width), caption_px, figure.height - title_px};
  for (int j = 0; j < joints; ++j) {
    const v1::JointResult& joint = point.joints(j);
    const int i = j + 1;
    absl::StrAppend(&figure.script, StartPanel(figure, GridCell(area, rows, cols, j, Pad())),
                    j == 0 ? gnuplot::CaptionLabel(figure, caption) : "");
    const std::string panel_title =
        absl::StrCat("joint ", i, ": dim_C = ", joint.has_dim_c() ? Short(joint.dim_c()) : "n/a");
    const std::vector<double> q(joint.phase_q().begin(), joint.phase_q().end());
    const std::vector<double> qd(joint.phase_qd().begin(), joint.phase_qd().end());
    int valid = 0;
    std::string data = CurveData(q, qd, std::vector<bool>(q.size(), true), &valid);
    if (valid == 0) {
      absl::StrAppend(&figure.script, EmptyPanel(panel_title, "no phase plane"));
      continue;
    }
    const std::string file = figure.AddFile(std::move(data));
    absl::StrAppend(&figure.script, "set title ", Quote(panel_title), "\n",
                    absl::StrFormat("set xlabel 'q_%d (rad)'\nset ylabel 'q̇_%d (rad/s)'\n", i, i),
                    "set offsets graph 0.03, graph 0.03, graph 0.03, graph 0.03\n", "plot ", file,
                    " using 1:2 with lines lw 0.5 lc rgb '", Color(0), "' notitle\n");
  }
  absl::StrAppend(&figure.script, "unset multiplot\n");
  return Render(figure, *format, out_path);
}

// ---------------------------------------------------------------- Fig. 4

namespace {

// The series of `surface` with this label and these x, or null.
// "x y lo hi pt" lines of a curve with error bars and the marker of each
// point's regime; a cell without its bounds gets bars of zero length. Holes
// break the curve.
std::string ErrorBarData(const v1::Series& series, const v1::Series* lo, const v1::Series* hi,
                         bool plus_minus, const v1::Series* regime, int* valid) {
  std::string out;
  bool broken = true;
  *valid = 0;
  for (int i = 0; i < series.x_size(); ++i) {
    const double x = series.x(i), y = series.values(i);
    if (!series.done(i) || !std::isfinite(x) || !std::isfinite(y)) {
      if (!broken) out += "\n";
      broken = true;
      continue;
    }
    double low = y, high = y;
    if (lo != nullptr && lo->done(i) && (plus_minus || (hi != nullptr && hi->done(i)))) {
      low = plus_minus ? y - lo->values(i) : lo->values(i);
      high = plus_minus ? y + lo->values(i) : hi->values(i);
    }
    absl::StrAppend(&out, Full(x), " ", Full(y), " ", Full(low), " ", Full(high), " ",
                    RegimePointType(regime, i), "\n");
    broken = false;
    ++*valid;
  }
  return out;
}

}  // namespace

absl::Status Dimensions(const v1::Surface& dim_c, const v1::Surface& dim_l,
                        const std::string& out_path, const DimensionsExtras& extras) {
  DimensionsByJointInput input;
  input.dim_c = {dim_c};
  input.dim_c_stderr = {extras.dim_c_stderr};
  input.joints = {0};  // one panel, titled as before: no joint named
  input.dim_l = dim_l;
  input.extras = extras;
  return DimensionsByJoint(input, out_path);
}

namespace {

// A panel of Fig. 4: some series of one surface, with their bars.
struct DimensionPanel {
  const v1::Surface* surface;
  std::vector<const v1::Series*> series;
  const v1::Surface* lo;  // dim_C: the standard error; dim_L: the block minimum
  const v1::Surface* hi;  // dim_L: the block maximum; null for dim_C
  std::string title, uncertainty, fallback_metric;
};

bool IsReference(const std::vector<std::string>& reference, const v1::Series& series) {
  return std::find(reference.begin(), reference.end(), SeriesLabel(series)) != reference.end();
}

}  // namespace

absl::Status DimensionsByJoint(const DimensionsByJointInput& input, const std::string& out_path) {
  absl::StatusOr<Format> format = FormatOf(out_path);
  if (!format.ok()) return format.status();
  const DimensionsExtras& extras = input.extras;
  if (input.dim_c.empty() || input.joints.size() != input.dim_c.size() ||
      (!input.dim_c_stderr.empty() && input.dim_c_stderr.size() != input.dim_c.size())) {
    return absl::InvalidArgumentError(
        absl::StrCat("dim_C needs one surface a joint: ", input.dim_c.size(), " surfaces, ",
                     input.joints.size(), " joints, ", input.dim_c_stderr.size(), " error surfaces"));
  }
  std::vector<std::pair<const v1::Surface*, std::string>> checked;
  for (size_t j = 0; j < input.dim_c.size(); ++j) {
    checked.emplace_back(&input.dim_c[j], "dim_C");
    if (!input.dim_c_stderr.empty()) {
      checked.emplace_back(&input.dim_c_stderr[j], "dim_C's standard error");
    }
  }
  checked.emplace_back(&input.dim_l, "dim_L");
  checked.emplace_back(&extras.dim_l_min, "dim_L's block minimum");
  checked.emplace_back(&extras.dim_l_max, "dim_L's block maximum");
  for (const auto& [surface, name] : checked) {
    for (int k = 0; k < surface->series_size(); ++k) {
      const v1::Series& series = surface->series(k);
      if (absl::Status status = CheckSeries(series, k, name); !status.ok()) return status;
      if (series.y_size() > 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(name, " must be a surface over one axis (r), but it has y_axis \"",
                         surface->y_axis(), "\""));
      }
    }
  }

  // The panels: dim_C a joint, then dim_L, and the reference's dim_L apart.
  std::vector<DimensionPanel> panels;
  static const v1::Surface kNone;
  for (size_t j = 0; j < input.dim_c.size(); ++j) {
    DimensionPanel panel{&input.dim_c[j],
                         {},
                         input.dim_c_stderr.empty() ? &kNone : &input.dim_c_stderr[j],
                         nullptr,
                         input.joints[j] > 0
                             ? absl::StrCat("Box-counting dimension (20) of joint ",
                                            input.joints[j], "'s phase plane")
                             : std::string("Box-counting dimension (20) of the phase planes"),
                         "bars: +- the slope's standard error",
                         input.joints[j] > 0 ? absl::StrCat("dim_{C,", input.joints[j], "}")
                                             : std::string("dim_C")};
    for (const v1::Series& series : input.dim_c[j].series()) panel.series.push_back(&series);
    panels.push_back(std::move(panel));
  }
  DimensionPanel main{&input.dim_l, {}, &extras.dim_l_min, &extras.dim_l_max,
                      "Lyapunov dimension (19)", "bars: the spread over blocks of the window",
                      "dim_L"};
  DimensionPanel reference = main;
  reference.title = "Lyapunov dimension (19) of the reference, on its own scale";
  for (const v1::Series& series : input.dim_l.series()) {
    (IsReference(input.reference, series) ? reference : main).series.push_back(&series);
  }
  // Without other series the reference needs no panel of its own.
  if (main.series.empty()) std::swap(main.series, reference.series);
  panels.push_back(std::move(main));
  if (!reference.series.empty()) panels.push_back(std::move(reference));

  // One colour and legend entry per distinct series label, in every panel.
  std::map<std::string, size_t> color_of;
  std::vector<LegendEntry> legend;
  double x_min = std::numeric_limits<double>::infinity(), x_max = -x_min;
  for (const DimensionPanel& panel : panels) {
    for (const v1::Series* series : panel.series) {
      const std::string label = SeriesLabel(*series);
      const bool is_reference = IsReference(input.reference, *series);
      if (color_of.emplace(label, color_of.size()).second) {
        legend.push_back({label.empty()  ? std::string("all points")
                          : is_reference ? absl::StrCat(label, " (reference, not in the paper)")
                                         : label,
                          absl::StrCat("with linespoints pt 7 ps 0.7 lw 1.5 ",
                                       is_reference ? "dt 4 " : "", "lc rgb '",
                                       Color(color_of[label]), "'")});
      }
      for (int i = 0; i < series->x_size(); ++i) {
        if (series->done(i) && std::isfinite(series->values(i))) {
          x_min = std::min(x_min, series->x(i));
          x_max = std::max(x_max, series->x(i));
        }
      }
    }
  }
  if (extras.regime.series_size() > 0) {
    legend.push_back({"PERIODIC", "with points pt 7 ps 0.8 lc rgb '#333333'"});
    legend.push_back({"UNSETTLED", "with points pt 6 ps 0.8 lc rgb '#333333'"});
    legend.push_back({"CHAOTIC", "with points pt 5 ps 0.8 lc rgb '#333333'"});
  }
  if (!extras.boundaries.empty()) {
    legend.push_back({"r_s (change of regime)", "with lines dt 2 lw 1.5 lc rgb '#333333'"});
  }
  const bool show_legend =
      !legend.empty() && !(legend.size() == 1 && legend[0].title == "all points");

  const int n = static_cast<int>(panels.size());
  const int cols = n <= 2 ? 1 : 2;
  const int rows = (n + cols - 1) / cols;
  Figure figure;
  const double title_px = 45;
  const double caption_px = input.caption.empty() ? 0 : gnuplot::kCaptionPx;
  const double legend_px = show_legend ? LegendWidth(legend) : 0;
  figure.width = static_cast<int>(std::max(1000.0, cols * 800 + 100 + legend_px));
  figure.height = static_cast<int>(rows * 360 + 40 + title_px + caption_px);
  const v1::Surface& first = input.dim_c.front();
  figure.script =
      PageTitle(absl::StrCat("Box-counting (dim_C) and Lyapunov (dim_L) dimensions against ",
                             first.x_axis().empty() ? "r" : Escape(first.x_axis())));
  const Box area = {0, figure.width - legend_px, caption_px, figure.height - title_px};
  const std::string x_label = AxisLabel(first.x_axis().empty() ? "r" : first.x_axis());
  // One x range for every panel, with room for the end markers.
  const double x_margin = x_min < x_max ? 0.03 * (x_max - x_min) : 0.5;
  const std::string ranges = x_min <= x_max ? absl::StrCat("set xrange [", Full(x_min - x_margin),
                                                           ":", Full(x_max + x_margin), "]\n")
                                            : std::string();
  // r_s: a dashed line over its bracket, in every panel.
  std::string marks;
  for (const RegimeMark& mark : extras.boundaries) {
    auto it = color_of.find(mark.label);
    const std::string color = it != color_of.end() ? Color(it->second) : "#555555";
    absl::StrAppend(&marks, "set object rect from ", Full(mark.lo), ", graph 0 to ", Full(mark.hi),
                    ", graph 1 fc rgb '", color, "' fs transparent solid 0.15 noborder behind\n",
                    "set arrow from ", Full(mark.r_s), ", graph 0 to ", Full(mark.r_s),
                    ", graph 1 nohead dt 2 lw 1.5 lc rgb '", color, "'\n", "set label ",
                    Quote(absl::StrFormat("r_s %s", Escape(mark.label))), " at ", Full(mark.r_s),
                    ", graph 0.95 offset 0.4, 0 left font ',9' tc rgb '", color, "'\n");
  }
  for (int s = 0; s < n; ++s) {
    const DimensionPanel& panel = panels[s];
    const bool is_dim_c = panel.hi == nullptr;
    absl::StrAppend(&figure.script, StartPanel(figure, GridCell(area, rows, cols, s, Pad())),
                    s == 0 ? gnuplot::CaptionLabel(figure, input.caption) : "", marks);
    const std::string metric = MetricLabel(panel.surface->metric(), panel.fallback_metric);
    std::vector<std::string> curves;
    bool bars = false;
    // The scale follows the curves, not their bars: dim_L of a block whose
    // mean lambda2 is near 1 m^2 is very large, and would squash the rest.
    double y_min = std::numeric_limits<double>::infinity(), y_max = -y_min;
    for (const v1::Series* series : panel.series) {
      for (int i = 0; i < series->values_size(); ++i) {
        if (series->done(i) && std::isfinite(series->values(i))) {
          y_min = std::min(y_min, series->values(i));
          y_max = std::max(y_max, series->values(i));
        }
      }
    }
    for (const v1::Series* series_ptr : panel.series) {
      const v1::Series& series = *series_ptr;
      const v1::Series* lo = TwinSeries(*panel.lo, series);
      const v1::Series* hi = is_dim_c ? nullptr : TwinSeries(*panel.hi, series);
      const v1::Series* regime = TwinSeries(extras.regime, series);
      const std::string color = Color(color_of[SeriesLabel(series)]);
      const std::string dash = IsReference(input.reference, series) ? " dt 4" : "";
      int valid = 0;
      if (regime != nullptr || (lo != nullptr && (is_dim_c || hi != nullptr))) {
        const bool with_bars = lo != nullptr && (is_dim_c || hi != nullptr);
        std::string data = ErrorBarData(series, with_bars ? lo : nullptr, hi,
                                        /*plus_minus=*/is_dim_c, regime, &valid);
        if (valid == 0) continue;
        bars |= with_bars;
        const std::string file = figure.AddFile(std::move(data));
        absl::StrAppend(&curves.emplace_back(), file, " using 1:2 with lines lw 1.5", dash,
                        " lc rgb '", color, "' notitle");
        if (with_bars) {
          absl::StrAppend(&curves.emplace_back(), file,
                          " using 1:2:3:4 with yerrorbars pt -1 lw 1 lc rgb '", color, "' notitle");
        }
        absl::StrAppend(&curves.emplace_back(), file,
                        " using 1:2:5 with points pt variable ps 0.8 lc rgb '", color, "' notitle");
        continue;
      }
      const std::vector<double> x(series.x().begin(), series.x().end());
      const std::vector<double> v(series.values().begin(), series.values().end());
      const std::vector<bool> done(series.done().begin(), series.done().end());
      std::string data = CurveData(x, v, done, &valid);
      if (valid == 0) continue;
      curves.push_back(absl::StrCat(figure.AddFile(std::move(data)),
                                    " using 1:2 with linespoints pt 7 ps 0.7 lw 1.5", dash,
                                    " lc rgb '", color, "' notitle"));
    }
    const std::string panel_title = absl::StrCat(
        panel.title, ", ", metric, bars ? absl::StrCat(" (", panel.uncertainty, ")") : "");
    if (curves.empty()) {
      absl::StrAppend(&figure.script, EmptyPanel(panel_title, "no data"));
      continue;
    }
    std::string y_range;
    if (bars && y_min <= y_max) {
      const double pad = y_min < y_max ? 0.1 * (y_max - y_min) : 0.1;
      y_range = absl::StrCat("set yrange [", Full(y_min - pad), ":", Full(y_max + pad), "]\n");
    }
    absl::StrAppend(&figure.script, "set title ", Quote(panel_title), "\nset xlabel ",
                    Quote(x_label), "\nset ylabel ",
                    Quote(absl::StrCat(metric, " (dimensionless)")), "\n", ranges, y_range,
                    y_range.empty() ? "set offsets 0, 0, graph 0.08, graph 0.08\n" : "", "plot ",
                    absl::StrJoin(curves, ", \\\n  "), "\n");
  }
  if (show_legend) {
    absl::StrAppend(
        &figure.script,
        LegendPanel(figure, {area.right + 10, figure.width - 5.0, 50, area.top - 40}, legend));
  }
  absl::StrAppend(&figure.script, "unset multiplot\n");
  return Render(figure, *format, out_path);
}

// ---------------------------------------------------------------- Figs. 5-8

absl::Status Bode(const std::vector<std::pair<v1::PointCoordinates, v1::PointResult>>& points,
                  int joints, const std::string& title, const std::string& out_path,
                  const std::string& caption) {
  absl::StatusOr<Format> format = FormatOf(out_path);
  if (!format.ok()) return format.status();
  if (joints < 1) return absl::InvalidArgumentError(absl::StrCat("joints is ", joints));
  if (points.empty()) return absl::InvalidArgumentError("no points to draw");
  for (const auto& [at, result] : points) {
    for (int j = 0; j < result.joints_size(); ++j) {
      const v1::JointResult& joint = result.joints(j);
      if (joint.response_w_size() != joint.response_re_size() ||
          joint.response_w_size() != joint.response_im_size()) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "point #%d joint %d: %d response_w but %d response_re and %d response_im", at.index(),
            j + 1, joint.response_w_size(), joint.response_re_size(), joint.response_im_size()));
      }
    }
  }

  // What tells the points apart besides rho.
  std::set<double> rs, w0s;
  std::set<int> resolvers, robots;
  for (const auto& [at, result] : points) {
    rs.insert(at.r());
    w0s.insert(at.w0());
    resolvers.insert(at.resolver_index() * 16 + at.resolver());
    robots.insert(at.robot());
  }
  std::vector<std::string> labels;
  for (const auto& [at, result] : points) {
    std::string label = absl::StrCat("ρ = ", Short(at.rho()), " m");
    if (rs.size() > 1) absl::StrAppend(&label, ", r = ", Short(at.r()), " m");
    if (w0s.size() > 1) absl::StrAppend(&label, ", ω_0 = ", Short(at.w0()), " rad/s");
    if (resolvers.size() > 1) absl::StrAppend(&label, ", ", ResolverLabel(at.resolver()));
    if (robots.size() > 1) absl::StrAppend(&label, ", ", RobotName(at.robot()));
    labels.push_back(std::move(label));
  }

  Figure figure;
  const int cols = joints == 1 ? 1 : 2;
  const int rows = (joints + cols - 1) / cols;
  std::vector<bool> fitted(points.size(), false);
  std::vector<std::string> panels(joints);
  bool any = false;
  for (int j = 0; j < joints; ++j) {
    std::vector<std::string> curves, models;  // the lines go over all the dots
    for (size_t p = 0; p < points.size(); ++p) {
      const v1::PointResult& result = points[p].second;
      if (j >= result.joints_size()) continue;
      const v1::JointResult& joint = result.joints(j);
      std::string measured;
      double w_min = std::numeric_limits<double>::infinity(), w_max = 0;
      for (int b = 0; b < joint.response_w_size(); ++b) {
        const double w = joint.response_w(b);
        const double magnitude = std::hypot(joint.response_re(b), joint.response_im(b));
        if (!(w > 0) || !std::isfinite(w) || !(magnitude > 0) || !std::isfinite(magnitude)) {
          continue;
        }
        absl::StrAppend(&measured, Full(w), " ", Full(20 * std::log10(magnitude)), "\n");
        w_min = std::min(w_min, w);
        w_max = std::max(w_max, w);
      }
      if (measured.empty()) continue;
      curves.push_back(absl::StrCat(figure.AddFile(std::move(measured)),
                                    " using 1:2 with points pt 7 ps 0.45 lc rgb '", Color(p),
                                    "' notitle"));
      const v1::FractionalFit& fit = joint.fit();
      if (joint.has_fit() && std::isfinite(fit.k()) && fit.k() > 0 && std::isfinite(fit.a()) &&
          std::isfinite(fit.b()) && std::isfinite(fit.alpha())) {
        // (21) with (jw)^alpha = w^alpha e^{i alpha pi / 2}.
        std::string model;
        constexpr int kSamples = 400;
        for (int s = 0; s < kSamples; ++s) {
          const double w = w_min * std::pow(w_max / w_min, static_cast<double>(s) / (kSamples - 1));
          const std::complex<double> s_alpha =
              std::polar(std::pow(w, fit.alpha()), fit.alpha() * std::numbers::pi / 2);
          const double magnitude =
              fit.k() * std::abs(s_alpha + fit.a()) / std::abs(s_alpha + fit.b());
          if (magnitude > 0 && std::isfinite(magnitude)) {
            absl::StrAppend(&model, Full(w), " ", Full(20 * std::log10(magnitude)), "\n");
          }
        }
        if (!model.empty()) {
          fitted[p] = true;
          models.push_back(absl::StrCat(figure.AddFile(std::move(model)),
                                        " using 1:2 with lines lw 2 lc rgb '", Color(p),
                                        "' notitle"));
        }
      }
    }
    const std::string panel_title = absl::StrCat("joint ", j + 1);
    curves.insert(curves.end(), models.begin(), models.end());
    if (curves.empty()) {
      panels[j] = EmptyPanel(panel_title, "no frequency response");
      continue;
    }
    any = true;
    panels[j] =
        absl::StrCat("set title ", Quote(panel_title),
                     "\nset logscale x\nset format x '10^{%T}'\n"
                     "set mxtics 10\nset grid xtics mxtics ytics\n"
                     "set xlabel 'ω (rad/s)'\n",
                     absl::StrFormat("set ylabel '|G_%d| = |δq_%d/δx_{ref}| (dB)'\n", j + 1, j + 1),
                     "set offsets 0, 0, graph 0.05, graph 0.05\n", "plot ",
                     absl::StrJoin(curves, ", \\\n  "), "\n");
  }
  if (!any) {
    return absl::FailedPreconditionError(
        "none of the points has a frequency response for these joints; run the sweep with "
        "ANALYSIS_DOUBLET or ANALYSIS_NOISE");
  }

  std::vector<LegendEntry> legend;
  for (size_t p = 0; p < points.size(); ++p) {
    legend.push_back({labels[p], absl::StrCat("with points pt 7 ps 1 lc rgb '", Color(p), "'")});
    if (fitted[p]) {
      legend.push_back({absl::StrCat(labels[p], ", fit (21)"),
                        absl::StrCat("with lines lw 2 lc rgb '", Color(p), "'")});
    }
  }
  // The legend takes the grid's free cell, or a column of its own.
  const double title_px = 50;
  const bool free_cell = rows * cols > joints;
  const double legend_px = free_cell ? 0 : LegendWidth(legend);
  const double caption_px = caption.empty() ? 0 : gnuplot::kCaptionPx;
  figure.width = static_cast<int>(cols * 540 + legend_px);
  figure.height = static_cast<int>(rows * 370 + title_px + caption_px);
  figure.script = PageTitle(title.empty() ? std::string("Frequency response") : Escape(title));
  const Box area = {0, figure.width - legend_px, caption_px, figure.height - title_px};
  for (int j = 0; j < joints; ++j) {
    absl::StrAppend(&figure.script, StartPanel(figure, GridCell(area, rows, cols, j, Pad())),
                    j == 0 ? gnuplot::CaptionLabel(figure, caption) : "", panels[j]);
  }
  const Box legend_box = free_cell ? GridCell(area, rows, cols, joints, Pad())
                                   : Box{area.right + 10, figure.width - 5.0, 50, area.top - 30};
  absl::StrAppend(&figure.script, LegendPanel(figure, legend_box, legend), "unset multiplot\n");
  return Render(figure, *format, out_path);
}

// ---------------------------------------------------------------- Figs. 9-10

namespace {

// One axis after max-pooling: group k spans the cells [first[k], first[k+1]).
struct PooledAxis {
  std::vector<int> first;      // size groups + 1
  std::vector<double> center;  // per group
  std::vector<double> low, high;
};

// Groups the cells at coordinates `c` (ascending) into at most `limit`
// groups of equal count; a cell reaches halfway to its neighbours.
PooledAxis PoolAxis(const std::vector<double>& c, int limit) {
  const int n = static_cast<int>(c.size());
  std::vector<double> edges(n + 1);
  for (int i = 1; i < n; ++i) edges[i] = (c[i - 1] + c[i]) / 2;
  if (n == 1) {
    edges[0] = c[0] - 0.5;
    edges[1] = c[0] + 0.5;
  } else {
    edges[0] = c[0] - (c[1] - c[0]) / 2;
    edges[n] = c[n - 1] + (c[n - 1] - c[n - 2]) / 2;
  }
  const int group = std::max(1, (n + limit - 1) / std::max(1, limit));
  PooledAxis axis;
  for (int start = 0; start < n; start += group) {
    const int end = std::min(n, start + group);
    axis.first.push_back(start);
    axis.low.push_back(edges[start]);
    axis.high.push_back(edges[end]);
    axis.center.push_back((c[start] + c[end - 1]) / 2);
  }
  axis.first.push_back(n);
  return axis;
}

// A two-axis series as drawn: v[iy * x.size() + ix], NaN where nothing is
// drawn (holes, zeros), else no less than the bottom of the scale.
struct Sheet {
  std::vector<double> x, y, v;

  double At(size_t ix, size_t iy) const { return v[iy * x.size() + ix]; }

  // The maximum over the cells of the pooled cell (gx, gy), NaN if none.
  double Pooled(const PooledAxis& px, const PooledAxis& py, size_t gx, size_t gy) const {
    double best = kNaN;
    for (int iy = py.first[gy]; iy < py.first[gy + 1]; ++iy) {
      for (int ix = px.first[gx]; ix < px.first[gx + 1]; ++ix) {
        const double value = At(ix, iy);
        if (!(value <= best)) best = value;  // also when best is NaN
      }
    }
    return best;
  }
};

Sheet MakeSheet(const v1::Series& series, double low, bool transpose) {
  Sheet sheet;
  const size_t nx = series.x_size(), ny = series.y_size();
  sheet.x.assign(series.x().begin(), series.x().end());
  sheet.y.assign(series.y().begin(), series.y().end());
  sheet.v.resize(nx * ny);
  for (size_t iy = 0; iy < ny; ++iy) {
    for (size_t ix = 0; ix < nx; ++ix) {
      const size_t cell = iy * nx + ix;
      const double value = series.values(cell);
      const bool drawn = series.done(cell) && std::isfinite(value) && value > 0;
      sheet.v[transpose ? ix * ny + iy : cell] = drawn ? std::max(value, low) : kNaN;
    }
  }
  if (transpose) std::swap(sheet.x, sheet.y);
  return sheet;
}

}  // namespace

absl::Status SpectrumMap(const v1::Surface& spectrum, bool surface3d, const std::string& out_path,
                         const std::string& title, const std::string& caption) {
  absl::StatusOr<Format> format = FormatOf(out_path);
  if (!format.ok()) return format.status();
  if (spectrum.series_size() == 0) return absl::InvalidArgumentError("the surface has no series");
  double high = 0, smallest = std::numeric_limits<double>::infinity();
  for (int k = 0; k < spectrum.series_size(); ++k) {
    const v1::Series& series = spectrum.series(k);
    if (absl::Status s = CheckSeries(series, k, "spectrum"); !s.ok()) return s;
    for (int i = 0; i < series.values_size(); ++i) {
      const double v = series.values(i);
      if (series.done(i) && std::isfinite(v) && v > 0) {
        high = std::max(high, v);
        smallest = std::min(smallest, v);
      }
    }
  }
  // The scale, shared by every panel.
  double low = std::max(smallest, high * kSpectrumFloor);
  double top = high;
  if (high > 0 && low >= top) {
    low = top / 10;
    top = top * 10;
  }

  // The axes as given, unless a 3-D surface has w/w0 across: it is drawn
  // going back, the other axis across (reversed, so that its first values
  // are in front).
  const bool frequency_x = spectrum.x_axis() == "w_over_w0";
  const bool transpose = surface3d && frequency_x;
  std::string x_name = spectrum.x_axis().empty() ? "r" : spectrum.x_axis();
  std::string y_name = spectrum.y_axis().empty() ? "w_over_w0" : spectrum.y_axis();
  if (transpose) std::swap(x_name, y_name);

  const int n = spectrum.series_size();
  const int cols = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(n))));
  const int rows = (n + cols - 1) / cols;
  Figure figure;
  const double title_px = 50;
  const double caption_px = caption.empty() ? 0 : gnuplot::kCaptionPx;
  figure.width = n == 1 ? 1000 : cols * 680;
  figure.height = static_cast<int>((n == 1 ? 650 : rows * 540) + title_px + caption_px);
  figure.script = PageTitle(!title.empty() ? title
                            : spectrum.metric().empty() || spectrum.metric() == "spectrum"
                                ? std::string("Spectrum |X| of the joint velocity")
                                : Escape(spectrum.metric()));
  const Box area = {0, static_cast<double>(figure.width), caption_px, figure.height - title_px};
  // The caption rides on the first panel's plot.
  const std::string caption_label = gnuplot::CaptionLabel(figure, caption);
  Pad heat_pad;
  heat_pad.right = 135;  // the colour box and its labels
  heat_pad.bottom = 68;  // outward tics
  const std::string scale = absl::StrCat(
      "set logscale cb\nset cbrange [", Full(low), ":", Full(top), "]\n",
      "set format cb '10^{%T}'\nset cblabel '|X| (rad/s)'\n",
      "set palette defined (0 '#440154', 1 '#3b528b', 2 '#21918c', 3 '#5ec962', 4 '#fde725')\n");

  for (int k = 0; k < n; ++k) {
    const v1::Series& series = spectrum.series(k);
    const std::string panel_title = SeriesLabel(series);
    if (series.y_size() == 0) {
      // One axis: |X| against w/w0 as a curve, holes and zeros as gaps.
      absl::StrAppend(&figure.script, StartPanel(figure, GridCell(area, rows, cols, k, Pad())),
                      k == 0 ? caption_label : "");
      std::vector<bool> ok(series.x_size());
      std::vector<double> v(series.values().begin(), series.values().end());
      for (int i = 0; i < series.x_size(); ++i) {
        ok[i] = series.done(i) && v[i] > 0;
        v[i] = std::max(v[i], low);
      }
      int valid = 0;
      std::string data = CurveData({series.x().begin(), series.x().end()}, v, ok, &valid);
      if (valid == 0) {
        absl::StrAppend(&figure.script, EmptyPanel(panel_title, "no data"));
        continue;
      }
      absl::StrAppend(&figure.script, "set title ", Quote(panel_title), "\nset xlabel ",
                      Quote(AxisLabel(spectrum.x_axis().empty() ? "w_over_w0" : spectrum.x_axis())),
                      "\nset ylabel '|X| (rad/s)'\nset logscale y\nset format y '10^{%T}'\n",
                      "set yrange [", Full(low), ":", Full(top * 2), "]\n", "plot ",
                      figure.AddFile(std::move(data)), " using 1:2 with lines lw 1 lc rgb '",
                      Color(0), "' notitle\n");
      continue;
    }

    const Sheet sheet = MakeSheet(series, low, transpose);
    const Box cell = GridCell(area, rows, cols, k, surface3d ? Pad{0, 0, 0, 0} : heat_pad);
    absl::StrAppend(&figure.script,
                    surface3d ? Start3dPanel(figure, cell) : StartPanel(figure, cell),
                    k == 0 ? caption_label : "");
    // A heat map keeps its cells at least 2 px wide; a surface keeps few
    // enough facets to be read.
    const int x_limit = surface3d ? 100 : static_cast<int>((cell.right - cell.left) / 2);
    const int y_limit = surface3d ? 160 : static_cast<int>((cell.top - cell.bottom) / 2);
    const PooledAxis px = PoolAxis(sheet.x, x_limit);
    const PooledAxis py = PoolAxis(sheet.y, y_limit);
    // Heat-map cells reach 0.6 px over their upper neighbours: anti-aliasing
    // would leave a hairline seam between exactly abutting boxes.
    const double x_overlap =
        0.6 * (px.high.back() - px.low.front()) / std::max(1.0, cell.right - cell.left);
    const double y_overlap =
        0.6 * (py.high.back() - py.low.front()) / std::max(1.0, cell.top - cell.bottom);
    std::string data;
    int valid = 0;
    for (size_t gx = 0; gx < px.center.size(); ++gx) {
      for (size_t gy = 0; gy < py.center.size(); ++gy) {
        const double v = sheet.Pooled(px, py, gx, gy);
        if (!std::isnan(v)) ++valid;
        if (surface3d) {
          // A grid of scans, one per x, NaN where a facet is left out.
          absl::StrAppend(&data, Full(px.center[gx]), " ", Full(py.center[gy]), " ", Full(v), "\n");
        } else if (!std::isnan(v)) {
          absl::StrAppend(&data, Full(px.center[gx]), " ", Full(py.center[gy]), " ",
                          Full(px.low[gx]), " ", Full(px.high[gx] + x_overlap), " ",
                          Full(py.low[gy]), " ", Full(py.high[gy] + y_overlap), " ", Full(v), "\n");
        }
      }
      if (surface3d) data += "\n";
    }
    if (valid == 0) {
      absl::StrAppend(&figure.script, EmptyPanel(panel_title, "no data"));
      continue;
    }
    const std::string file = figure.AddFile(std::move(data));
    absl::StrAppend(&figure.script, "set title ", Quote(panel_title), "\n", scale);
    if (surface3d) {
      const bool facets = px.center.size() > 1 && py.center.size() > 1;
      const double x_pad = facets ? 0 : 0.5;
      absl::StrAppend(&figure.script, "set xlabel ", Quote(AxisLabel(x_name)), " rotate parallel\n",
                      "set ylabel ", Quote(AxisLabel(y_name)), " rotate parallel\n",
                      "set zlabel '|X| (rad/s)' rotate parallel\n", "set logscale z\nset zrange [",
                      Full(low), ":", Full(top), "]\nset format z '10^{%T}'\n", "set xyplane at ",
                      Full(low), "\nset view 62, 60\nset pm3d depthorder\n",
                      // The colours repeat the labelled z axis.
                      "unset colorbox\n", "set xrange [", Full(px.center.back() + x_pad), ":",
                      Full(px.center.front() - x_pad), "]\n", "set yrange [",
                      Full(py.center.front()), ":", Full(py.center.back()), "]\n", "splot ", file,
                      facets ? " using 1:2:3 with pm3d notitle\n"
                             : " using 1:2:3:3 with lines lw 1.5 lc palette notitle\n");
    } else {
      absl::StrAppend(&figure.script, "set xlabel ", Quote(AxisLabel(x_name)), "\nset ylabel ",
                      Quote(AxisLabel(y_name)),
                      "\nunset grid\nset xtics out nomirror\nset ytics out nomirror\n",
                      "set xrange [", Full(px.low.front()), ":", Full(px.high.back()), "]\n",
                      "set yrange [", Full(py.low.front()), ":", Full(py.high.back()), "]\n",
                      "plot ", file,
                      " using 1:2:3:4:5:6:7 with boxxyerror fs solid 1.0 noborder lc palette "
                      "notitle\n");
    }
  }
  absl::StrAppend(&figure.script, "unset multiplot\n");
  return Render(figure, *format, out_path);
}

}  // namespace clpsweep::client::plot
