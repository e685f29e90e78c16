#include "server/metrics_http.h"

#include <httplib.h>

#include <chrono>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace clpsweep::server {
namespace {

class HttplibMetricsServer : public MetricsHttpServer {
 public:
  HttplibMetricsServer(int port, std::unique_ptr<httplib::Server> server)
      : port_(port), server_(std::move(server)) {
    thread_ = std::thread([this] { server_->listen_after_bind(); });
    // stop() before the loop runs would be lost, and the join below would
    // wait forever: return only once it runs.
    while (!server_->is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ~HttplibMetricsServer() override {
    server_->stop();
    thread_.join();
  }
  int port() const override { return port_; }

 private:
  const int port_;
  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<MetricsHttpServer>> StartMetricsHttp(
    const std::string& listen, std::function<absl::StatusOr<std::string>()> render) {
  const size_t colon = listen.rfind(':');
  int port = -1;
  if (colon == std::string::npos || colon == 0 ||
      !absl::SimpleAtoi(listen.substr(colon + 1), &port) || port < 0 || port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("metrics address '", listen, "' must be host:port (port 0-65535)"));
  }
  std::string host = listen.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  auto server = std::make_unique<httplib::Server>();
  // httplib's default adds SO_REUSEPORT, which would let a second
  // coordinator bind the same port and take half the scrapes.
  server->set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  server->Get("/metrics", [render](const httplib::Request&, httplib::Response& response) {
    absl::StatusOr<std::string> text = render();
    if (!text.ok()) {
      response.status = 503;
      response.set_content(std::string(text.status().message()) + "\n", "text/plain");
      return;
    }
    response.set_content(*std::move(text), "text/plain; version=0.0.4; charset=utf-8");
  });
  server->Get("/", [](const httplib::Request&, httplib::Response& response) {
    response.set_content("clpsweep-server metrics: GET /metrics\n", "text/plain");
  });
  int bound = -1;
  if (port == 0) {
    bound = server->bind_to_any_port(host);
  } else if (server->bind_to_port(host, port)) {
    bound = port;
  }
  if (bound <= 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen for metrics on ", listen));
  }
  return std::make_unique<HttplibMetricsServer>(bound, std::move(server));
}

}  // namespace clpsweep::server
