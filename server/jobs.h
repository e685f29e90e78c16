// What workers and clients ask of the coordinator's jobs, and what it
// answers, as domain types: the RPC edge (server/service.cc) converts the
// wire messages to and from these, and the coordinator sees nothing else.
#ifndef CLPSWEEP_SERVER_JOBS_H_
#define CLPSWEEP_SERVER_JOBS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "engine/point.h"
#include "engine/sweep.h"
#include "server/store.h"

namespace clpsweep::server {

struct LeaseRequest {
  std::string worker_id;
  std::string engine_version;  // the worker's engine::EngineVersion()
  int max_jobs = 1;            // < 1: one; capped by CoordinatorOptions::max_jobs_per_lease
  int max_points = 0;          // > 0: stop adding jobs once their points reach it
};

struct Leases {
  double lease_ttl_s = 0;  // each lease expires this long after its lease or renewal
  std::vector<LeasedJob> jobs;
};

struct HeartbeatRequest {
  std::string worker_id;
  std::vector<JobLease> leases;  // to renew
};

// One point's result as a worker sends it.
struct ComputedResult {
  std::string key;             // the point's key, as leased
  std::string engine_version;  // of the engine that computed it
  engine::PointResult result;
};

struct Completion {
  std::string worker_id;
  int64_t job_id = 0;
  int64_t lease_token = 0;
  std::string engine_version;  // the worker's
  std::vector<ComputedResult> results;
};

struct JobFailure {
  std::string worker_id;
  int64_t job_id = 0;
  int64_t lease_token = 0;
  std::string error;
  bool release = false;  // handed back unrun (the worker stops): no attempt used
};

// New points for a sweep: at new r values (for the robots given, or all),
// or at places of the grid; not both.
struct Extension {
  int64_t sweep_id = 0;
  std::vector<int> robots;  // indexes into the sweep's robots; empty: all
  std::vector<double> r;
  std::vector<engine::GridPlace> at;
};

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_JOBS_H_
