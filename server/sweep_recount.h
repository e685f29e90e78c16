// A sweep's status counted from its rows: every point of the sweep joined
// with its result, and every job. The store keeps these counts instead
// (table sweep_counts, schema 6), changed by each write; this is what they
// must equal, for the tests that hold them against it and the benchmark
// that compares the two reads. O(points of the sweep).
#ifndef CLPSWEEP_SERVER_SWEEP_RECOUNT_H_
#define CLPSWEEP_SERVER_SWEEP_RECOUNT_H_

#include <sqlite3.h>

#include <cstdint>

#include "absl/status/statusor.h"
#include "server/store.h"

namespace clpsweep::server {

// NOT_FOUND for a sweep `db` does not hold. Reads no table of schema 6, but
// finds a job's points as schema 7 names them (sweep_points.job_id), so it
// counts a file of schema 7 only.
absl::StatusOr<SweepInfo> RecountSweep(sqlite3* db, int64_t sweep_id);

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_SWEEP_RECOUNT_H_
