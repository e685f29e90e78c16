// The coordinator's read replies as wire messages: what the gRPC
// SweepService answers and what the HTTP JSON API (server/http_api.h)
// prints, built by the same functions so that the two always agree.
#ifndef CLPSWEEP_SERVER_READS_H_
#define CLPSWEEP_SERVER_READS_H_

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

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_READS_H_
