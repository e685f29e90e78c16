// The paper's figures and tables from a sweep: what `run --preset` draws
// and what `clpsweep plot` draws on demand.
#ifndef CLPSWEEP_CLIENT_FIGURES_H_
#define CLPSWEEP_CLIENT_FIGURES_H_

#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "client/boundaries.h"
#include "client/results_source.h"

namespace clpsweep::client {

// Draws the figures and tables of `preset` for the sweep into out_dir (PNG
// and SVG pictures, Markdown and CSV tables) and appends their paths to
// `written`: fig3 phase planes, fig4 dimensions against r, doublet/noise
// Bode magnitudes per robot with Tables I-IV, spectra heat maps and 3-D
// surfaces per robot, dclaw Table V, fig4-lyapunov the largest Lyapunov
// exponent against r.
absl::Status RenderPreset(ResultsSource& c, int64_t sweep_id, const std::string& preset,
                          const std::string& out_dir, std::vector<std::string>* written);

// The pictures that fit a sweep of one's own (`run` without --preset), into
// out_dir as PNG and SVG, their paths appended to `written`: Fig. 4's
// dimensions against r (every joint) with DIMENSIONS and more than one r; a
// spectrum map per robot with SPECTRUM and more than one r; the phase planes
// of point 0 with PHASE_PLANE; the Bode magnitudes of each robot and the
// fractional table with DOUBLET or NOISE. A picture that cannot be drawn
// (gnuplot missing, no point OK) is said in `skipped`, with the reason, and
// the rest are drawn: the run's results stand without them.
void RenderSweep(ResultsSource& c, int64_t sweep_id, const v1::SweepSpec& spec,
                 const std::string& out_dir, std::vector<std::string>* written,
                 std::vector<std::string>* skipped);

// What a preset refines before its figures are drawn: fig4 locates each
// robot's r_s from the regime to within `tolerance`.
struct PresetRefinement {
  BoundaryQuery query;
  double tolerance = 0;  // m
  int max_rounds = 0;    // points added a robot at most
};
std::optional<PresetRefinement> RefinementOf(const std::string& preset);

// How robots are named, everywhere in the client (docs/SWEEP-FORMAT.md, "Naming robots, joints and
// points"): by their joints, "3" or "3R" (the arms of 3 joints), or by their place in the sweep
// file's `robots` list counted from 0, "#1" (the second robot), which tells
// apart two arms of as many joints. Joints count from 1 (joint 1 is at the
// base), points from 0.
//
// The robots of the sweep `text` names, as (index into the spec's robots,
// joints): every robot for an empty text. INVALID_ARGUMENT for a text that
// is neither form, NOT_FOUND for one no robot matches (both messages list
// the sweep's robots).
absl::StatusOr<std::vector<std::pair<int, int>>> SelectRobots(ResultsSource& c, int64_t sweep_id,
                                                              const std::string& text);
// The surface filter (robot=VALUE) for a robot's name: "3R" is "3".
std::string RobotFilter(const std::string& text);

struct PlotOptions {
  std::string kind = {};  // phase, dims, lyapunov, bode, spectrum, spectrum3d, fractional-table,
                          // dclaw-table, map
  int64_t index = 0;      // phase: the point
  // dims: the robots drawn (every one when empty); bode, spectrum: the one
  // robot (the first when empty). Named as SelectRobots reads it.
  std::string robot = {};
  int joint = 0;  // dims: the joint (0: every joint); spectrum: the joint (0: joint 1)
  std::map<std::string, std::string> where = {};  // dims, spectrum: AXIS=VALUE filters
  // map: the axes and metric of the map to rebuild from the points stored
  // (client/map_sweep.h), for the robot above.
  std::string map_x = "r", map_y = "rho", map_metric = "regime";
  bool map_chaotic = false;
};

// One figure or table into `out` (.png / .svg for pictures, .md / .csv for
// tables).
absl::Status RenderPlot(ResultsSource& c, int64_t sweep_id, const PlotOptions& options,
                        const std::string& out);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_FIGURES_H_
