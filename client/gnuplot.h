// Drawing with gnuplot, the layer under the figures of client/plot.h: a
// figure's data files and script, its panels and legend, the text helpers
// that keep data from being read as markup, and Render, which runs gnuplot
// and moves the picture into place only once it is whole.
//
// Thread-compatible: calls share no state and may run concurrently.
#ifndef CLPSWEEP_CLIENT_GNUPLOT_H_
#define CLPSWEEP_CLIENT_GNUPLOT_H_

#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "clpsweep/v1/clpsweep.pb.h"

namespace clpsweep::client::gnuplot {

// OK when an executable `gnuplot` is on PATH; FAILED_PRECONDITION with an
// install hint otherwise.
absl::Status CheckGnuplot();

// ---------------------------------------------------------------- text

// The n-th of ten distinguishable colours (the "tab10" set), cycled.
std::string Color(size_t index);

// `text` with every character that gnuplot's enhanced mode would interpret
// escaped, and control characters made spaces: it prints as written.
std::string Escape(absl::string_view text);

// A gnuplot single-quoted string holding `markup` (enhanced text: parts
// taken from data must have gone through Escape).
std::string Quote(absl::string_view markup);

// A number for titles and tables (4 significant digits, "n/a" if not finite),
// and for data files (round-trip exact, "NaN" if not finite).
std::string Short(double v);
std::string Full(double v);

std::string RobotName(int joints);                 // "3R"
std::string ResolverLabel(v1::Resolver resolver);  // "CLP", "" for an unknown one

// The label of an axis of a surface, with its unit, as markup.
std::string AxisLabel(absl::string_view axis);

// A series' name from its labels, as markup: "3R", "3R, ρ = 0.1 m".
std::string SeriesLabel(const v1::Series& series);

// A metric's name as markup ("dim_c" is dim_C), or `fallback` when empty.
std::string MetricLabel(absl::string_view metric, absl::string_view fallback);

// ---------------------------------------------------------------- figures

enum class Format { kPng, kSvg };

// The format a path's extension names (.png or .svg, any case);
// INVALID_ARGUMENT otherwise.
absl::StatusOr<Format> FormatOf(const std::string& path);

// A picture ready to render: its data files and the script that draws them.
// The script runs after the terminal is set, with the gnuplot string
// variable `dir` naming the directory of the data files.
struct Figure {
  int width = 1000;  // px
  int height = 700;
  std::vector<std::pair<std::string, std::string>> files;  // name, contents
  std::string script;

  // Adds a data file; returns the gnuplot expression of its path.
  std::string AddFile(std::string contents) {
    std::string name = absl::StrCat("data", files.size(), ".dat");
    std::string expression = absl::StrCat("dir.'/", name, "'");
    files.emplace_back(std::move(name), std::move(contents));
    return expression;
  }
};

// Where a panel's plot border lies, in pixels from the bottom left.
struct Box {
  double left, right, bottom, top;
};

// Room kept around a panel's border for tics, labels and the title, in px.
struct Pad {
  double left = 85, right = 25, bottom = 62, top = 40;
};

// The border of cell `index` (row-major, from the top left) of a rows x cols
// grid over `area`, with `pad` around each border.
Box GridCell(const Box& area, int rows, int cols, int index, const Pad& pad);

// Starts a panel on `box`: every setting back to its default, then the
// border placed there.
std::string StartPanel(const Figure& figure, const Box& box);

// Starts a 3-D panel in `cell` (the whole cell: gnuplot keeps its own margins
// around a 3-D plot, and screen margins would distort it).
std::string Start3dPanel(const Figure& figure, const Box& cell);

// A panel with nothing to show but `message`.
std::string EmptyPanel(absl::string_view title, absl::string_view message);

struct LegendEntry {
  std::string title;  // markup
  std::string style;  // e.g. "with points pt 7 lc rgb '#1f77b4'"
};

// The width in px of a legend column that holds `entries`.
double LegendWidth(const std::vector<LegendEntry>& entries);

// A panel on `box` that draws only the legend of `entries`.
std::string LegendPanel(const Figure& figure, const Box& box,
                        const std::vector<LegendEntry>& entries);

// The page's title over a multiplot.
std::string PageTitle(absl::string_view markup);

// Room kept at the bottom of a page for its caption, px.
inline constexpr double kCaptionPx = 28;

// The caption of a page (`markup`: what the picture is of, e.g. the robot,
// joint, rho, w0, cycles, transient and engine version) as a label on the
// strip of kCaptionPx at the page's bottom; given inside the first panel
// (after its StartPanel), whose plot draws it. Empty for empty markup.
std::string CaptionLabel(const Figure& figure, absl::string_view markup);

// Renders `figure` into out_path in `format`, with the contract of
// client/plot.h: data and script in a fresh private directory, gnuplot under
// a time limit, the picture checked non-empty and only then moved over
// out_path, the directory removed on every path.
absl::Status Render(const Figure& figure, Format format, const std::string& out_path);

// ---------------------------------------------------------------- data

// "x y" lines of the finite pairs; a blank line at each hole, which breaks a
// gnuplot curve there. Counts the pairs written into `*valid`.
std::string CurveData(const std::vector<double>& x, const std::vector<double>& y,
                      const std::vector<bool>& ok, int* valid);

// The series of `surface` with the label (SeriesLabel) and x of `of`: the
// uncertainty or regime that belongs to a curve; null when there is none.
const v1::Series* TwinSeries(const v1::Surface& surface, const v1::Series& of);

// The marker of a regime value (0 PERIODIC: filled circle 7, 1 UNSETTLED:
// open circle 6, 2 CHAOTIC: filled square 5) at cell i, or the filled
// circle without a regime.
int RegimePointType(const v1::Series* regime, int i);

// INVALID_ARGUMENT, naming `what` and the series, unless the series has one
// value and one done flag a cell.
absl::Status CheckSeries(const v1::Series& series, int index, absl::string_view what);

}  // namespace clpsweep::client::gnuplot

#endif  // CLPSWEEP_CLIENT_GNUPLOT_H_
