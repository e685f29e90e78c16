// The engine's one parallel entry point: a batch of points, one point per
// OpenMP thread at a time.
//
// Thread safety (after pinocchio's parallel algorithms): the specs are read
// only, every point runs with its own scratch memory, and point i writes
// nothing but results[i]. So the results are the same bits for any thread
// count and any order of completion.
#ifndef CLPSWEEP_ENGINE_BATCH_H_
#define CLPSWEEP_ENGINE_BATCH_H_

#include "absl/types/span.h"
#include "engine/point.h"

namespace clpsweep::engine {

// Runs every spec into the result slot of the same index, on `threads` OpenMP
// threads (0: OpenMP's default, every core). Invalid specs are found before
// the parallel region and get status FAILED with the reason; a point that
// runs out of memory is FAILED too. Never throws.
// REQUIRES: results.size() == specs.size().
void RunBatch(absl::Span<const PointSpec> specs, absl::Span<PointResult> results, int threads = 0);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_BATCH_H_
