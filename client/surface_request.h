// A surface asked for by its parts: what the commands' GetSurface
// (client/queries.h) sends, and the plane a map reads (client/map_plane.h),
// built in one place with no connection.
#ifndef CLPSWEEP_CLIENT_SURFACE_REQUEST_H_
#define CLPSWEEP_CLIENT_SURFACE_REQUEST_H_

#include <cstdint>
#include <map>
#include <string>

#include "clpsweep/v1/clpsweep.pb.h"

namespace clpsweep::client {

struct SurfaceQuery {
  std::string metric, x_axis, y_axis;
  int joint = 1;
  std::map<std::string, std::string> where;
};

v1::GetSurfaceRequest SurfaceRequest(int64_t sweep_id, const SurfaceQuery& query);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_SURFACE_REQUEST_H_
