#include "client/lyapunov_plot.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/gnuplot.h"

namespace clpsweep::client::plot {
namespace {

using gnuplot::Color;
using gnuplot::Full;
using gnuplot::LegendEntry;
using gnuplot::Quote;
using gnuplot::SeriesLabel;

}  // namespace

absl::Status LargestLyapunovExponent(const v1::Surface& lyap_max, const v1::Surface& lyap_max_std,
                                     const v1::Surface& regime, const std::string& out_path) {
  absl::StatusOr<gnuplot::Format> format = gnuplot::FormatOf(out_path);
  if (!format.ok()) return format.status();
  const std::pair<const v1::Surface*, const char*> checked[] = {
      {&lyap_max, "lambda_1"}, {&lyap_max_std, "lambda_1's spread"}, {&regime, "the regime"}};
  for (const auto& [surface, name] : checked) {
    for (int k = 0; k < surface->series_size(); ++k) {
      const v1::Series& series = surface->series(k);
      if (absl::Status s = gnuplot::CheckSeries(series, k, name); !s.ok()) return s;
      if (series.y_size() > 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            name, " must be a surface over one axis (r), but it has y_axis \"", surface->y_axis(),
            "\""));
      }
    }
  }
  gnuplot::Figure figure;
  std::vector<LegendEntry> legend;
  std::vector<std::string> curves;
  double x_min = std::numeric_limits<double>::infinity(), x_max = -x_min;
  // The task-space exponents (thousands a second) would flatten the
  // self-motion ones (thousandths) onto the zero line: a second panel shows
  // the values below kNearZero in magnitude, at their own scale.
  constexpr double kNearZero = 1.0;  // 1/s
  double near_zero = 0;
  for (int k = 0; k < lyap_max.series_size(); ++k) {
    const v1::Series& series = lyap_max.series(k);
    const v1::Series* spread = gnuplot::TwinSeries(lyap_max_std, series);
    const v1::Series* regimes = gnuplot::TwinSeries(regime, series);
    const std::string color = Color(k);
    // "x y lo hi marker" lines; a blank line at each hole breaks the curve.
    std::string data;
    bool broken = true;
    int valid = 0;
    for (int i = 0; i < series.x_size(); ++i) {
      const double x = series.x(i), y = series.values(i);
      if (!series.done(i) || !std::isfinite(x) || !std::isfinite(y)) {
        if (!broken) data += "\n";
        broken = true;
        continue;
      }
      const double e = spread != nullptr && spread->done(i) ? spread->values(i) : 0.0;
      absl::StrAppend(&data, Full(x), " ", Full(y), " ", Full(y - e), " ", Full(y + e), " ",
                      gnuplot::RegimePointType(regimes, i), "\n");
      broken = false;
      ++valid;
      if (std::abs(y) < kNearZero) near_zero = std::max(near_zero, std::abs(y) + std::abs(e));
      x_min = std::min(x_min, x);
      x_max = std::max(x_max, x);
    }
    if (valid == 0) continue;
    const std::string label = SeriesLabel(series);
    legend.push_back({label.empty() ? "all points" : label,
                      absl::StrCat("with linespoints pt 7 ps 0.7 lw 1.5 lc rgb '", color, "'")});
    const std::string file = figure.AddFile(std::move(data));
    absl::StrAppend(&curves.emplace_back(), file, " using 1:2 with lines lw 1.5 lc rgb '", color,
                    "' notitle");
    if (spread != nullptr) {
      absl::StrAppend(&curves.emplace_back(), file,
                      " using 1:2:3:4 with yerrorbars pt -1 lw 1 lc rgb '", color, "' notitle");
    }
    absl::StrAppend(&curves.emplace_back(), file,
                    " using 1:2:5 with points pt variable ps 0.8 lc rgb '", color, "' notitle");
  }
  if (regime.series_size() > 0) {
    legend.push_back({"PERIODIC", "with points pt 7 ps 0.8 lc rgb '#333333'"});
    legend.push_back({"UNSETTLED", "with points pt 6 ps 0.8 lc rgb '#333333'"});
    legend.push_back({"CHAOTIC", "with points pt 5 ps 0.8 lc rgb '#333333'"});
  }
  const double title_px = 45;
  const double legend_px = legend.empty() ? 0 : gnuplot::LegendWidth(legend);
  figure.width = static_cast<int>(std::max(1000.0, 900 + legend_px));
  const bool zoom = near_zero > 0;
  figure.height = zoom ? 900 : 560;
  const std::string x_axis = lyap_max.x_axis().empty() ? "r" : lyap_max.x_axis();
  figure.script = gnuplot::PageTitle(absl::StrCat(
      "The largest Lyapunov exponent of the control loop against ", gnuplot::Escape(x_axis)));
  const gnuplot::Box area = {0, figure.width - legend_px, 0, figure.height - title_px};
  const int panels = zoom ? 2 : 1;
  for (int panel = 0; panel < panels; ++panel) {
    absl::StrAppend(&figure.script, gnuplot::StartPanel(figure, gnuplot::GridCell(
                                                                    area, panels, 1, panel,
                                                                    gnuplot::Pad())));
    const std::string title =
        panel == 0
            ? "{/Symbol l}_1 of the resolver's map (bars: +- the spread over blocks of the window)"
            : "the same, near zero: the self-motion exponents";
    if (curves.empty()) {
      absl::StrAppend(&figure.script, gnuplot::EmptyPanel(title, "no point has LYAPUNOV"));
      continue;
    }
    const double margin = x_min < x_max ? 0.03 * (x_max - x_min) : 0.5;
    const std::string y_range =
        panel == 0 ? "set offsets 0, 0, graph 0.08, graph 0.08\n"
                   : absl::StrCat("set yrange [", Full(-1.1 * near_zero), ":",
                                  Full(1.1 * near_zero), "]\n");
    absl::StrAppend(&figure.script, "set title ", Quote(title), "\nset xlabel ",
                    Quote(gnuplot::AxisLabel(x_axis)), "\nset ylabel ",
                    Quote("{/Symbol l}_1 (1/s)"), "\nset xrange [", Full(x_min - margin), ":",
                    Full(x_max + margin), "]\n", y_range,
                    "set arrow from graph 0, first 0 to graph 1, first 0 nohead dt 2 lw 1 "
                    "lc rgb '#555555'\nplot ",
                    absl::StrJoin(curves, ", \\\n  "), "\n");
  }
  if (!legend.empty()) {
    absl::StrAppend(&figure.script,
                    gnuplot::LegendPanel(
                        figure, {area.right + 10, figure.width - 5.0, 50, area.top - 40}, legend));
  }
  absl::StrAppend(&figure.script, "unset multiplot\n");
  return gnuplot::Render(figure, *format, out_path);
}

}  // namespace clpsweep::client::plot
