// RunPoint in its parts, for the lockstep runner (engine/lockstep.h), which
// simulates a point's metrics run with other points' and analyses it as
// RunPoint does: both call FinishPoint on what the run gave, so a point's
// result is the same bits whichever kernel simulated it. Internal to the
// engine.
#ifndef CLPSWEEP_ENGINE_POINT_INTERNAL_H_
#define CLPSWEEP_ENGINE_POINT_INTERNAL_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "engine/point.h"
#include "engine/settle.h"
#include "engine/simulate.h"

namespace clpsweep::engine::point_internal {

// The point's initial posture: spec.q0, or the arc posture. InvalidArgument
// when the spec is invalid (ValidatePointSpec) or has no arc posture.
absl::StatusOr<std::vector<double>> InitialPosture(const PointSpec& spec);

// The metrics run's trajectory from q0 (no excitation).
TrajectoryRequest MetricsRequest(const PointSpec& spec, const std::vector<double>& q0);

// What the metrics run gives before the analyses: its transient, then its
// window (docs/MODEL.md section 3b), or where it stopped.
struct MetricsRun {
  RunStatus status = RunStatus::kOk;
  double stop_time = 0;  // s, when stopped
  std::string stage;     // when stopped: "transient" or "simulation"
  TransientOutcome transient;
  int64_t window_start = 0;
  int64_t window_samples = 0;
  SimulationResult window;  // q recorded, with the statistics of the blocks
  std::vector<WindowSums> blocks;  // the dim_L blocks' sums

  // The window opens at `sample`, with its blocks' sums empty.
  void StartWindow(const PointSpec& spec, int64_t sample);
  // Sizes the window's record for `joints` joints (elements unset).
  // REQUIRES: StartWindow.
  void AllocateWindow(int joints);
  // The sample at which block `block` ends (RecordWindow's blocks).
  int64_t BlockEnd(int block) const;
  // The run stopped at `time` (s); drops the record.
  void Stop(RunStatus run_status, double time, absl::string_view in);
  // The window's statistics from its blocks, merged in order as
  // RecordWindow merges them.
  void EndWindow();
};

// The metrics run with the one-point kernel (Trajectory), as RunPoint runs it.
// REQUIRES: q0 = InitialPosture(spec).
absl::StatusOr<MetricsRun> SimulateMetrics(const PointSpec& spec, const std::vector<double>& q0);

// The point's result from its metrics run: the analyses, then the
// frequency-response experiment if any. Leaves `run` moved from.
PointResult FinishPoint(const PointSpec& spec, std::vector<double> q0, MetricsRun& run);

// A FAILED result with `error`.
PointResult FailedPoint(absl::string_view error);

}  // namespace clpsweep::engine::point_internal

#endif  // CLPSWEEP_ENGINE_POINT_INTERNAL_H_
