// For the server's tests: what an honest worker sends for a leased job.
#ifndef CLPSWEEP_SERVER_HONEST_COMPLETION_TEST_UTIL_H_
#define CLPSWEEP_SERVER_HONEST_COMPLETION_TEST_UTIL_H_

#include <string>

#include "clpsweep/v1/clpsweep.pb.h"
#include "engine/point.h"
#include "engine/sweep.h"
#include "engine/version.h"
#include "gtest/gtest.h"
#include "proto/convert.h"
#include "server/jobs.h"
#include "server/store.h"

namespace clpsweep::server {

// The completion of `job` by `worker_id` with the engine's results of its
// points, each under its key and this engine's version.
inline Completion HonestCompletion(const LeasedJob& job, const std::string& worker_id) {
  Completion completion{
      worker_id, job.job_id, job.lease_token, std::string(engine::EngineVersion()), {}};
  v1::SweepSpec wire_spec;
  EXPECT_TRUE(wire_spec.ParseFromString(job.spec));
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(wire_spec);
  EXPECT_TRUE(sweep.ok()) << sweep.status();
  if (!sweep.ok()) return completion;
  for (const PointRef& ref : job.points) {
    const engine::PointSpec spec =
        engine::SweepPointSpec(*sweep, ref.robot_index, ref.resolver, ref.r, ref.rho, ref.w0);
    completion.results.push_back(
        {ref.key, std::string(engine::EngineVersion()), engine::RunPoint(spec)});
  }
  return completion;
}

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_HONEST_COMPLETION_TEST_UTIL_H_
