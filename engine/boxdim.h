// Box-counting dimension of a planar sample set (docs/MODEL.md section 4, dim_C, the
// paper's (20)): the slope of ln N(eps) against ln(1/eps), where N(eps) counts
// the boxes of side eps = 2^-j of the unit square that the normalised samples
// touch.
//
// The two coordinates are normalised independently to [0, 1] by their min and
// max over the samples, so the result does not depend on units or offsets. The
// boxes are half open, [i eps, (i + 1) eps) on each axis, except that the last
// box of each axis also holds the value 1.
//
// In polyline mode a box counts when it holds a point of any segment between
// consecutive samples, decided exactly: the traversal compares crossing
// parameters with an exact orientation predicate, so a segment that runs
// through a grid corner marks exactly the boxes holding a point of it under the
// half-open rule, whichever way it is traversed. The traversal is done once, at
// the finest level j_max, into a bitmap; the grids of eps = 2^-j nest, so each
// coarser count is the bitmap OR-reduced over 2 x 2 children, which equals a
// direct count at that level.
//
// Thread safety: the free function keeps no state and may be called from many
// threads at once. A BoxCounter holds a scratch bitmap and must not be used by
// two threads at once; give each thread its own. Results are the same bits on
// every run and thread.
#ifndef CLPSWEEP_ENGINE_BOXDIM_H_
#define CLPSWEEP_ENGINE_BOXDIM_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace clpsweep::engine {

// The levels counted: eps = 2^-j for j = j_min .. j_max.
struct BoxCountOptions {
  // Coarsest level. Default 2 (a 4 x 4 grid), docs/MODEL.md section 4.
  int j_min = 2;
  // Finest level. Default 10 (a 1024 x 1024 grid). The scratch bitmap holds
  // 4^j_max bits: 128 KiB at 10, 2 MiB at the largest allowed, 12.
  int j_max = 10;
};

// OK when 1 <= j_min < j_max <= 12 (at least two levels, so the fit has a
// slope); otherwise InvalidArgument saying which bound fails.
absl::Status ValidateBoxCountOptions(const BoxCountOptions& options);

// The count at one level.
struct BoxCount {
  int j = 0;
  double eps = 0;     // 2^-j, exact.
  int64_t count = 0;  // Boxes of side eps touched; >= 1.
};

struct BoxDimension {
  // Least-squares slope of ln(count) against ln(1/eps) over the levels.
  double dim = 0;
  // Coefficient of determination of that fit, 1 - SS_res / SS_tot; 1 when
  // every level has the same count (SS_tot = 0: the fit is exact).
  double r2 = 0;
  // The standard error of dim as a least-squares slope,
  // sqrt(SS_res / (n - 2) / sum (u - mean u)^2) over the n levels, u =
  // ln(1/eps); empty for n = 2 (the line through two points has no error).
  // It measures how straight the log-log plot is, not how far the finite
  // levels are from the limit eps -> 0.
  std::optional<double> stderr_dim;
  // One entry per level, j ascending from j_min to j_max.
  std::vector<BoxCount> counts;
};

enum class BoxGeometry {
  // The samples are consecutive vertices of a polyline; every box a segment
  // passes through counts. Needs at least 2 samples.
  kPolyline,
  // Each sample is an isolated point; only the box holding it counts. Needs at
  // least 1 sample.
  kPoints,
};

// A reusable workspace for box counting: it keeps its bitmap between calls, so
// a caller counting many curves (each joint of each trajectory) allocates only
// on the first call, or when j_max grows.
//
// Not thread safe: one BoxCounter per thread.
class BoxCounter {
 public:
  BoxCounter() = default;

  // Same contract as BoxCountingDimension below. The result does not depend on
  // what the counter was used for before.
  absl::StatusOr<BoxDimension> Count(absl::Span<const double> x, absl::Span<const double> y,
                                     BoxGeometry geometry, const BoxCountOptions& options);

 private:
  // 4^j_max bits in Z (Morton) order, so that the four children of a box at
  // the next coarser level are four adjacent bits.
  std::vector<uint64_t> bits_;
  // Scratch for one block of grid coordinates, x then y, and of their boxes.
  std::vector<double> grid_;
  std::vector<int32_t> boxes_;
};

// The box-counting dimension of the samples (x[n], y[n]).
//
// REQUIRES nothing of the caller; every condition below is checked:
//   x.size() == y.size(); at least 2 samples for kPolyline, 1 for kPoints;
//   every value finite; ValidateBoxCountOptions(options) is OK.
// A violated condition gives InvalidArgument naming it (and, for a non-finite
// value, its axis and index).
//
// An axis whose range (max - min) is below 1e-12 maps every sample to 0, so a
// constant coordinate gives the dimension of the other one alone.
//
// Exactness: the traversal is exact for the normalised coordinates as doubles,
// provided no product of two grid coordinates underflows (each normalised
// value is 0 or above about 1e-146); below that it stays deterministic.
absl::StatusOr<BoxDimension> BoxCountingDimension(absl::Span<const double> x,
                                                  absl::Span<const double> y, BoxGeometry geometry,
                                                  const BoxCountOptions& options);

namespace boxdim_internal {

// BoxCountingDimension with each sample's box found one at a time, as the
// counter found them before it found a block's at once (BoxesOf in
// boxdim.cc): the same result, bit for bit. The reference the counter is
// tested and timed against.
absl::StatusOr<BoxDimension> CountWithScalarBoxes(absl::Span<const double> x,
                                                  absl::Span<const double> y, BoxGeometry geometry,
                                                  const BoxCountOptions& options);

}  // namespace boxdim_internal

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_BOXDIM_H_
