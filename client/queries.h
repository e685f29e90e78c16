// The read calls as plain functions, for the commands that print, export
// and plot: on a ResultsSource (a coordinator, or a file with --db), except
// the watches, which follow a coordinator.
#ifndef CLPSWEEP_CLIENT_QUERIES_H_
#define CLPSWEEP_CLIENT_QUERIES_H_

#include <functional>
#include <map>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "client/connection.h"
#include "client/results_source.h"
#include "client/surface_request.h"

namespace clpsweep::client {

// The sweep's status; its spec too when `spec` is set.
absl::StatusOr<v1::SweepStatus> GetStatus(ResultsSource& c, int64_t sweep_id,
                                          v1::SweepSpec* spec);

// The sweep's robots, as (index into its spec's robots, joints).
absl::StatusOr<std::vector<std::pair<int, int>>> SweepRobots(ResultsSource& c, int64_t sweep_id);

absl::StatusOr<v1::Surface> GetSurface(ResultsSource& c, int64_t sweep_id,
                                       const SurfaceQuery& query);

absl::StatusOr<std::vector<v1::FitRow>> GetFitTable(ResultsSource& c, int64_t sweep_id);

using ExportedPoint = std::pair<v1::PointCoordinates, v1::PointResult>;
// Every point in index order, with its arrays.
absl::StatusOr<std::vector<ExportedPoint>> ExportAll(ResultsSource& c, int64_t sweep_id);

// Waits (on the WatchSweep stream) until the sweep ends; its last status.
// `on_status`, when set, is called with every status the stream sends, the
// last one included.
absl::StatusOr<v1::SweepStatus> WaitForSweep(
    Connection& c, int64_t sweep_id,
    const std::function<void(const v1::SweepStatus&)>& on_status = nullptr);

// Follows a sweep to its end, drawing a progress bar with rate and ETA on
// a terminal (`tty`), printing a line per change otherwise; its last status.
absl::StatusOr<v1::SweepStatus> Watch(Connection& c, int64_t id, std::ostream& out, bool tty);

// The --where filters AXIS=VALUE as a map; INVALID_ARGUMENT for one
// without an axis or a value.
absl::StatusOr<std::map<std::string, std::string>> ParseWhere(
    const std::vector<std::string>& filters);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_QUERIES_H_
