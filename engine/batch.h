// The engine's one parallel entry point: a batch of points on a team of
// OpenMP threads, each thread running points in lockstep (lockstep.h),
// several points of one robot at a time.
//
// Thread safety (after pinocchio's parallel algorithms): the specs are read
// only, every point runs with its own scratch memory, and point i writes
// nothing but results[i]. A point's result does not depend on the points
// that ran beside it, on its thread or on the instruction set (every path
// of the lockstep kernel gives RunPoint's bits), so the results are the same
// bits for any thread count, any order of completion and any batch
// composition.
#ifndef CLPSWEEP_ENGINE_BATCH_H_
#define CLPSWEEP_ENGINE_BATCH_H_

#include "absl/types/span.h"
#include "engine/lockstep.h"
#include "engine/point.h"

namespace clpsweep::engine {

struct BatchOptions {
  int threads = 0;  // OpenMP threads; 0: OpenMP's default, every core
  // false: each point alone through RunPoint, the one-point kernel (for
  // comparison; the bits are the same).
  bool lockstep = true;
  LockstepOptions lockstep_options;  // the path and lanes
};

// Runs every spec into the result slot of the same index. Invalid specs,
// and invalid options, are found before the parallel region and give status
// FAILED with the reason; a point that runs out of memory is FAILED too.
// Never throws.
// REQUIRES: results.size() == specs.size().
void RunBatch(absl::Span<const PointSpec> specs, absl::Span<PointResult> results,
              const BatchOptions& options);
void RunBatch(absl::Span<const PointSpec> specs, absl::Span<PointResult> results, int threads = 0);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_BATCH_H_
