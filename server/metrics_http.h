// The coordinator's HTTP listener (cpp-httplib). It serves GET /metrics for
// Prometheus (the text that `render` returns, a 503 with the reason when it
// fails; no token, since it holds no secrets) and, when given a handler,
// everything else through it (the dashboard and its JSON API,
// server/http_api.h). It listens on loopback unless told otherwise.
#ifndef CLPSWEEP_SERVER_METRICS_HTTP_H_
#define CLPSWEEP_SERVER_METRICS_HTTP_H_

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"

namespace clpsweep::server {

// One HTTP request as a handler sees it: the method, the path without its
// query, the query's parameters (decoded; a name may repeat), the headers
// (names in lower case) and the body.
struct HttpRequest {
  std::string method;
  std::string path;
  std::multimap<std::string, std::string> query;
  std::map<std::string, std::string> headers;
  std::string body;
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "text/plain; charset=utf-8";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;  // beside Content-Type
};

using HttpHandler = std::function<HttpResponse(const HttpRequest&)>;

class MetricsHttpServer {
 public:
  virtual ~MetricsHttpServer() = default;  // stops serving
  virtual int port() const = 0;
};

struct HttpListenOptions {
  std::string listen;  // host:port; port 0 picks a free one
  // GET /metrics; empty: not served.
  std::function<absl::StatusOr<std::string>()> render_metrics;
  // Every other request; empty: "/" names /metrics and the rest is 404.
  // Called from the listener's threads, several at once.
  HttpHandler handler;
  // Both set: HTTPS with this PEM certificate (chain) and key, as files.
  std::string tls_cert_file, tls_key_file;
  size_t max_request_bytes = 1 << 20;  // larger bodies get 413
};

// Starts serving. INVALID_ARGUMENT for a malformed address or half a TLS
// pair, UNAVAILABLE when it cannot be bound or the certificate not loaded.
absl::StatusOr<std::unique_ptr<MetricsHttpServer>> StartHttp(const HttpListenOptions& options);

// StartHttp with /metrics only.
absl::StatusOr<std::unique_ptr<MetricsHttpServer>> StartMetricsHttp(
    const std::string& listen, std::function<absl::StatusOr<std::string>()> render);

// Whether host:port names a loopback address (127.0.0.0/8, [::1],
// localhost): the dashboard's default is on only there.
bool IsLoopbackAddress(const std::string& listen);

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_METRICS_HTTP_H_
