// The coordinator's logic, between the RPC handlers and the store: it
// validates sweeps, splits them into jobs, hands out leases, checks what
// workers send back, and tells watchers when a sweep changes. Handlers only
// convert messages and call one method here.
//
// Thread safety: every method may be called from any thread at once.
#ifndef CLPSWEEP_SERVER_COORDINATOR_H_
#define CLPSWEEP_SERVER_COORDINATOR_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "engine/sweep.h"
#include "server/clock.h"
#include "server/jobs.h"
#include "server/metrics.h"
#include "server/store.h"

namespace clpsweep::server {

struct CoordinatorOptions {
  double lease_ttl_s = 30;         // a lease not renewed for this long expires
  double activity_window_s = 60;   // of the rates and active workers in Stats()
  int default_points_per_job = 2;  // when a sweep does not say
  int max_jobs_per_lease = 256;    // per LeaseJobs call
  engine::SweepLimits limits;      // sweep size and reasons listed
  // A sweep of more points than this is stored in pieces: its submission
  // checks every point (without keys) and stores the sweep without points,
  // and a thread of the coordinator's then writes them, each piece one
  // transaction, while workers run the jobs of those written. A piece is as
  // many points as are written already, at least points_per_write (so the
  // first jobs come soon) and at most max_points_per_write (so a piece holds
  // the other writes up for about a second at most): each commit rewrites
  // the leaves of the key index that the piece's keys, hashes, land on, so
  // fewer, larger pieces write less. A smaller sweep is written whole by
  // its submission.
  int64_t points_written_at_once = 16384;
  int64_t points_per_write = 8192;
  int64_t max_points_per_write = 32768;
};

class Coordinator {
 public:
  // REQUIRES: store and clock outlive the coordinator.
  Coordinator(Store* store, Clock* clock, CoordinatorOptions options);
  // Stops writing sweeps' points (after the piece being written).
  ~Coordinator();
  Coordinator(const Coordinator&) = delete;
  Coordinator& operator=(const Coordinator&) = delete;

  // Goes on writing the points of the sweeps the store still has points to
  // write for (a coordinator stopped before it had written them all): call
  // once the coordinator is made.
  absl::Status ResumeWriting();
  // Waits until no sweep has points waiting to be written by this
  // coordinator (for tests and benchmarks; a sweep whose writing fails
  // waits until it succeeds).
  void AwaitWritten();

  // INVALID_ARGUMENT with every reason for a sweep that cannot be run
  // whole; nothing is stored then.
  absl::StatusOr<SweepInfo> Submit(const v1::SweepSpec& spec);
  absl::StatusOr<SweepInfo> Get(int64_t sweep_id);
  absl::StatusOr<v1::SweepSpec> GetSpec(int64_t sweep_id);
  absl::StatusOr<std::vector<SweepInfo>> List(int limit);
  absl::StatusOr<SweepInfo> Cancel(int64_t sweep_id);
  // Adds the sweep's points at new r values or places (the same expansion
  // and checks as a submission); writes how many were added.
  absl::StatusOr<SweepInfo> Extend(const Extension& extension, int64_t* added);

  // FAILED_PRECONDITION when the worker's engine version is not ours.
  absl::StatusOr<Leases> Lease(const LeaseRequest& request);
  // Renews the leases still current; returns the others (Store::Heartbeat).
  absl::StatusOr<std::vector<JobLease>> Heartbeat(const HeartbeatRequest& request);
  // FAILED_PRECONDITION for a stale lease or another engine version,
  // INVALID_ARGUMENT for a result that does not fit its point.
  absl::Status Complete(Completion completion);
  // Complete for each of several jobs (a worker's CompleteJobs): each is
  // checked and stored or refused on its own, its status in its place, and
  // those stored share the store's commit.
  std::vector<absl::Status> CompleteAll(std::vector<Completion> completions);
  // What the RPC edge refuses before Complete (a result it cannot decode)
  // counts among the results refused.
  void CompletionRefused(const std::string& worker_id, int64_t results);
  absl::Status Fail(const JobFailure& failure);

  absl::StatusOr<std::vector<StoredPoint>> Points(int64_t sweep_id, bool with_arrays);
  // A page of the sweep's points with their arrays (Store::GetSweepPointsPage).
  absl::StatusOr<std::vector<StoredPoint>> PointsPage(int64_t sweep_id, int64_t after_index,
                                                      int max_points, int64_t max_bytes);
  absl::StatusOr<StoredPoint> Point(int64_t sweep_id, int64_t index);
  // The store's counts and the activity since this coordinator started.
  absl::StatusOr<CoordinatorStats> Stats();
  // The workers seen in the last day, most recent call first.
  std::vector<WorkerActivity> Workers();

  // The listener contract. Subscribe registers `listener` for one sweep;
  // the coordinator then calls it with the sweep's status after anything
  // that may have changed it, and whenever Publish asks. The status is read
  // from the store once per change for all the sweep's listeners (not once
  // per listener), outside the listeners' lock, and handed to them in the order it was read: a
  // listener never sees an older status after a newer one (a status read
  // before one already handed out is dropped). Listeners run under the
  // listeners' lock, from some RPC's thread: each must be quick, must not
  // call the store or the coordinator, and must not call back into
  // Subscribe, Unsubscribe or Publish. No call reaches a listener once
  // Unsubscribe has returned.
  using SweepListener = std::function<void(const absl::StatusOr<SweepInfo>& status)>;
  int64_t Subscribe(int64_t sweep_id, SweepListener listener);
  void Unsubscribe(int64_t handle);
  // Reads the sweep's status and hands it to its listeners (nothing is read
  // when it has none): how a new listener gets its first status.
  void Publish(int64_t sweep_id);

  double lease_ttl_s() const { return options_.lease_ttl_s; }
  // The store it reads and writes: the read replies (server/reads.h) are
  // built from it alone.
  Store& store() const { return *store_; }

 private:
  // The listeners of one sweep, and the sequence number of the status
  // handed to them last.
  struct Watched {
    std::map<int64_t, SweepListener> listeners;
    uint64_t delivered = 0;
  };

  // Publish for every sweep with listeners: after a change that may have
  // touched any sweep. Results are stored by point, and a point may be in
  // several sweeps: a result stored for one job's sweep moves the others.
  void PublishAll();
  // A completion's results held against its job's points (as its lease
  // read them): what the store is given.
  absl::StatusOr<std::vector<KeyedResult>> CheckResults(Completion completion);

  // Queues the sweep's points to be written by the writer thread, starting
  // it if need be.
  void WriteLater(int64_t sweep_id);
  // The writer thread: writes queued sweeps' points, oldest sweep first,
  // until the coordinator goes.
  void WriteLoop();
  // Writes the rest of the sweep's points, a piece (a transaction) at a
  // time, the next piece's points made while the store writes one. OK once
  // all are written, or the sweep takes no more (cancelled, gone); an error
  // to try again.
  absl::Status WriteSweep(int64_t sweep_id);

  // What a completion is checked against: the job's points and its sweep,
  // as the lease that handed the job out read them (a job's points and a
  // sweep's spec never change), so that a completion need not read the job
  // back from the store. Kept for a lease until its job completes, and
  // dropped whole past kMaxLeasedKept leases (jobs whose workers left);
  // a completion whose lease is not kept reads the job instead.
  struct LeasedKept {
    int64_t lease_token = 0;
    std::shared_ptr<const engine::SweepSpec> sweep;
    std::vector<PointRef> points;
  };
  static constexpr size_t kMaxLeasedKept = 16384;
  void KeepLeased(const std::vector<LeasedJob>& jobs);
  // The kept lease of the job, if it is `lease_token`; null otherwise.
  std::shared_ptr<const LeasedKept> KeptLease(int64_t job_id, int64_t lease_token);
  void DropKeptLease(int64_t job_id, int64_t lease_token);

  Store* store_;
  Clock* clock_;
  const CoordinatorOptions options_;
  Activity activity_;
  absl::Mutex listeners_mutex_;
  int64_t next_listener_ ABSL_GUARDED_BY(listeners_mutex_) = 1;
  uint64_t next_read_ ABSL_GUARDED_BY(listeners_mutex_) = 0;  // numbers the status reads
  std::map<int64_t, Watched> watched_ ABSL_GUARDED_BY(listeners_mutex_);   // by sweep
  std::map<int64_t, int64_t> sweep_of_ ABSL_GUARDED_BY(listeners_mutex_);  // handle -> sweep

  absl::Mutex write_mutex_;
  std::deque<int64_t> to_write_ ABSL_GUARDED_BY(write_mutex_);  // sweeps, oldest first
  bool writing_ ABSL_GUARDED_BY(write_mutex_) = false;         // a piece is being written
  bool stopping_ ABSL_GUARDED_BY(write_mutex_) = false;
  std::thread writer_;  // started by the first WriteLater

  absl::Mutex extend_mutex_;  // held by Extend: one extension at a time
  absl::Mutex kept_mutex_;
  std::unordered_map<int64_t, std::shared_ptr<const LeasedKept>> kept_
      ABSL_GUARDED_BY(kept_mutex_);  // by job id
};

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_COORDINATOR_H_
