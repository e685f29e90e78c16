// Points in lockstep: the runs of several points of arms with the same
// number of joints, advanced together, one point per lane of the CPU's
// vector registers.
//
// One run's step is a long chain of dependent operations (a division and the
// sums behind it, then the next step's trigonometry), so a core running one
// point waits on latency most of the time. The runs of different points are
// independent: a batch holds them as a structure of arrays, lane l of every
// vector being point l, and steps them all with each instruction.
//
// Every lane gives the bits of the one-point kernel (Trajectory,
// simulate.h): the same IEEE operations in the same order on its own values,
// no fused multiply-add, the carried trigonometry anchored at the lane's own
// samples with the library's std::cos and std::sin. The kernel is compiled
// for the baseline instruction set and for wider vector units, and each
// batch takes the path it is given or the widest this CPU has (chosen at
// run time, never at build time): every path gives the same bits, so a
// result does not depend on the machine, the path, the lanes a point shared
// or the order it ran in.
//
// Thread safety: a LockstepTrajectories, like a Trajectory, is used by one
// thread at a time; RunPointsInLockstep runs on the calling thread and
// touches nothing but its queue, so several threads may each run their own.
// Nothing here throws but std::bad_alloc, and RunPointsInLockstep not even
// that (a point that runs out of memory is FAILED).
#ifndef CLPSWEEP_ENGINE_LOCKSTEP_H_
#define CLPSWEEP_ENGINE_LOCKSTEP_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "engine/point.h"
#include "engine/simulate.h"

namespace clpsweep::engine {

// The instruction sets the kernel is built for. kBaseline is x86-64's SSE2,
// two lanes a vector; kAvx2 four, kAvx512 (AVX-512 F and DQ) eight.
enum class VectorIsa { kBaseline, kAvx2, kAvx512 };
absl::string_view VectorIsaName(VectorIsa isa);  // "baseline", "avx2", "avx512"
absl::StatusOr<VectorIsa> ParseVectorIsa(absl::string_view name);

// Whether this CPU (and its operating system) runs the path; kBaseline
// always.
bool VectorIsaSupported(VectorIsa isa);
// The paths this CPU runs, baseline first, and the widest of them.
std::vector<VectorIsa> SupportedVectorIsas();
VectorIsa BestVectorIsa();

struct LockstepOptions {
  std::optional<VectorIsa> isa;  // empty: BestVectorIsa()
  // Vectors each lane quantity spans, 1 or 2 (two independent instruction
  // streams hide more latency, at twice the registers); 0: the path's
  // default, the faster on the reference machine (docs/BENCHMARKS.md).
  int groups = 0;
};

// InvalidArgument for groups outside 0..2, FailedPrecondition for a path
// this CPU does not run.
absl::Status ValidateLockstepOptions(const LockstepOptions& options);

// The lanes of a batch under `options`: the path's doubles per vector times
// the groups. REQUIRES: ValidateLockstepOptions(options).ok().
int LockstepLanes(const LockstepOptions& options);

// lanes() runs of arms of one joint count, each in a lane of its own, each
// behaving as a Trajectory (simulate.h) of its request: started at sample 0,
// advanced sample by sample, stopped at a singular posture or a non-finite
// value, and then staying stopped. All running lanes advance together, each
// from its own sample; a lane may be started, observed or released between
// calls, while the others keep their state.
class LockstepTrajectories {
 public:
  // InvalidArgument for joints outside 2..kMaxJoints or bad options (and
  // FailedPrecondition as ValidateLockstepOptions).
  static absl::StatusOr<LockstepTrajectories> Create(int joints,
                                                     const LockstepOptions& options = {});

  LockstepTrajectories(LockstepTrajectories&&) noexcept;
  LockstepTrajectories& operator=(LockstepTrajectories&&) noexcept;
  ~LockstepTrajectories();

  int lanes() const;
  int joints() const;
  VectorIsa isa() const;

  // Starts `lane` on `request` at sample 0, as Trajectory::Start would.
  // InvalidArgument for an invalid request (ValidateTrajectoryRequest), one
  // with an excitation (the lanes run none), or another joint count;
  // FailedPrecondition when the lane is busy. REQUIRES: 0 <= lane < lanes().
  absl::Status Start(int lane, const TrajectoryRequest& request);
  // Ends the lane's run; the lane is free for Start.
  void Release(int lane);
  bool busy(int lane) const;

  // As Trajectory's, for the run in `lane`. REQUIRES: busy(lane).
  RunStatus status(int lane) const;
  int64_t sample(int lane) const;
  double time(int lane) const;  // sample dt, s
  double q(int lane, int joint) const;  // q_joint at sample(lane), rad

  // Advances every busy lane whose status is kOk by `steps` samples, lane l
  // from sample(l) to sample(l) + steps, handing each sample it passes to
  // sinks[l] as Trajectory::Advance does. Returns the samples the running
  // lanes advanced: `steps`, or fewer when a lane stopped, in which case the
  // call returned right after the sample at which it did (the lanes still
  // running are all the same number of samples on).
  // REQUIRES: steps >= 0; sinks.size() == lanes().
  int64_t Advance(int64_t steps, absl::Span<const TrajectorySink> sinks);
  // As Trajectory::Observe, for `lane`. REQUIRES: busy(lane).
  RunStatus Observe(int lane, const TrajectorySink& sink);

  struct State;

 private:
  explicit LockstepTrajectories(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

// Points of one group can share a batch: the same joint count, and GP or
// not (GP's null-space term costs O(k^2) a step, which a batch runs for
// every lane when any lane needs it).
int LockstepGroup(const PointSpec& spec);

// Where a lockstep runner takes its points and leaves their results; called
// from the runner's thread only.
class PointQueue {
 public:
  virtual ~PointQueue() = default;
  // The next point to run of LockstepGroup `group`, or of any group when
  // group < 0; false when there is none now. The spec must stay valid and
  // unchanged until Done for its token.
  virtual bool Take(int group, const PointSpec** spec, int64_t* token) = 0;
  // The result of the point taken with `token`, once.
  virtual void Done(int64_t token, PointResult result) = 0;
  // Polled between the runner's steps: when true, the runner ends the
  // points in hand as FAILED ("stopped before it finished") and returns.
  virtual bool Stopping() { return false; }
};

// Runs points from `queue` until it has none left: in batches of
// LockstepLanes(options) points of one group, each point's metrics run (its
// transient, then its window) in a lane of its own, and then its analyses,
// on this thread. A lane whose point is done takes the next point of its
// group at once; when the queue has none, the batch goes on with fewer, and
// once empty takes a point of any group. Every result is the bits of
// RunPoint(spec), whatever ran beside it. Invalid specs are FAILED with the
// reason, as RunPoint does them.
// REQUIRES: ValidateLockstepOptions(options).ok().
void RunPointsInLockstep(PointQueue& queue, const LockstepOptions& options = {});

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_LOCKSTEP_H_
