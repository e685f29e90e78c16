// The dashboard: a JSON read API under /api/v1/ and the pages that draw it
// (web/), served on the coordinator's HTTP listener (server/metrics_http.h).
// docs/DASHBOARD.md documents every route with curl examples.
//
// The API answers what the gRPC SweepService reads answer, built by the same
// functions (server/reads.h, server/surface.h): sweeps, one sweep, its
// status, surfaces, fit tables, one point, stats; and beside them the
// workers, the regime boundaries (r_s) that the stored points show, and the
// regime maps over two axes (client/map_plane.h: the map `clpsweep plot
// --kind map` rebuilds from the same points).
// Bodies are the proto3 JSON mapping of the gRPC reply (the proto's field
// names, enums by name, 64-bit integers as strings, every field printed),
// except where docs/DASHBOARD.md says otherwise: a surface's holes are null.
//
// Auth is the gRPC client token: "Authorization: Bearer TOKEN", or the
// HttpOnly, SameSite=Strict cookie that POST /api/v1/login (the token in a
// JSON body) or GET /login?once=SECRET (a one-time secret, IssueLoginSecret)
// sets. Without either, the API answers 401 and a page the login page; the
// worker token gets 403, as over gRPC. Errors are
// {"error": {"code": "NOT_FOUND", "message": "..."}}, the code the gRPC
// call would give, with the HTTP status grpc-gateway maps it to.
//
// Every answer carries a Content-Security-Policy that allows no inline
// script and nothing from another origin, X-Content-Type-Options: nosniff,
// no Access-Control-Allow-Origin (no CORS) and Cache-Control: no-store
// (assets: no-cache); every 200 an ETag, and a request whose If-None-Match
// names it gets 304 and no body.
//
// Thread safety: Handle may be called from many threads at once.
#ifndef CLPSWEEP_SERVER_HTTP_API_H_
#define CLPSWEEP_SERVER_HTTP_API_H_

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "absl/status/statusor.h"
#include "server/clock.h"
#include "server/coordinator.h"
#include "server/metrics_http.h"

namespace clpsweep::server {

struct DashboardOptions {
  std::string client_token;          // required: what the API and the login take
  std::string worker_token = {};     // recognised, to answer 403 as gRPC does
  bool secure_cookie = false;        // the listener is HTTPS: the cookie gets Secure
  double session_ttl_s = 12 * 3600;  // a login's cookie lives this long
  int max_sessions = 1024;           // beyond it the oldest login is dropped
  int max_sweeps = 1000;             // the most /api/v1/sweeps?limit= lists
  // A reply larger than this is refused with RESOURCE_EXHAUSTED (a
  // surface or a point with its arrays of a huge sweep): filter the axes,
  // or ask a point without its arrays.
  int64_t max_response_bytes = 64 << 20;
  // Replies of the routes that read a sweep's points (surfaces, fits,
  // boundaries, maps, axes) kept for reuse while the sweep has not changed, so
  // that ten dashboards on one sweep cost one read of its points.
  int cached_replies = 64;
};

class Dashboard {
 public:
  // REQUIRES: coordinator and clock outlive the dashboard.
  Dashboard(Coordinator* coordinator, Clock* clock, DashboardOptions options);
  ~Dashboard();

  // A fresh secret for GET /login?once=SECRET: it signs in once, within
  // ttl_s seconds, and is then forgotten.
  std::string IssueLoginSecret(double ttl_s);

  HttpResponse Handle(const HttpRequest& request);

 private:
  struct State;
  Coordinator* const coordinator_;
  Clock* const clock_;
  const DashboardOptions options_;
  std::unique_ptr<State> state_;
};

// INVALID_ARGUMENT unless the options can guard a dashboard (a client
// token of 16 characters or more).
absl::Status CheckDashboardOptions(const DashboardOptions& options);

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_HTTP_API_H_
