// clpsweep-server: the coordinator. It keeps every sweep, job, lease and
// result in one SQLite file and serves clients and workers over gRPC.
#include <csignal>
#include <iostream>

#include "CLI/CLI.hpp"
#include "common/file.h"
#include "common/log.h"
#include "common/secrets.h"
#include "server/embedded.h"
#include "server/http_api.h"
#include "server/metrics.h"
#include "server/metrics_http.h"

namespace {

struct Flags {
  std::string listen = "127.0.0.1:7461";
  std::string db = "clpsweep.db";
  std::string client_token_file, worker_token_file;
  std::string tls_cert, tls_key;
  std::string metrics_listen;
  std::string dashboard = "auto";
  bool http_tls = false;
  double lease_ttl = 30;
  int max_attempts = 3;
  int64_t max_points = 100000;
  int points_per_job = 2;
  int64_t write_at_once = 16384;
  double shutdown_grace = 10;
  bool quiet = false;
  bool full_check = false;
};

int Fail(const absl::Status& status) {
  std::cerr << "clpsweep-server: error: " << status.message() << "\n";
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  Flags f;
  CLI::App app{"clpsweep-server: the sweep coordinator (gRPC, SQLite)"};
  app.add_option("--listen", f.listen, "Address to listen on, host:port")->capture_default_str();
  app.add_option("--db", f.db, "SQLite database file (created if missing)")->capture_default_str();
  app.add_option("--client-token-file", f.client_token_file,
                 "File holding the client bearer token (else $CLPSWEEP_CLIENT_TOKEN)");
  app.add_option("--worker-token-file", f.worker_token_file,
                 "File holding the worker bearer token (else $CLPSWEEP_WORKER_TOKEN)");
  app.add_option("--tls-cert", f.tls_cert, "PEM server certificate (with --tls-key: TLS)");
  app.add_option("--tls-key", f.tls_key, "PEM private key of the certificate");
  app.add_option("--lease-ttl", f.lease_ttl, "Seconds a lease lives without a heartbeat")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-attempts", f.max_attempts, "Leases of a job before its points FAIL")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  app.add_option("--max-points", f.max_points, "Largest sweep accepted, in points")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{1}, int64_t{100000000}));
  app.add_option("--points-per-job", f.points_per_job, "Points per job when a sweep does not say")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  app.add_option("--write-at-once", f.write_at_once,
                 "A sweep of more points is stored after its submission returns, a piece at a "
                 "time, while workers run the jobs of the points stored (server/SCHEMA.md)")
      ->capture_default_str()
      ->check(CLI::Range(int64_t{1}, int64_t{100000000}));
  app.add_option("--shutdown-grace", f.shutdown_grace,
                 "Seconds running calls get to finish on SIGTERM")
      ->capture_default_str();
  app.add_option("--metrics-listen", f.metrics_listen,
                 "Serve Prometheus metrics over HTTP at host:port/metrics (default: off)");
  app.add_option("--dashboard", f.dashboard,
                 "The web dashboard and JSON API (docs/DASHBOARD.md) on the --metrics-listen "
                 "listener: on, off, or auto (on for a loopback address or with --http-tls; "
                 "off otherwise, where the token would cross the network in clear)")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "on", "off"}));
  app.add_flag("--http-tls", f.http_tls,
               "Serve the --metrics-listen listener over HTTPS with --tls-cert and --tls-key");
  app.add_flag("--full-check", f.full_check,
               "At start, check the database with SQLite's integrity_check (every index too; "
               "minutes for a large file) instead of its quick_check");
  app.add_flag("--quiet", f.quiet, "Log warnings and errors only");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);
    std::cerr << "clpsweep-server: error: " << e.what() << " (see --help)\n";
    return 2;
  }
  clpsweep::SetLogOptions("clpsweep-server", !f.quiet);

  // Signals are taken by a waiting thread, not a handler, so shutdown runs
  // as ordinary code.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  clpsweep::server::EmbeddedOptions options;
  options.db = f.db;
  options.server.listen = f.listen;
  absl::StatusOr<std::string> client_token =
      clpsweep::ReadToken(f.client_token_file, "CLPSWEEP_CLIENT_TOKEN");
  if (!client_token.ok()) return Fail(client_token.status());
  absl::StatusOr<std::string> worker_token =
      clpsweep::ReadToken(f.worker_token_file, "CLPSWEEP_WORKER_TOKEN");
  if (!worker_token.ok()) return Fail(worker_token.status());
  options.server.client_token = *client_token;
  options.server.worker_token = *worker_token;
  if (!f.tls_cert.empty() || !f.tls_key.empty()) {
    absl::StatusOr<std::string> cert = clpsweep::ReadFile(f.tls_cert);
    if (!cert.ok()) return Fail(cert.status());
    absl::StatusOr<std::string> key = clpsweep::ReadFile(f.tls_key);
    if (!key.ok()) return Fail(key.status());
    options.server.tls_cert_pem = *cert;
    options.server.tls_key_pem = *key;
  }
  options.store.max_attempts = f.max_attempts;
  options.store.full_check = f.full_check;
  options.coordinator.lease_ttl_s = f.lease_ttl;
  options.coordinator.default_points_per_job = f.points_per_job;
  options.coordinator.limits.max_points = f.max_points;
  options.coordinator.points_written_at_once = f.write_at_once;
  absl::StatusOr<std::unique_ptr<clpsweep::server::EmbeddedCoordinator>> server =
      clpsweep::server::EmbeddedCoordinator::Start(options);
  if (!server.ok()) return Fail(server.status());
  clpsweep::server::Coordinator& coordinator = (*server)->coordinator();
  clpsweep::LogInfo("listening on port ", (*server)->port(), " (", f.listen, "), database ", f.db,
                    options.server.tls_cert_pem.empty() ? ", plaintext" : ", TLS");
  std::unique_ptr<clpsweep::server::Dashboard> dashboard;
  std::unique_ptr<clpsweep::server::MetricsHttpServer> metrics;
  if (!f.metrics_listen.empty()) {
    if (f.http_tls && (f.tls_cert.empty() || f.tls_key.empty())) {
      return Fail(absl::InvalidArgumentError("--http-tls needs --tls-cert and --tls-key"));
    }
    clpsweep::server::HttpListenOptions http;
    http.listen = f.metrics_listen;
    http.render_metrics = [&coordinator]() -> absl::StatusOr<std::string> {
      absl::StatusOr<clpsweep::server::CoordinatorStats> stats = coordinator.Stats();
      if (!stats.ok()) return stats.status();
      return clpsweep::server::RenderPrometheus(*stats);
    };
    if (f.http_tls) {
      http.tls_cert_file = f.tls_cert;
      http.tls_key_file = f.tls_key;
    }
    const bool loopback = clpsweep::server::IsLoopbackAddress(f.metrics_listen);
    const bool serve = f.dashboard == "on" || (f.dashboard == "auto" && (loopback || f.http_tls));
    if (serve) {
      clpsweep::server::DashboardOptions dashboard_options;
      dashboard_options.client_token = options.server.client_token;
      dashboard_options.worker_token = options.server.worker_token;
      dashboard_options.secure_cookie = f.http_tls;
      if (absl::Status s = clpsweep::server::CheckDashboardOptions(dashboard_options); !s.ok()) {
        return Fail(s);
      }
      dashboard = std::make_unique<clpsweep::server::Dashboard>(&coordinator, &(*server)->clock(),
                                                                dashboard_options);
      http.handler = [d = dashboard.get()](const clpsweep::server::HttpRequest& request) {
        return d->Handle(request);
      };
      if (!loopback && !f.http_tls) {
        clpsweep::LogWarning("the dashboard on ", f.metrics_listen,
                             " is plain HTTP: its token and cookie cross the network in clear "
                             "(--http-tls serves it over HTTPS)");
      }
    } else if (f.dashboard == "auto") {
      clpsweep::LogInfo("dashboard off: ", f.metrics_listen,
                        " is not loopback and --http-tls is not set (--dashboard on forces it)");
    }
    absl::StatusOr<std::unique_ptr<clpsweep::server::MetricsHttpServer>> started =
        clpsweep::server::StartHttp(http);
    if (!started.ok()) return Fail(started.status());
    metrics = *std::move(started);
    const std::string scheme = f.http_tls ? "https://" : "http://";
    const std::string host = f.metrics_listen.substr(0, f.metrics_listen.rfind(':'));
    clpsweep::LogInfo("metrics on ", scheme, host, ":", metrics->port(), "/metrics");
    if (dashboard) clpsweep::LogInfo("dashboard on ", scheme, host, ":", metrics->port(), "/");
  }
  // Tests and scripts read the bound ports (useful with port 0) from here.
  if (metrics) std::cout << "metrics " << metrics->port() << "\n";
  std::cout << "listening " << (*server)->port() << std::endl;

  int signal = 0;
  sigwait(&signals, &signal);
  clpsweep::LogInfo("signal ", signal, ": shutting down, grace ", f.shutdown_grace, " s");
  metrics.reset();  // before the dashboard it calls
  dashboard.reset();
  (*server)->Shutdown(f.shutdown_grace);
  (*server)->Wait();
  clpsweep::LogInfo("stopped");
  return 0;
}
