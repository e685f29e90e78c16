#include "engine/batch.h"

#include <omp.h>

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <new>
#include <string>
#include <vector>

namespace clpsweep::engine {
namespace {

PointResult FailedResult(std::string error) {
  PointResult result;
  result.status = PointStatus::kFailed;
  result.error = std::move(error);
  return result;
}

// The batch's valid points by lockstep group, each group's taken in index
// order by whichever thread asks next (what schedule(dynamic, 1) did for
// single points): points differ in cost by orders of magnitude, so no
// static split balances them. The counters are the only state the threads
// share; point i's result goes to results[i] alone.
class BatchPoints {
 public:
  BatchPoints(absl::Span<const PointSpec> specs, const std::vector<char>& valid) : specs_(specs) {
    std::map<int, size_t> group_index;
    for (size_t i = 0; i < specs.size(); ++i) {
      if (!valid[i]) continue;
      const int group = LockstepGroup(specs[i]);
      auto [it, added] = group_index.emplace(group, groups_.size());
      if (added) groups_.push_back({group, {}});
      groups_[it->second].points.push_back(static_cast<int64_t>(i));
    }
    next_ = std::make_unique<std::atomic<size_t>[]>(groups_.size());
    for (size_t g = 0; g < groups_.size(); ++g) next_[g].store(0);
  }

  // The next point of `group` (any when group < 0), or -1.
  int64_t Take(int group) {
    for (size_t g = 0; g < groups_.size(); ++g) {
      if (group >= 0 && groups_[g].group != group) continue;
      if (next_[g].load(std::memory_order_relaxed) >= groups_[g].points.size()) continue;
      const size_t at = next_[g].fetch_add(1, std::memory_order_relaxed);
      if (at < groups_[g].points.size()) return groups_[g].points[at];
    }
    return -1;
  }

  const PointSpec& spec(int64_t i) const { return specs_[i]; }

 private:
  struct Group {
    int group;
    std::vector<int64_t> points;
  };
  absl::Span<const PointSpec> specs_;
  std::vector<Group> groups_;
  std::unique_ptr<std::atomic<size_t>[]> next_;
};

// One thread's queue: the batch's points, results into their slots.
class ThreadQueue final : public PointQueue {
 public:
  ThreadQueue(BatchPoints& points, absl::Span<PointResult> results, std::vector<char>& done)
      : points_(points), results_(results), done_(done) {}

  bool Take(int group, const PointSpec** spec, int64_t* token) override {
    const int64_t i = points_.Take(group);
    if (i < 0) return false;
    *spec = &points_.spec(i);
    *token = i;
    return true;
  }

  void Done(int64_t token, PointResult result) override {
    results_[token] = std::move(result);
    done_[token] = 1;
  }

 private:
  BatchPoints& points_;
  absl::Span<PointResult> results_;
  std::vector<char>& done_;
};

}  // namespace

void RunBatch(absl::Span<const PointSpec> specs, absl::Span<PointResult> results,
              const BatchOptions& options) {
  const int64_t count = static_cast<int64_t>(specs.size());
  // Inputs are checked before the parallel region, which then only runs
  // valid points.
  std::vector<char> valid(count, 0);
  const absl::Status lockstep = options.lockstep
                                    ? ValidateLockstepOptions(options.lockstep_options)
                                    : absl::OkStatus();
  for (int64_t i = 0; i < count; ++i) {
    if (!lockstep.ok()) {
      results[i] = FailedResult(std::string(lockstep.message()));
    } else if (absl::Status s = ValidatePointSpec(specs[i]); s.ok()) {
      valid[i] = 1;
    } else {
      results[i] = FailedResult(std::string(s.message()));
    }
  }
  const int team = options.threads > 0 ? options.threads : omp_get_max_threads();
  if (!options.lockstep) {
    // Points differ in cost by orders of magnitude (singular ones stop
    // early), so they are handed out one at a time.
#pragma omp parallel for schedule(dynamic, 1) num_threads(team)
    for (int64_t i = 0; i < count; ++i) {
      if (!valid[i]) continue;
      try {
        results[i] = RunPoint(specs[i]);
      } catch (const std::bad_alloc&) {
        results[i] = FailedResult("out of memory");
      }
    }
    return;
  }
  std::vector<char> done(count, 0);
  std::unique_ptr<BatchPoints> points;
  try {
    points = std::make_unique<BatchPoints>(specs, valid);
  } catch (const std::bad_alloc&) {
    for (int64_t i = 0; i < count; ++i) {
      if (valid[i]) results[i] = FailedResult("out of memory");
    }
    return;
  }
#pragma omp parallel num_threads(team)
  {
    // RunPointsInLockstep throws nothing; a point it could not give a
    // result (none such) would be found below.
    ThreadQueue queue(*points, results, done);
    RunPointsInLockstep(queue, options.lockstep_options);
  }
  for (int64_t i = 0; i < count; ++i) {
    if (valid[i] && !done[i]) results[i] = FailedResult("out of memory");
  }
}

void RunBatch(absl::Span<const PointSpec> specs, absl::Span<PointResult> results, int threads) {
  BatchOptions options;
  options.threads = threads;
  RunBatch(specs, results, options);
}

}  // namespace clpsweep::engine
