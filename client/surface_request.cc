#include "client/surface_request.h"

namespace clpsweep::client {

v1::GetSurfaceRequest SurfaceRequest(int64_t sweep_id, const SurfaceQuery& query) {
  v1::GetSurfaceRequest request;
  request.set_sweep_id(sweep_id);
  request.set_metric(query.metric);
  request.set_joint(query.joint);
  request.set_x_axis(query.x_axis);
  request.set_y_axis(query.y_axis);
  for (const auto& [axis, value] : query.where) (*request.mutable_where())[axis] = value;
  return request;
}

}  // namespace clpsweep::client
