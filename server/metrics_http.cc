#include "server/metrics_http.h"

#include <httplib.h>

#include <chrono>
#include <thread>

#include <arpa/inet.h>

#include "absl/strings/ascii.h"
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

absl::StatusOr<std::unique_ptr<MetricsHttpServer>> StartHttp(const HttpListenOptions& options) {
  const std::string& listen = options.listen;
  const size_t colon = listen.rfind(':');
  int port = -1;
  if (colon == std::string::npos || colon == 0 ||
      !absl::SimpleAtoi(listen.substr(colon + 1), &port) || port < 0 || port > 65535) {
    return absl::InvalidArgumentError(
        absl::StrCat("HTTP address '", listen, "' must be host:port (port 0-65535)"));
  }
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError("HTTPS needs both a certificate and its key");
  }
  std::string host = listen.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  std::unique_ptr<httplib::Server> server;
  if (!options.tls_cert_file.empty()) {
    auto tls = std::make_unique<httplib::SSLServer>(options.tls_cert_file.c_str(),
                                                    options.tls_key_file.c_str());
    if (!tls->is_valid()) {
      return absl::UnavailableError(absl::StrCat("cannot load the HTTPS certificate ",
                                                 options.tls_cert_file, " and key ",
                                                 options.tls_key_file));
    }
    server = std::move(tls);
  } else {
    server = std::make_unique<httplib::Server>();
  }
  // httplib's default adds SO_REUSEPORT, which would let a second
  // coordinator bind the same port and take half the scrapes.
  server->set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  server->set_payload_max_length(options.max_request_bytes);
  if (options.render_metrics) {
    server->Get("/metrics", [render = options.render_metrics](const httplib::Request&,
                                                              httplib::Response& response) {
      absl::StatusOr<std::string> text = render();
      if (!text.ok()) {
        response.status = 503;
        response.set_content(std::string(text.status().message()) + "\n", "text/plain");
        return;
      }
      response.set_content(*std::move(text), "text/plain; version=0.0.4; charset=utf-8");
    });
  }
  if (options.handler) {
    auto serve = [handler = options.handler](const httplib::Request& request,
                                             httplib::Response& response) {
      HttpRequest in;
      in.method = request.method;
      in.path = request.path;
      in.query.insert(request.params.begin(), request.params.end());
      for (const auto& [name, value] : request.headers) {
        in.headers[absl::AsciiStrToLower(name)] = value;
      }
      in.body = request.body;
      HttpResponse out = handler(in);
      response.status = out.status;
      for (auto& [name, value] : out.headers) response.set_header(name, value);
      if (out.status == 304 || request.method == "HEAD") {
        // No body; httplib would otherwise add one of its own.
        response.body.clear();
        return;
      }
      response.set_content(std::move(out.body), out.content_type);
    };
    // After /metrics: httplib tries the handlers in the order registered.
    server->Get(".*", serve);
    server->Post(".*", serve);
    server->Put(".*", serve);
    server->Delete(".*", serve);
    server->Patch(".*", serve);
    server->Options(".*", serve);
  } else {
    server->Get("/", [](const httplib::Request&, httplib::Response& response) {
      response.set_content("clpsweep-server metrics: GET /metrics\n", "text/plain");
    });
  }
  int bound = -1;
  if (port == 0) {
    bound = server->bind_to_any_port(host);
  } else if (server->bind_to_port(host, port)) {
    bound = port;
  }
  if (bound <= 0) {
    return absl::UnavailableError(absl::StrCat("cannot listen for HTTP on ", listen));
  }
  return std::make_unique<HttplibMetricsServer>(bound, std::move(server));
}

absl::StatusOr<std::unique_ptr<MetricsHttpServer>> StartMetricsHttp(
    const std::string& listen, std::function<absl::StatusOr<std::string>()> render) {
  HttpListenOptions options;
  options.listen = listen;
  options.render_metrics = std::move(render);
  return StartHttp(options);
}

bool IsLoopbackAddress(const std::string& listen) {
  const size_t colon = listen.rfind(':');
  std::string host = colon == std::string::npos ? listen : listen.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  host = absl::AsciiStrToLower(host);
  if (host == "localhost" || host == "::1") return true;
  in_addr v4{};
  return inet_pton(AF_INET, host.c_str(), &v4) == 1 && (ntohl(v4.s_addr) >> 24) == 127;
}

}  // namespace clpsweep::server
