// Surfaces and fit tables of a sweep (docs/MODEL.md sections 6 and 7): what the
// coordinator's GetSurface and GetFitTable answer, built from the points the
// store returns. Pure functions of their inputs: no store, clock or RPC here,
// and safe to call from many threads at once.
//
// Axes. A point has five grid axes; each has an identity (which grid entry
// the point is on) and a value (what the surface's x or y carries):
//   robot     identity: the robot's index in the sweep; value: its joints.
//             Labelled by the joints ("3"), or "3#1" (joints#index) when two
//             robots of the points have the same number of joints.
//   resolver  identity and value: the resolver's index in the sweep (a
//             surface's x and y are numbers). Labelled by the name ("clp"), or
//             "dls#2" (name#index) when two resolvers share a kind. When
//             resolver is the x or y axis, each series also carries, for each
//             value v of that axis, the label "resolver.v" -> the name, e.g.
//             "resolver.0" -> "clp".
//   r, rho, w0  identity and value: the coordinate (m, m, rad/s), labelled by
//             its shortest round-trip decimal form ("0.1", "2.5").
//   link_scale, dls_lambda, gp_gain  the optional axes (engine/sweep.h),
//             likewise: the robot's link scale (1 unless the sweep has the
//             axis), the DLS point's lambda (m), the GP point's gain. A point
//             of another resolver (or one stored before schema 4) has no
//             dls_lambda (gp_gain), labelled "none": a surface over that axis
//             is over the points that have it (NOT_FOUND when none has), and
//             no filter value matches it. These axes split a surface only
//             where one robot (link_scale) or one resolver takes several of
//             their values, i.e. where the sweep has the axis, so the series
//             of a sweep without them are as they were.
// and the spectrum has a sixth, w_over_w0 (w/w0, dimensionless), the ratio
// array of the points' spectra.
//
// Filters (GetSurfaceRequest.where, axis -> value), applied one after the
// other in the order of the axis names:
//   robot     "3": the robots with 3 joints; "#1": the robot of index 1.
//   resolver  "clp" (any case): the resolvers of that kind; "#1": index 1.
//   r, rho, w0, link_scale, dls_lambda, gp_gain  a decimal number, matched
//             with a relative tolerance of 1e-9 (so "0.3" matches a range's
//             0.30000000000000004).
// A filter may name the x or y axis (it then narrows that axis). An axis
// other than x and y on which the remaining points still take more than one
// identity splits the surface into one Series per combination, labelled by
// those axes (labels[axis] = the label above); the series are ordered by the
// identities of those axes, numerically, in the order robot, resolver, r,
// rho, w0, link_scale, dls_lambda, gp_gain. With no such axis there is one series with no axis
// labels.
#ifndef CLPSWEEP_SERVER_SURFACE_H_
#define CLPSWEEP_SERVER_SURFACE_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "server/store.h"

namespace clpsweep::server {

// The surface of one metric over one or two axes of a sweep (docs/MODEL.md section
// 7): Fig. 4 is dim_c (joint j) and dim_l against r, one series per robot;
// Figs. 9-10 are "spectrum" (|X_joint| over r and w_over_w0).
//
// Metrics. Per point: dim_l, lambda1, lambda2, drift_norm,
// tracking_error_max, mu_min, mu_mean, mu_max; with LYAPUNOV, lyap_max (the
// largest exponent, 1/s), lyap_max_cycle (per cycle), lyap_max_std (its
// spread over blocks, 1/s), lyap_sum (1/s) and kaplan_yorke. Per joint (request.joint(),
// 1-based, 0 meaning 1): dim_c, dim_c_r2, drift, dc, spectrum. The joint is
// ignored by per-point metrics; for a per-joint metric it must not exceed
// the joints of any robot left after the filters (INVALID_ARGUMENT
// otherwise: filter the robot axis to look at a joint only some robots have).
//
// Each Series has x (sorted, unique), y (sorted, unique; empty for a one-axis
// surface), and values and done of x.size() * max(1, y.size()) cells,
// values[iy * x.size() + ix]. A cell is done when its point has a result of
// status OK in which the metric exists and is finite (dim_l is absent when
// undefined, dim_c and spectrum when their analysis was off); every other
// cell is a hole: done false and value NaN, never 0 (a pending point,
// FAILED, SINGULAR or DIVERGED, a metric absent). For scalar metrics, present
// marks the cells that have a point (done or not), so that a hole where the
// sweep has a point tells from a combination of x and y it has none at (a
// regime map's points are scattered over the plane); empty for the spectrum.
//
// Spectrum: one of x_axis and y_axis must be w_over_w0 (and no other metric
// may use that axis); the other is a grid axis or, with x_axis w_over_w0 and
// no y_axis, absent (then every grid axis with several values splits, one
// series per point). A series' w/w0 grid is the ratio array of its first
// point, in index order, that has the spectrum; every other point of the
// series that has one must have the same array (each entry within a relative
// 1e-9), as points sharing dt, cycles and the spectrum options do, or the
// call fails with FAILED_PRECONDITION naming both points: nothing is
// resampled, filter or split the axes so that one series shares one grid. A
// series none of whose points has the spectrum has an empty w/w0 axis (no
// cells). Needs points loaded with their arrays (GetSweepPoints with
// with_arrays true); without them every cell is a hole.
//
// Errors:
//   INVALID_ARGUMENT  an unknown metric (the message lists the known ones);
//                     x_axis missing or unknown, y_axis unknown or equal to
//                     x_axis, a filter on an unknown axis or with a value
//                     that does not parse; a spectrum without w_over_w0, or
//                     w_over_w0 with another metric; joint < 0 or too large.
//   NOT_FOUND         a filter no remaining point matches; the message names
//                     the axis and the values the remaining points take.
//   FAILED_PRECONDITION  two points of one series fall in one cell (two
//                     robots with the same joints on a robot axis: filter
//                     robot=#index); spectra of one series on different grids.
// No points at all give a surface without series.
absl::StatusOr<clpsweep::v1::Surface> BuildSurface(const std::vector<StoredPoint>& points,
                                                   const clpsweep::v1::GetSurfaceRequest& request);
// The same, and for each series (in order) and each of its cells the index
// in the sweep of the point in that cell, -1 for a cell no point is on (for
// the spectrum, every w/w0 cell of a point gets its index). The dashboard
// links each plotted value to its point with these.
absl::StatusOr<clpsweep::v1::Surface> BuildSurface(const std::vector<StoredPoint>& points,
                                                   const clpsweep::v1::GetSurfaceRequest& request,
                                                   std::vector<std::vector<int64_t>>* cell_points);

// The points of a sweep with these axes that a surface of `request` can
// use: on each of r, rho and w0 that a filter names, the values it matches
// (the others unlisted). Every point BuildSurface keeps is among them, so a
// surface reads those (Store::GetSweepPointsAt) rather than the sweep.
PointSelection SurfaceSelection(const clpsweep::v1::GetSurfaceRequest& request,
                                const SweepAxes& axes);
// BuildSurface over a part of a sweep's points that holds all those
// SurfaceSelection picks, labelled (robot "3#1", resolver "dls#2") as over
// the whole sweep, whose axes are `axes`: the same surface as over every
// point of the sweep whenever some point of `points` matches every filter.
// When none does (NOT_FOUND, or no series), read the whole sweep for the
// error the whole sweep gives.
absl::StatusOr<clpsweep::v1::Surface> BuildSurface(const std::vector<StoredPoint>& points,
                                                   const clpsweep::v1::GetSurfaceRequest& request,
                                                   const SweepAxes& axes);
// The same, with each cell's point as the overload with cell_points gives.
absl::StatusOr<clpsweep::v1::Surface> BuildSurface(const std::vector<StoredPoint>& points,
                                                   const clpsweep::v1::GetSurfaceRequest& request,
                                                   const SweepAxes& axes,
                                                   std::vector<std::vector<int64_t>>* cell_points);

// The metrics BuildSurface knows, in the order its error message lists them.
struct SurfaceMetric {
  std::string name;
  bool per_joint = false;  // takes request.joint()
  bool spectrum = false;   // over w_over_w0
};
std::vector<SurfaceMetric> SurfaceMetrics();

// The table of fits (docs/MODEL.md sections 5 and 6, Tables I-V), from the points with
// a result of status OK; points without one are skipped. FitRow.robot is the
// robot's joints (as PointCoordinates.robot), joint is 1-based.
//
// "fractional" rows (21) first, in point order then joint order: one per
// joint with a frequency response, with r and rho set and params k, a, b,
// alpha, rms_db, or, when the fit is empty, no fit params and error set (the
// engine's fit_error, or "the fit was not run").
//
// Then "dc_law" rows (22), one group per robot, resolver and w0 (a law is
// about one arm under one resolver at one w0; for the usual sweep of one
// resolver and one w0 this is one group per robot), groups ordered by robot
// index, resolver index and w0, and within a group by joint:
// - the fit over every OK point's (r, rho, dc), with r and rho 0 and params
//   a, b, c, d, rms_ln, points; present when the group's grid (its points,
//   pending ones included) has at least 3 r and 2 rho values, since (22) is
//   not determined by a smaller grid;
// - after it, one row per rho of the grid (ascending, rho set) at which the
//   grid has at least 3 r values, fitted over that rho's points with d fixed
//   at the all-rho fit's d (params as above, d the fixed value).
// A fit that fails (too few OK points, say) gives its row with error set and,
// of the fit's params, only "points"; a per-rho row whose all-rho fit failed has error
// "no all-rho fit to take d from: ...". Samples with a dc that is not finite
// and > 0 (ln dc undefined) are left out, and "points" counts the samples
// fitted.
//
// Every row, of either kind, also has the params robot_index,
// resolver_index and w0, so rows of different robots with the same joints,
// of different resolvers or of different w0 stay apart; fractional rows also
// have index, the point's index in the sweep.
//
// The DC law fits options.dc_scale's variable: each point's dc (MEAN), or
// dc T_record (INTEGRAL) with T_record = N dt, N the samples of
// options.cycles cycles at the point's w0 (the window's record); its rows
// say which in the param dc_integral (0 or 1).
//
// Never fails at present; a StatusOr so that a later check can.
struct FitTableOptions {
  engine::DcScale dc_scale = engine::DcScale::kMean;
  int cycles = 500;   // Nc of the sweep, for INTEGRAL
  double dt = 0.001;  // s, for INTEGRAL
};
absl::StatusOr<std::vector<clpsweep::v1::FitRow>> BuildFitTable(
    const std::vector<StoredPoint>& points, const FitTableOptions& options = {});

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_SURFACE_H_
