// A small HTTP server for Prometheus: GET /metrics answers with the text
// that `render` returns (a 503 with the reason when it fails). Nothing else
// is served; it holds no secrets, so it needs no token, but it listens on
// loopback unless told otherwise.
#ifndef CLPSWEEP_SERVER_METRICS_HTTP_H_
#define CLPSWEEP_SERVER_METRICS_HTTP_H_

#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace clpsweep::server {

class MetricsHttpServer {
 public:
  virtual ~MetricsHttpServer() = default;  // stops serving
  virtual int port() const = 0;
};

// Starts serving on `listen` (host:port; port 0 picks a free one).
// INVALID_ARGUMENT for a malformed address, UNAVAILABLE when it cannot be
// bound.
absl::StatusOr<std::unique_ptr<MetricsHttpServer>> StartMetricsHttp(
    const std::string& listen, std::function<absl::StatusOr<std::string>()> render);

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_METRICS_HTTP_H_
