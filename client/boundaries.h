// Regime boundaries along r over a coordinator's sweep: located from the
// points stored (for the figures), or refined by adding points where the
// metric changes (the r_s finder of `clpsweep refine` and of the fig4
// preset).
#ifndef CLPSWEEP_CLIENT_BOUNDARIES_H_
#define CLPSWEEP_CLIENT_BOUNDARIES_H_

#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/connection.h"
#include "client/refine.h"

namespace clpsweep::client {

struct BoundaryQuery {
  // The metric along r (a surface metric: regime, dim_c, drift, ...), of
  // joint `joint` for per-joint metrics.
  std::string metric = "regime";
  int joint = 1;
  // The other axes, fixed (the robot is set per robot).
  std::map<std::string, std::string> where;
  double r_min = -1, r_max = -1;  // search only r in [r_min, r_max]; < 0: no bound
  // The metric's log10 (values <= 0 are holes): for a drift or a step,
  // which span decades between the regimes.
  bool log = false;
};

// One robot's boundary: the bracket, or why there is none (NOT_FOUND: one
// regime only; or the error of the refinement).
struct RobotBoundary {
  int robot = 0;   // index into the sweep's robots
  int joints = 0;  // its joints
  absl::StatusOr<Bracket> bracket = absl::UnknownError("not located");
  int added = 0;  // points added by the refinement
};

// The metric along r for one robot, as samples (holes for points not
// computed or not OK). FAILED_PRECONDITION when the other axes leave more
// than one curve.
absl::StatusOr<std::vector<Sample>> SamplesAlongR(ResultsSource& c, int64_t sweep_id, int robot,
                                                  const BoundaryQuery& query);

// Each robot's boundary in the points the sweep has now (no point added).
absl::StatusOr<std::vector<RobotBoundary>> LocateBoundaries(ResultsSource& c, int64_t sweep_id,
                                                            const BoundaryQuery& query);

// Each robot's boundary, refined to `tolerance` (m) with at most
// `max_rounds` points a robot, added through ExtendSweep (so the cache and
// exactly-once hold) after the sweep has ended. A robot whose points show
// one regime has a NOT_FOUND bracket; other errors stop the call.
absl::StatusOr<std::vector<RobotBoundary>> RefineBoundaries(Connection& c, int64_t sweep_id,
                                                            const BoundaryQuery& query,
                                                            double tolerance, int max_rounds);

// "3R: r_s = 1.0125 m, bracket [1.0000, 1.0250] m (regime 2 below, 0.4 above,
// significance 12.3; 2 points added)", or the robot's reason for none.
std::string FormatBoundary(const RobotBoundary& boundary, const std::string& metric);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_BOUNDARIES_H_
