// The worker: leases jobs from a coordinator, runs their points on a team of
// OpenMP threads that take them from a shared queue into the lanes of the
// lockstep kernel (engine/lockstep.h), uploads each job's results from a
// thread of its own as soon as the job is done, and heartbeats its leases
// from another (worker.cc describes the pipeline).
//
// Points in hand: the worker leases again while fewer than threads x lanes
// points wait to start (lanes: LockstepLanes of its lockstep options, 1 with
// lockstep off), and holds at most twice that many points not yet run, in
// lanes or waiting (MaxPointsHeld), and at most threads x jobs_per_thread
// jobs not yet run, so that the lanes are never short of a point and, at
// the end of a sweep, a second worker finds the rest queued. The
// coordinator leases whole jobs, so a job larger than MaxPointsHeld is
// leased alone, once the worker holds nothing else.
//
// Failure handling: while the coordinator is away every call is retried
// with exponential backoff, cut short when the channel connects again (so a
// restarted coordinator sees its workers within the channel's own reconnect
// backoff, at most max_backoff_s, not twice that); a result the
// coordinator refuses as stale (its lease expired and the job went
// elsewhere), or that its store cannot take (the coordinator then fails the
// job with the reason), is dropped; on Stop() the worker leases nothing more, finishes
// and uploads the jobs in hand within the grace period, and hands back, unrun,
// those it could not finish.
#ifndef CLPSWEEP_WORKER_WORKER_H_
#define CLPSWEEP_WORKER_WORKER_H_

#include <atomic>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "engine/lockstep.h"

namespace clpsweep::worker {

struct WorkerOptions {
  std::string coordinator = "127.0.0.1:7461";  // host:port
  std::string token;                           // the worker bearer token
  std::string tls_ca_pem;                      // set: TLS, verifying the server with this CA
  std::string tls_server_name;                 // override of the name checked in the certificate
  std::string worker_id;                       // default: host name and pid
  int threads = 0;                             // OpenMP threads; 0: every core
  int jobs_per_thread = 4;                     // jobs not yet run held per thread, at most
  double grace_s = 20;                         // after Stop(): time to finish the jobs in hand
  double max_backoff_s = 5;                    // cap of the retry backoff
  double idle_poll_s = 0.5;                    // wait between leases when there is no work
  double rpc_timeout_s = 30;
  // true: each compute thread runs points of one robot together in the
  // lanes of the lockstep kernel; false: one point at a time through
  // engine::RunPoint, the one-point kernel (for comparison: the same bits).
  bool lockstep = true;
  engine::LockstepOptions lockstep_options;  // the path and lanes
  // Called (from Run()'s thread) when the coordinator becomes reachable or
  // unreachable, and with false once stopping; the health endpoint uses it.
  std::function<void(bool reachable)> on_reachability;
};

struct WorkerStats {
  std::atomic<int64_t> jobs_done{0};
  std::atomic<int64_t> jobs_refused{0};  // results refused as stale
  std::atomic<int64_t> jobs_released{0};
  std::atomic<int64_t> points_done{0};
  // The most points one compute thread ran at once (its lanes in use), and
  // the most points leased and not yet run (waiting or in lanes) the worker
  // held at once.
  std::atomic<int64_t> max_points_in_lanes{0};
  std::atomic<int64_t> max_points_held{0};
};

// The lockstep choice of a --lockstep flag into `options`: "auto" (the widest
// path this CPU runs), "off" (the one-point kernel), or a path: "baseline",
// "avx2", "avx512". InvalidArgument for another word, FailedPrecondition for
// a path this CPU does not run, each saying which it runs.
absl::Status ParseLockstepFlag(absl::string_view value, WorkerOptions* options);

// OK when Run() can start with these options: InvalidArgument (or
// FailedPrecondition, for a lockstep path this CPU lacks) naming the field.
absl::Status ValidateWorkerOptions(const WorkerOptions& options);

// The compute threads Run() starts: options.threads, or every core.
int WorkerThreads(const WorkerOptions& options);
// The most points not yet run that a worker with these options holds (the
// rule above): 2 x threads x lanes. REQUIRES: ValidateWorkerOptions(options).ok().
int MaxPointsHeld(const WorkerOptions& options);

class CoordinatorConnection;  // worker/connection.h

class Worker {
 public:
  // Over gRPC to options.coordinator.
  explicit Worker(WorkerOptions options);
  // Over `connection` (a test's fake); options' coordinator, token and TLS
  // fields are not used.
  Worker(WorkerOptions options, std::unique_ptr<CoordinatorConnection> connection);
  ~Worker();

  // Works until Stop(). Returns OK after a clean stop, FAILED_PRECONDITION
  // when the coordinator refuses this engine version, PERMISSION_DENIED or
  // UNAUTHENTICATED for a bad token (retrying cannot help those), and
  // ValidateWorkerOptions' error, before any call, for bad options.
  absl::Status Run();

  // Asks Run() to stop; safe from any thread, once or many times.
  void Stop();

  const WorkerStats& stats() const { return stats_; }

 private:
  class Impl;
  WorkerOptions options_;
  WorkerStats stats_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace clpsweep::worker

#endif  // CLPSWEEP_WORKER_WORKER_H_
