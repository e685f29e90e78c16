// Pictures of sweep results (the paper's Figs. 3-10) drawn by gnuplot
// (client/gnuplot.h draws; client/fit_tables.h has Tables I-V).
//
// Every picture function renders `out_path`, whose extension picks the format
// (".png" or ".svg", case-insensitive; anything else is INVALID_ARGUMENT). It
// writes the data files and a gnuplot script into a fresh private temporary
// directory, runs the `gnuplot` found on PATH under a time limit, checks that
// the picture is non-empty and only then moves it over `out_path`: on any
// error `out_path` is left as it was (absent or the old file) and nothing
// else is left behind; the temporary directory is always removed.
//
// Errors, checked in this order:
//   INVALID_ARGUMENT     bad extension, or inconsistent input (sizes that do
//                        not match, a surface of the wrong shape);
//   FAILED_PRECONDITION  the input holds nothing to draw (a point without a
//                        phase plane, no point with a frequency response);
//   NOT_FOUND            the directory of `out_path` does not exist;
//   FAILED_PRECONDITION  gnuplot is not installed (the message says how);
//   DEADLINE_EXCEEDED    gnuplot ran past its time limit;
//   INTERNAL             gnuplot failed (its last error lines are quoted) or
//                        wrote an empty picture; other I/O errors as UNAVAILABLE.
//
// Holes (done = false, or a non-finite value) are never drawn as zeros: they
// break curves and leave cells blank. Thread-compatible: calls share no state
// and may run concurrently.
#ifndef CLPSWEEP_CLIENT_PLOT_H_
#define CLPSWEEP_CLIENT_PLOT_H_

#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "client/gnuplot.h"
#include "clpsweep/v1/clpsweep.pb.h"

namespace clpsweep::client::plot {

using gnuplot::CheckGnuplot;

// Fig. 3: one panel per joint with a phase plane, q_i (rad) against qd_i
// (rad/s). The page title gives the robot, resolver, r, rho, w0 and dim_L;
// each panel's title gives its joint and dim_C. FAILED_PRECONDITION when no
// joint of `point` has phase-plane samples.
// `caption` (markup, may be empty) goes on the page's bottom line, as it
// does for every figure here.
absl::Status PhasePlanes(const v1::PointCoordinates& at, const v1::PointResult& point,
                         const std::string& out_path, const std::string& caption = "");

// What Fig. 4 draws besides its curves. The uncertainty surfaces are over
// the same series and x as the curves they belong to (a series without its
// twin here, or with other x, is drawn without bars): dim_C's slope standard
// error as bars of +- one error, dim_L's block spread as bars from its
// minimum to its maximum. Each boundary is a robot's r_s (the change of
// regime along r), drawn in both panels as a dashed line at r_s over a band
// from lo to hi, in the colour of the series whose label it names. The
// legend explains the markers and the bars it draws.
struct RegimeMark {
  std::string label;               // a series label, as SeriesLabel gives it ("3R")
  double r_s = 0, lo = 0, hi = 0;  // m
};
struct DimensionsExtras {
  v1::Surface dim_c_stderr, dim_l_min, dim_l_max;
  // The regime surface (0 PERIODIC, 1 UNSETTLED, 2 CHAOTIC): each point
  // drawn as a filled circle, an open circle or a filled square.
  v1::Surface regime;
  std::vector<RegimeMark> boundaries;
};

// Fig. 4: two stacked panels against the surfaces' x axis (r, m): dim_C on
// top, dim_L below, one curve per series (per robot), named from the series
// labels ("3R"), with one shared legend beside the panels; a series keeps its
// colour in both panels. Both surfaces must be one-axis surfaces (no y), and
// so must the extras'. The one-joint form of DimensionsByJoint.
absl::Status Dimensions(const v1::Surface& dim_c, const v1::Surface& dim_l,
                        const std::string& out_path, const DimensionsExtras& extras = {});

// Fig. 4 with every joint: a dim_C panel for each entry of `dim_c` (with
// its standard errors from the same entry of `dim_c_stderr`, when given),
// titled by `joints` (the joint numbers, 1-based, one per entry), then the
// dim_L panel. Series whose label is in `reference` (the 2R arm, which the
// paper does not plot: two joints follow a planar circle without
// redundancy) are drawn dashed and named "(reference)" in every panel, and
// their dim_L, far larger near r_s, gets a panel and a scale of its own so
// that it does not squash the others'. Panels are laid out two a row when
// there are more than two. `caption` (markup) is the page's bottom line.
struct DimensionsByJointInput {
  std::vector<v1::Surface> dim_c, dim_c_stderr;
  std::vector<int> joints;
  v1::Surface dim_l;
  DimensionsExtras extras;  // its dim_c_stderr is unused here
  std::vector<std::string> reference;
  std::string caption;
};
absl::Status DimensionsByJoint(const DimensionsByJointInput& input, const std::string& out_path);

// Figs. 5-8, one robot: one panel per joint 1..`joints`, 20 log10 |G_i| (dB)
// against w (rad/s, log axis). The measured bands of each point are drawn as
// dots in the point's colour ("rho = ..."; r, w0 or the resolver are added
// when the points differ in them), and where the joint has a fit, the model
// (21) |G| = k |(jw)^alpha + a| / |(jw)^alpha + b| as a line of the same
// colour over the point's measured range. `title` (may be empty) heads the
// page. INVALID_ARGUMENT for joints < 1 or no points; FAILED_PRECONDITION
// when no point has a response for any of the joints.
absl::Status Bode(const std::vector<std::pair<v1::PointCoordinates, v1::PointResult>>& points,
                  int joints, const std::string& title, const std::string& out_path,
                  const std::string& caption = "");

// Figs. 9-10: the spectrum magnitude |X| (rad/s) over the surface's two axes
// (normally r and w/w0, either way round), on a logarithmic scale shared by
// every series: from the smallest positive value (but no lower than 1e-12 of
// the largest; smaller values take the bottom of the scale) to the largest.
// Zeros and holes are left blank, never drawn as zeros.
//   `surface3d` false: a heat map, x across and y up as the surface has
//     them, with a log colour box.
//   `surface3d` true: a pm3d surface over a log z axis, w/w0 going back and
//     the other axis across, reversed so that its first values are in front
//     (the view that shows the broadband spectra of small r in front of the
//     harmonic ridges instead of hidden behind them).
// Several series are drawn as panels of the one file, each titled by its
// labels ("3R"). Cells are max-pooled along an axis with more of them than
// the picture can show (heat map: cells at least 2 px; surface: at most 160
// facets along w/w0 and 100 along the other axis), so that narrow harmonic
// peaks stay visible. A one-axis spectrum is drawn, in either mode, as a
// curve of |X| (log y) against w/w0.
// `title` (markup; empty: "Spectrum magnitude") heads the page.
absl::Status SpectrumMap(const v1::Surface& spectrum, bool surface3d, const std::string& out_path,
                         const std::string& title = "", const std::string& caption = "");

}  // namespace clpsweep::client::plot

#endif  // CLPSWEEP_CLIENT_PLOT_H_
