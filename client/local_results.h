// A sweep database file read in process, without a coordinator: what the
// query commands read with `--db FILE`.
#ifndef CLPSWEEP_CLIENT_LOCAL_RESULTS_H_
#define CLPSWEEP_CLIENT_LOCAL_RESULTS_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "client/results_source.h"

namespace clpsweep::client {

// The results in the SQLite file at `path` (a `clpsweep run` folder's
// clpsweep.db, or a coordinator's database), opened read-only: nothing is
// ever written to it, not even a migration, and no token is needed. The
// replies are the coordinator's own (server/reads.h) on the same store.
// NOT_FOUND for a missing file; FAILED_PRECONDITION for a file that is not
// a clpsweep database, or one of another schema version (an older one is
// migrated by opening it once with `clpsweep run` or clpsweep-server);
// DATA_LOSS for a corrupt one. Each error names the file.
absl::StatusOr<std::unique_ptr<ResultsSource>> OpenDatabase(const std::string& path);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_LOCAL_RESULTS_H_
