// Sweeps (docs/MODEL.md section 7): a grid of points over robots x resolvers x r x
// rho x w0 with shared options, expanded and validated as a whole, and the
// canonical key that identifies a point's result across sweeps.
#ifndef CLPSWEEP_ENGINE_SWEEP_H_
#define CLPSWEEP_ENGINE_SWEEP_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "engine/point.h"

namespace clpsweep::engine {

// One axis of the grid: an explicit list of values, or start and stop
// (both included when the step lands on stop) with either a step or a count.
struct AxisSpec {
  std::vector<double> values;
  std::optional<double> start, stop, step;
  std::optional<int64_t> count;
};

// The values of an axis, in order; InvalidArgument naming `name` when the
// axis is empty, mixes a list with a range, has a non-finite value, a step
// that is not > 0 (or a count < 1), stop < start, or more than `max_values`.
absl::StatusOr<std::vector<double>> ExpandAxis(const AxisSpec& axis, absl::string_view name,
                                               int64_t max_values);

// What a point whose circle its arm cannot reach does to a sweep.
enum class UnreachablePoints {
  kRefuse,  // the sweep is refused, the point named among the reasons
  kSkip,    // the point is kept as a hole (SweepPoint::unreachable), the rest run
};

struct SweepSpec {
  std::string name;
  std::vector<Arm> robots;  // k values or link lists
  std::vector<ResolverOptions> resolvers;
  AxisSpec r, rho, w0;         // m, m, rad/s
  double dt = 0.001;           // s
  TransientOptions transient;  // SETTLE by default
  int cycles = 500;
  std::vector<double> q0;             // empty: the arc posture
  AnalysisOptions analyses;           // shared by every point
  ResponseExperiment experiment;      // shared by every point
  int points_per_job = 0;             // 0: chosen by the coordinator
  DcScale dc_scale = DcScale::kMean;  // the DC law's variable; not a point input
  UnreachablePoints unreachable = UnreachablePoints::kRefuse;
};

struct SweepLimits {
  int64_t max_points = 100000;  // per sweep
  int max_reasons = 20;         // reasons listed before "and N more"
};

// One point of an expanded sweep. `index` is its position in the grid, in
// the order robots, resolvers, r, rho, w0 (w0 varying fastest).
struct SweepPoint {
  int64_t index = 0;
  int robot_index = 0;  // into SweepSpec::robots (a robot's joints: spec.arm)
  int resolver = 0;  // index into SweepSpec::resolvers
  double r = 0, rho = 0, w0 = 0;
  PointSpec spec;
  std::string key;  // PointKey(spec)
  // Empty for a point to run. Otherwise why the arm cannot reach its circle
  // (the error of ValidatePointSpec): a point of a sweep that skips
  // unreachable points, kept as a hole and never run.
  std::string unreachable;
};

// The spec of the sweep's point at these coordinates: the sweep's shared
// options with one robot, one resolver and one (r, rho, w0). Not validated.
// REQUIRES: robot and resolver index into sweep.robots and sweep.resolvers.
PointSpec SweepPointSpec(const SweepSpec& sweep, int robot, int resolver, double r, double rho,
                         double w0);

// Expands and validates the whole sweep. InvalidArgument when anything is
// wrong, with every reason found (one per line: the bad axis or option, or
// each invalid point with its coordinates), so a user fixes a spec in one
// go; nothing is returned for a sweep that is partly valid. A point whose
// only fault is that its arm cannot reach the circle is such a reason under
// UnreachablePoints::kRefuse; under kSkip it is returned, marked unreachable.
absl::StatusOr<std::vector<SweepPoint>> ExpandSweep(const SweepSpec& sweep,
                                                    const SweepLimits& limits);

// The points a sweep gains at new r values (ExtendSweep): for each robot of
// `robots` (indexes into sweep.robots, in that order; empty: every robot),
// every resolver, each r of `r` and the sweep's rho and w0 values, in grid
// order, numbered from first_index on. Validated as ExpandSweep validates a
// whole sweep (the same reasons; a robot index or an r value given twice is
// refused), so a point is the same, key included, however it was added.
absl::StatusOr<std::vector<SweepPoint>> ExpandSweepAtR(const SweepSpec& sweep,
                                                       const std::vector<int>& robots,
                                                       const std::vector<double>& r,
                                                       int64_t first_index,
                                                       const SweepLimits& limits);

// A place to add points at (ExtendSweep's `at`): the axes set take these
// values, the others each value of the sweep's own axis.
struct GridPlace {
  std::optional<double> r, rho, w0;  // m, m, rad/s
};

// The points a sweep gains at the places given (a regime map's points): for
// each place in order, each robot of `robots` (as ExpandSweepAtR), every
// resolver and the place's values (the sweep's values on the axes it leaves
// unset), numbered from first_index on. Validated as ExpandSweepAtR
// validates, a place given twice (the same values set) refused too.
absl::StatusOr<std::vector<SweepPoint>> ExpandSweepAt(const SweepSpec& sweep,
                                                      const std::vector<int>& robots,
                                                      const std::vector<GridPlace>& at,
                                                      int64_t first_index,
                                                      const SweepLimits& limits);

// The canonical key of a point: the hex SHA-256 of an encoding of every input
// that changes its result (the engine version, links, resolver and its
// parameter, r, rho, w0, dt, the transient options, Nc, q0, analysis and experiment options),
// floats written as hex floats so the encoding is exact. Masses are not part
// of it: no result depends on them.
std::string PointKey(const PointSpec& spec);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_SWEEP_H_
