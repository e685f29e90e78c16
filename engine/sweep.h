// Sweeps (docs/MODEL.md section 7): a grid of points over robots x link_scale x
// resolvers (x dls_lambda or gp_gain) x r x rho x w0 with shared options, expanded and validated as
// a whole, and the canonical key that identifies a point's result across sweeps.
#ifndef CLPSWEEP_ENGINE_SWEEP_H_
#define CLPSWEEP_ENGINE_SWEEP_H_

#include <cstdint>
#include <functional>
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

// An axis of the optional ones (link_scale, dls_lambda, gp_gain) is absent
// when its AxisSpec is empty (no values, no range): then link_scale is 1 and
// each resolver keeps its own parameter.
bool AxisGiven(const AxisSpec& axis);

struct SweepSpec {
  std::string name;
  std::vector<Arm> robots;  // k values or link lists
  std::vector<ResolverOptions> resolvers;
  AxisSpec r, rho, w0;  // m, m, rad/s
  // Axes over the resolvers' parameters and the arms' size, absent unless
  // given (AxisGiven). A dls_lambda axis expands each DLS resolver over its
  // values (the axis sets lambda; other kinds stay single), a gp_gain axis
  // each GP resolver; an axis whose kind no resolver of the sweep has is
  // refused, as is a sweep with two resolvers of that kind. link_scale
  // multiplies every link length of every robot (docs/MODEL.md section 1).
  AxisSpec dls_lambda;         // m, each finite and > 0
  AxisSpec gp_gain;            // each finite and > 0
  AxisSpec link_scale;         // dimensionless, each finite and > 0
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

// Where a point is on the axes beyond robot and resolver: r, rho, w0, the
// scale of the robot's links, and the parameter of its resolver when the
// point sets one (unset: the resolver's own; a parameter of another kind is
// ignored).
struct PointPlace {
  double r = 0, rho = 0, w0 = 0;  // m, m, rad/s
  double link_scale = 1;          // the robot's links times this
  // DLS's lambda, GP's k0; initialised, so that a place written without
  // them leaves them unset without a warning.
  std::optional<double> dls_lambda = std::nullopt, gp_gain = std::nullopt;
};

// One point of an expanded sweep. `index` is its position in the grid, in
// the order robots, link_scale, resolvers, the resolver's parameter
// (dls_lambda or gp_gain), r, rho, w0 (w0 varying fastest); without the
// optional axes, the order robots, resolvers, r, rho, w0 of old.
struct SweepPoint {
  int64_t index = 0;
  int robot_index = 0;  // into SweepSpec::robots (a robot's joints: spec.arm)
  int resolver = 0;     // index into SweepSpec::resolvers
  double r = 0, rho = 0, w0 = 0;
  double link_scale = 1;
  // The resolver's parameter at this point, set for every DLS point
  // (dls_lambda) and GP point (gp_gain), from the axis or the resolver.
  std::optional<double> dls_lambda, gp_gain;
  PointSpec spec;
  std::string key;  // PointKey(spec)
  // Empty for a point to run. Otherwise why the arm cannot reach its circle
  // (the error of ValidatePointSpec): a point of a sweep that skips
  // unreachable points, kept as a hole and never run.
  std::string unreachable;
};

// The spec of the sweep's point at these coordinates: the sweep's shared
// options with one robot (its links times link_scale), one resolver (its
// parameter from `at` when set there) and one (r, rho, w0). Not validated.
// REQUIRES: robot and resolver index into sweep.robots and sweep.resolvers.
PointSpec SweepPointSpec(const SweepSpec& sweep, int robot, int resolver, const PointPlace& at);
// The same with link_scale 1 and the resolver's own parameter.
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

// ExpandSweep in pieces, for a sweep too large to hold whole: the same
// points (indexes, keys, order), handed to `each` in index order at most
// `chunk` at a time as they are made; `each` may take them (move them out).
// An invalid sweep gets the same error as from ExpandSweep, but only once
// every point has been looked at, so chunks may have been handed over by
// then: the caller discards what it got (a store writes them in one
// transaction and rolls it back). An error from `each` stops it and is
// returned.
using SweepChunkSink = std::function<absl::Status(std::vector<SweepPoint>& points)>;
absl::Status ExpandSweepInChunks(const SweepSpec& sweep, const SweepLimits& limits, size_t chunk,
                                 const SweepChunkSink& each);

// The number of points ExpandSweep makes of the sweep, after the same
// checks (the same error for an invalid sweep), without making their keys:
// a sweep too large to store in one go is checked whole by this before any
// of it is stored, then made a range at a time (ExpandSweepRange).
absl::StatusOr<int64_t> CheckSweepPoints(const SweepSpec& sweep, const SweepLimits& limits);

// The points of ExpandSweepInChunks whose indexes are in [begin, end), and
// only those: the same points (indexes, keys), handed to `each` in index
// order at most `chunk` at a time. end may lie past the last point. The
// points outside the range are not looked at. An error from `each` stops it
// and is returned.
absl::Status ExpandSweepRange(const SweepSpec& sweep, const SweepLimits& limits, int64_t begin,
                              int64_t end, size_t chunk, const SweepChunkSink& each);

// The points a sweep gains at new r values (ExtendSweep): for each robot of
// `robots` (indexes into sweep.robots, in that order; empty: every robot),
// the sweep's link scales, every resolver (over its parameter axis), each r
// of `r` and the sweep's rho and w0 values, in grid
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
  // Each initialised, so that a place written with some of them ({.r, .rho})
  // leaves the others unset without a warning.
  std::optional<double> r = std::nullopt;    // m
  std::optional<double> rho = std::nullopt;  // m
  std::optional<double> w0 = std::nullopt;   // rad/s
  // The optional axes.
  std::optional<double> dls_lambda = std::nullopt;  // of the DLS resolver
  std::optional<double> gp_gain = std::nullopt;     // of the GP resolver
  std::optional<double> link_scale = std::nullopt;
};

// The points a sweep gains at the places given (a regime map's points): for
// each place in order, each robot of `robots` (as ExpandSweepAtR), every
// resolver and the place's values (the sweep's values on the axes it leaves
// unset), numbered from first_index on. A place that sets dls_lambda or
// gp_gain has points only for the resolvers of the kinds it sets (a place
// at dls_lambda 0.1 says nothing of a CLP resolver); one that sets a
// parameter no resolver of the sweep takes is refused. Validated as
// ExpandSweepAtR validates, a place given twice (the same values set)
// refused too, as are a non-finite value, a link_scale, dls_lambda or
// gp_gain that is not > 0.
absl::StatusOr<std::vector<SweepPoint>> ExpandSweepAt(const SweepSpec& sweep,
                                                      const std::vector<int>& robots,
                                                      const std::vector<GridPlace>& at,
                                                      int64_t first_index,
                                                      const SweepLimits& limits);

// The canonical key of a point: the hex SHA-256 of an encoding of every input
// that changes its result (the engine version, links (so link_scale, through
// the links it scales), resolver and its parameter, r, rho, w0, dt, the transient options, Nc, q0,
// analysis and experiment options), floats written as hex floats so the encoding is exact. Masses
// are not part of it: no result depends on them.
std::string PointKey(const PointSpec& spec);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_SWEEP_H_
