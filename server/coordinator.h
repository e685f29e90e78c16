// The coordinator's logic, between the RPC handlers and the store: it
// validates sweeps, splits them into jobs, hands out leases, checks what
// workers send back, and tells watchers when a sweep changes. Handlers only
// convert messages and call one method here.
//
// Thread safety: every method may be called from any thread at once.
#ifndef CLPSWEEP_SERVER_COORDINATOR_H_
#define CLPSWEEP_SERVER_COORDINATOR_H_

#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "engine/sweep.h"
#include "server/clock.h"
#include "server/metrics.h"
#include "server/store.h"

namespace clpsweep::server {

struct CoordinatorOptions {
  double lease_ttl_s = 30;         // a lease not renewed for this long expires
  double activity_window_s = 60;   // of the rates and active workers in Stats()
  int default_points_per_job = 2;  // when a sweep does not say
  int max_jobs_per_lease = 256;    // per LeaseJobs call
  engine::SweepLimits limits;      // sweep size and reasons listed
};

class Coordinator {
 public:
  // REQUIRES: store and clock outlive the coordinator.
  Coordinator(Store* store, Clock* clock, CoordinatorOptions options);

  // INVALID_ARGUMENT with every reason for a sweep that cannot be run
  // whole; nothing is stored then.
  absl::StatusOr<SweepInfo> Submit(const v1::SweepSpec& spec);
  absl::StatusOr<SweepInfo> Get(int64_t sweep_id);
  absl::StatusOr<v1::SweepSpec> GetSpec(int64_t sweep_id);
  absl::StatusOr<std::vector<SweepInfo>> List(int limit);
  absl::StatusOr<SweepInfo> Cancel(int64_t sweep_id);
  // Adds the sweep's points at new r values (for the robots given, or all);
  // writes how many were added.
  absl::StatusOr<SweepInfo> Extend(const v1::ExtendSweepRequest& request, int64_t* added);

  // FAILED_PRECONDITION when the worker's engine version is not ours.
  absl::StatusOr<v1::LeaseJobsResponse> Lease(const v1::LeaseJobsRequest& request);
  absl::StatusOr<v1::HeartbeatResponse> Heartbeat(const v1::HeartbeatRequest& request);
  // FAILED_PRECONDITION for a stale lease or another engine version,
  // INVALID_ARGUMENT for a malformed result.
  absl::Status Complete(const v1::CompleteJobRequest& request);
  absl::Status Fail(const v1::FailJobRequest& request);

  absl::StatusOr<std::vector<StoredPoint>> Points(int64_t sweep_id, bool with_arrays);
  // A page of the sweep's points with their arrays (Store::GetSweepPointsPage).
  absl::StatusOr<std::vector<StoredPoint>> PointsPage(int64_t sweep_id, int64_t after_index,
                                                      int max_points, int64_t max_bytes);
  absl::StatusOr<StoredPoint> Point(int64_t sweep_id, int64_t index);
  // The store's counts and the activity since this coordinator started.
  absl::StatusOr<CoordinatorStats> Stats();
  // The workers seen in the last day, most recent call first.
  std::vector<WorkerActivity> Workers();

  // Calls `listener` (from some RPC's thread, never under a store call)
  // after anything that may have changed a sweep's status; returns a handle
  // for Unsubscribe. The listener must be quick and must not call back into
  // Subscribe/Unsubscribe.
  int64_t Subscribe(std::function<void()> listener);
  void Unsubscribe(int64_t handle);

  double lease_ttl_s() const { return options_.lease_ttl_s; }

 private:
  void NotifyAll();
  // Complete without the bookkeeping: checks and stores.
  absl::Status CompleteJob(const v1::CompleteJobRequest& request);

  Store* store_;
  Clock* clock_;
  const CoordinatorOptions options_;
  Activity activity_;
  std::mutex listeners_mutex_;
  int64_t next_listener_ = 1;
  std::map<int64_t, std::function<void()>> listeners_;
};

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_COORDINATOR_H_
