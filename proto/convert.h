// The one place where wire messages (clpsweep.v1) meet the engine's domain
// types, and where absl::Status meets grpc::Status.
#ifndef CLPSWEEP_PROTO_CONVERT_H_
#define CLPSWEEP_PROTO_CONVERT_H_

#include <grpcpp/support/status.h>

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "engine/point.h"
#include "engine/sweep.h"

namespace clpsweep::wire {

// Bounds on the text a peer sends, bytes, so that no request makes the
// coordinator store, log or send back megabytes of it.
inline constexpr size_t kMaxNameBytes = 256;      // a sweep's name
inline constexpr size_t kMaxWorkerIdBytes = 256;  // a worker's id
inline constexpr size_t kMaxErrorBytes = 4096;    // an error or a reason, in a result or FailJob

// InvalidArgument "FIELD is N bytes, more than the limit of MAX" when
// `value` is longer than `max` bytes (the value itself is not repeated).
absl::Status CheckLength(absl::string_view field, absl::string_view value, size_t max);

// The domain sweep of a wire spec, defaults filled in (docs/MODEL.md's).
// InvalidArgument for what the wire allows but a sweep cannot be: an
// unspecified or unknown enum, a name over kMaxNameBytes, a robot with
// neither joints nor links, a
// resolver parameter of another kind (ResolverSpecProblems), a resolver
// parameter that the sweep's axis over it sets too, both DOUBLET and NOISE. Point-level checks are
// left to engine::ExpandSweep.
absl::StatusOr<engine::SweepSpec> SweepFromProto(const v1::SweepSpec& spec);

// A field of a wire message that is wrong whatever the rest says, for the
// checks that both the coordinator and the sweep-file parser make.
struct FieldProblem {
  std::string field;  // relative to the message checked, e.g. "dls_lambda"
  std::string reason;
};

// What is wrong with a resolver whatever the sweep: a parameter its kind
// does not take (dls_lambda but not DLS, gp_gain but not GP), which it would
// ignore. SweepFromProto refuses a sweep with any of these.
std::vector<FieldProblem> ResolverSpecProblems(const v1::ResolverSpec& resolver);

// The spec of one point of a sweep: the sweep's options at the point's
// coordinates (robot_index, resolver_index, r, rho, w0, and link_scale,
// dls_lambda and gp_gain where set). InvalidArgument for
// coordinates outside its robots or resolvers. For many points of one wire
// sweep, convert it once (SweepFromProto) and call PointSpecAt for each.
absl::StatusOr<engine::PointSpec> PointSpecAt(const engine::SweepSpec& sweep,
                                              const v1::PointCoordinates& at);
absl::StatusOr<engine::PointSpec> PointSpecFromProto(const v1::SweepSpec& spec,
                                                     const v1::PointCoordinates& at);

v1::Resolver ResolverToProto(engine::ResolverKind kind);
// InvalidArgument for UNSPECIFIED or a value this build does not know.
absl::StatusOr<engine::ResolverKind> ResolverFromProto(v1::Resolver kind);
v1::PointStatus PointStatusToProto(engine::PointStatus status);
v1::Regime RegimeToProto(engine::Regime regime);
absl::StatusOr<engine::Regime> RegimeFromProto(v1::Regime regime);  // refuses UNSPECIFIED

// Results, both ways, bit for bit. PointResultFromProto refuses
// (InvalidArgument) what no engine computes: an unknown status, a non-finite
// scalar, paired arrays of unequal length, an error or reason text over
// kMaxErrorBytes.
void PointResultToProto(const engine::PointResult& result, v1::PointResult* out);
absl::StatusOr<engine::PointResult> PointResultFromProto(const v1::PointResult& result);

// The canonical codes map one to one. ToGrpcStatus is the coordinator's:
// its errors carry a v1::CoordinatorError in their details.
grpc::Status ToGrpcStatus(const absl::Status& status);
absl::Status FromGrpcStatus(const grpc::Status& status);

// Whether a failed call's status came from the coordinator (ToGrpcStatus)
// rather than from the transport.
bool FromCoordinator(const grpc::Status& status);

}  // namespace clpsweep::wire

#endif  // CLPSWEEP_PROTO_CONVERT_H_
