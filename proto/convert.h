// The one place where wire messages (clpsweep.v1) meet the engine's domain
// types, and where absl::Status meets grpc::Status.
#ifndef CLPSWEEP_PROTO_CONVERT_H_
#define CLPSWEEP_PROTO_CONVERT_H_

#include <grpcpp/support/status.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "engine/point.h"
#include "engine/sweep.h"

namespace clpsweep::wire {

// The domain sweep of a wire spec, defaults filled in (SPEC.md's).
// InvalidArgument for what the wire allows but a sweep cannot be: an
// unspecified or unknown enum, a robot with neither joints nor links, both
// DOUBLET and NOISE. Point-level checks are left to engine::ExpandSweep.
absl::StatusOr<engine::SweepSpec> SweepFromProto(const v1::SweepSpec& spec);

// The spec of one point of a wire sweep: the sweep's options at the point's
// coordinates (robot_index, resolver_index, r, rho, w0).
absl::StatusOr<engine::PointSpec> PointSpecFromProto(const v1::SweepSpec& spec,
                                                     const v1::PointCoordinates& at);

v1::Resolver ResolverToProto(engine::ResolverKind kind);
v1::PointStatus PointStatusToProto(engine::PointStatus status);
v1::Regime RegimeToProto(engine::Regime regime);
absl::StatusOr<engine::Regime> RegimeFromProto(v1::Regime regime);  // refuses UNSPECIFIED

// Results, both ways, bit for bit.
void PointResultToProto(const engine::PointResult& result, v1::PointResult* out);
absl::StatusOr<engine::PointResult> PointResultFromProto(const v1::PointResult& result);

// The canonical codes map one to one.
grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

}  // namespace clpsweep::wire

#endif  // CLPSWEEP_PROTO_CONVERT_H_
