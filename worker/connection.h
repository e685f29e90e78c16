// What the worker asks of its coordinator: the calls of
// clpsweep.v1.WorkerService and the state of the link. The worker reaches
// the coordinator only through this interface, so that its logic (leases,
// heartbeats, uploads, the drain on stop) can be tested against a fake.
//
// Thread safety: the worker calls every method from several threads at once.
#ifndef CLPSWEEP_WORKER_CONNECTION_H_
#define CLPSWEEP_WORKER_CONNECTION_H_

#include <chrono>
#include <memory>

#include "absl/status/status.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "worker/worker.h"

namespace clpsweep::worker {

class CoordinatorConnection {
 public:
  virtual ~CoordinatorConnection() = default;

  // One attempt each (the worker retries), with the coordinator's status.
  virtual absl::Status LeaseJobs(const v1::LeaseJobsRequest& request,
                                 v1::LeaseJobsResponse* response) = 0;
  virtual absl::Status Heartbeat(const v1::HeartbeatRequest& request,
                                 v1::HeartbeatResponse* response) = 0;
  virtual absl::Status CompleteJob(const v1::CompleteJobRequest& request) = 0;
  // Several jobs at once: OK with an outcome for each job, in order, or the
  // call's own error (UNIMPLEMENTED from a coordinator without it).
  virtual absl::Status CompleteJobs(const v1::CompleteJobsRequest& request,
                                    v1::CompleteJobsResponse* response) = 0;
  virtual absl::Status FailJob(const v1::FailJobRequest& request) = 0;

  // Whether the link is up now.
  virtual bool Connected() = 0;
  // Waits until the link is up, or `deadline`; true when it is up.
  virtual bool WaitForConnected(std::chrono::system_clock::time_point deadline) = 0;
};

// The gRPC connection to options.coordinator, with its token, TLS and
// per-call timeout (options.rpc_timeout_s).
std::unique_ptr<CoordinatorConnection> ConnectGrpc(const WorkerOptions& options);

}  // namespace clpsweep::worker

#endif  // CLPSWEEP_WORKER_CONNECTION_H_
