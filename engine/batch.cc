#include "engine/batch.h"

#include <omp.h>

#include <cstdint>
#include <new>
#include <vector>

namespace clpsweep::engine {

void RunBatch(absl::Span<const PointSpec> specs, absl::Span<PointResult> results, int threads) {
  const int64_t count = static_cast<int64_t>(specs.size());
  // Inputs are checked before the parallel region, which then only runs
  // valid points.
  std::vector<char> valid(count, 0);
  for (int64_t i = 0; i < count; ++i) {
    if (absl::Status s = ValidatePointSpec(specs[i]); s.ok()) {
      valid[i] = 1;
    } else {
      results[i] = PointResult{};
      results[i].status = PointStatus::kFailed;
      results[i].error = std::string(s.message());
    }
  }
  const int team = threads > 0 ? threads : omp_get_max_threads();
  // Points differ in cost by orders of magnitude (singular ones stop early),
  // so they are handed out one at a time.
#pragma omp parallel for schedule(dynamic, 1) num_threads(team)
  for (int64_t i = 0; i < count; ++i) {
    if (!valid[i]) continue;
    try {
      results[i] = RunPoint(specs[i]);
    } catch (const std::bad_alloc&) {
      results[i] = PointResult{};
      results[i].status = PointStatus::kFailed;
      results[i].error = "out of memory";
    }
  }
}

}  // namespace clpsweep::engine
