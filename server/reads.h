// The coordinator's read replies as wire messages: what the gRPC
// SweepService answers and what the HTTP JSON API (server/http_api.h)
// prints, built by the same functions so that the two always agree.
#ifndef CLPSWEEP_SERVER_READS_H_
#define CLPSWEEP_SERVER_READS_H_

#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "server/metrics.h"
#include "server/store.h"

namespace clpsweep::server {

v1::SweepState StateToProto(SweepState state);
void InfoToProto(const SweepInfo& info, v1::SweepStatus* out);
// DONE, CANCELLED or FAILED: nothing more will change.
bool IsFinal(SweepState state);
// A point's place in its sweep's grid, as leased to workers and read by
// clients.
void CoordinatesToProto(const PointRef& ref, v1::PointCoordinates* at);
// A point's place and its result (status PENDING when it has none yet).
void PointToProto(const StoredPoint& point, v1::PointCoordinates* at, v1::PointResult* result);
void StatsToProto(const CoordinatorStats& stats, v1::GetStatsResponse* out);

// The replies of SweepService's read calls, from a store alone: the gRPC
// service answers with them, and `clpsweep --db FILE` calls them in process
// on a file opened read-only (OpenSqliteStoreReadOnly), so that both give
// the same. Errors are the store's (NOT_FOUND for an unknown sweep or point)
// and the surface's (INVALID_ARGUMENT for a bad metric or axis).

// The sweep's stored spec; DATA_LOSS when it does not parse.
absl::StatusOr<v1::SweepSpec> ReadSweepSpec(Store& store, int64_t sweep_id);
// How many sweeps a ListSweeps call asking for `requested` lists: 100 for
// 0 (or less), at most 1000.
int ListLimit(int requested);

absl::Status ReadSweep(Store& store, const v1::GetSweepRequest& request,
                       v1::GetSweepResponse* response);
absl::Status ReadSweeps(Store& store, const v1::ListSweepsRequest& request,
                        v1::ListSweepsResponse* response);
absl::Status ReadSurface(Store& store, const v1::GetSurfaceRequest& request,
                         v1::GetSurfaceResponse* response);
// ReadSurface's surface with what it was built from: the points read (those
// at the places the filters name, Store::GetSweepPointsAt, or the whole
// sweep when they leave none) and the sweep's axes when the points are a
// part of it, so that other metrics can be laid over the same cells; and
// each cell's point (BuildSurface's cell_points).
struct SurfaceRead {
  v1::Surface surface;
  std::vector<StoredPoint> points;
  std::optional<SweepAxes> axes;  // empty: `points` are the whole sweep
  std::vector<std::vector<int64_t>> cell_points;
};
absl::StatusOr<SurfaceRead> ReadSurfaceOver(Store& store, const v1::GetSurfaceRequest& request);
// A surface of `request` over the points `read` holds, labelled as
// ReadSurfaceOver labelled its own.
absl::StatusOr<v1::Surface> SurfaceOverRead(const SurfaceRead& read,
                                            const v1::GetSurfaceRequest& request);
// The values the sweep's points take on its grid axes (robots, resolvers,
// r, rho, w0), as the store keeps them beside the points: no point is read.
absl::StatusOr<SweepAxes> ReadSweepAxes(Store& store, int64_t sweep_id);
absl::Status ReadFitTable(Store& store, const v1::GetFitTableRequest& request,
                          v1::GetFitTableResponse* response);
absl::Status ReadPoint(Store& store, const v1::GetPointRequest& request,
                       v1::GetPointResponse* response);

// ExportSweep reads the store a page at a time: this many points, or fewer
// once they hold kExportPageBytes of arrays.
inline constexpr int kExportPagePoints = 16;
inline constexpr int64_t kExportPageBytes = 4 << 20;
// ExportSweep's messages, every point in index order, each handed to `each`
// as it is read (a page at a time); the first error, `each`'s included,
// stops it.
absl::Status ReadExport(Store& store, const v1::ExportSweepRequest& request,
                        const std::function<absl::Status(const v1::ExportSweepResponse&)>& each);

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_READS_H_
