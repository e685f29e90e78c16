// For the server's tests: what an honest worker sends for a leased job.
#ifndef CLPSWEEP_SERVER_HONEST_COMPLETION_TEST_UTIL_H_
#define CLPSWEEP_SERVER_HONEST_COMPLETION_TEST_UTIL_H_

#include <string>

#include "clpsweep/v1/clpsweep.pb.h"
#include "engine/point.h"
#include "engine/version.h"
#include "gtest/gtest.h"
#include "proto/convert.h"

namespace clpsweep::server {

// The completion of `job` by `worker_id` with the engine's results of its
// points, each under its key and this engine's version.
inline v1::CompleteJobRequest HonestCompletion(const v1::Job& job, const std::string& worker_id) {
  v1::CompleteJobRequest request;
  request.set_worker_id(worker_id);
  request.set_job_id(job.job_id());
  request.set_lease_token(job.lease_token());
  request.set_engine_version(std::string(engine::EngineVersion()));
  for (const v1::PointJob& point : job.points()) {
    absl::StatusOr<engine::PointSpec> spec =
        wire::PointSpecFromProto(job.spec(), point.coordinates());
    EXPECT_TRUE(spec.ok()) << spec.status();
    if (!spec.ok()) continue;
    v1::PointResult* result = request.add_results();
    wire::PointResultToProto(engine::RunPoint(*spec), result);
    result->set_key(point.key());
    result->set_engine_version(std::string(engine::EngineVersion()));
  }
  return request;
}

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_HONEST_COMPLETION_TEST_UTIL_H_
