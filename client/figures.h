// The paper's figures and tables from a sweep: what `run --preset` draws
// and what `clpsweep plot` draws on demand.
#ifndef CLPSWEEP_CLIENT_FIGURES_H_
#define CLPSWEEP_CLIENT_FIGURES_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "client/boundaries.h"
#include "client/connection.h"

namespace clpsweep::client {

// Draws the figures and tables of `preset` for the sweep into out_dir (PNG
// and SVG pictures, Markdown and CSV tables) and appends their paths to
// `written`: fig3 phase planes, fig4 dimensions against r, doublet/noise
// Bode magnitudes per robot with Tables I-IV, spectra heat maps and 3-D
// surfaces per robot, dclaw Table V, fig4-lyapunov the largest Lyapunov
// exponent against r.
absl::Status RenderPreset(Connection& c, int64_t sweep_id, const std::string& preset,
                          const std::string& out_dir, std::vector<std::string>* written);

// What a preset refines before its figures are drawn: fig4 locates each
// robot's r_s from the regime to within `tolerance`.
struct PresetRefinement {
  BoundaryQuery query;
  double tolerance = 0;  // m
  int max_rounds = 0;    // points added a robot at most
};
std::optional<PresetRefinement> RefinementOf(const std::string& preset);

struct PlotOptions {
  std::string kind;   // phase, dims, lyapunov, bode, spectrum, spectrum3d, fractional-table,
                      // dclaw-table, map
  int64_t index = 0;  // phase: the point
  int robot = 0;      // bode, spectrum: the robot's index in the sweep
  int joint = 1;      // dims, spectrum: the joint
  // map: the axes and metric of the map to rebuild from the points stored
  // (client/map_sweep.h), for the robot above.
  std::string map_x = "r", map_y = "rho", map_metric = "regime";
  bool map_chaotic = false;
};

// One figure or table into `out` (.png / .svg for pictures, .md / .csv for
// tables).
absl::Status RenderPlot(Connection& c, int64_t sweep_id, const PlotOptions& options,
                        const std::string& out);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_FIGURES_H_
