// clpsweep-worker: computes sweep points for a coordinator until SIGTERM.
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include <csignal>
#include <iostream>
#include <thread>

#include "CLI/CLI.hpp"
#include "common/file.h"
#include "common/log.h"
#include "common/secrets.h"
#include "worker/worker.h"

int main(int argc, char** argv) {
  clpsweep::worker::WorkerOptions options;
  std::string token_file, tls_ca, health_listen, lockstep = "auto";
  bool quiet = false;
  CLI::App app{"clpsweep-worker: runs sweep points for a clpsweep coordinator"};
  app.add_option("--coordinator", options.coordinator, "Coordinator address, host:port")
      ->capture_default_str();
  app.add_option("--threads", options.threads, "OpenMP threads running points (0: every core)")
      ->capture_default_str()
      ->check(CLI::Range(0, 4096));
  app.add_option("--token-file", token_file,
                 "File holding the worker bearer token (else $CLPSWEEP_WORKER_TOKEN)");
  app.add_option("--tls-ca", tls_ca, "PEM CA certificate: connect with TLS and verify the server");
  app.add_option("--tls-server-name", options.tls_server_name,
                 "Name to check in the server certificate (default: the address's host)");
  app.add_option("--worker-id", options.worker_id,
                 "Name in the coordinator's logs (default host:pid)");
  app.add_option("--grace", options.grace_s,
                 "Seconds after SIGTERM to finish the jobs in hand before handing them back")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--jobs-per-thread", options.jobs_per_thread,
                 "Jobs not yet run held per thread, at most: the worker leases while fewer than "
                 "threads x lanes points wait to start, and holds at most threads x this many jobs "
                 "and twice threads x lanes points not yet run (a larger job alone)")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  app.add_option("--lockstep", lockstep,
                 "How each thread runs its points: auto (in the lanes of the lockstep kernel, the "
                 "widest path this CPU runs), baseline, avx2 or avx512 (that path), off (one "
                 "point at a time, the one-point kernel); the same bits every way")
      ->capture_default_str();
  app.add_option("--health-listen", health_listen,
                 "Serve the gRPC health service at host:port: SERVING while the coordinator "
                 "answers (for Kubernetes probes; default: off)");
  app.add_flag("--quiet", quiet, "Log warnings and errors only");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);
    std::cerr << "clpsweep-worker: error: " << e.what() << " (see --help)\n";
    return 2;
  }
  if (absl::Status s = clpsweep::worker::ParseLockstepFlag(lockstep, &options); !s.ok()) {
    std::cerr << "clpsweep-worker: error: " << s.message() << " (see --help)\n";
    return 2;
  }
  clpsweep::SetLogOptions("clpsweep-worker", !quiet);
  absl::StatusOr<std::string> token = clpsweep::ReadToken(token_file, "CLPSWEEP_WORKER_TOKEN");
  if (!token.ok()) {
    std::cerr << "clpsweep-worker: error: " << token.status().message() << "\n";
    return 1;
  }
  options.token = *token;
  if (!tls_ca.empty()) {
    absl::StatusOr<std::string> ca = clpsweep::ReadFile(tls_ca);
    if (!ca.ok()) {
      std::cerr << "clpsweep-worker: error: " << ca.status().message() << "\n";
      return 1;
    }
    options.tls_ca_pem = *ca;
  }

  // SIGTERM (Slurm, Kubernetes) and SIGINT are taken by a thread that asks
  // the worker to stop; a second signal exits at once.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  // The health endpoint: a gRPC server with nothing but the standard health
  // service, NOT_SERVING until the first lease call gets an answer.
  std::unique_ptr<grpc::Server> health;
  if (!health_listen.empty()) {
    grpc::EnableDefaultHealthCheckService(true);
    // Reflection lets grpcurl list the endpoint; it also gives the server
    // a synchronous service, without which gRPC will not build one that
    // has only the default health service.
    grpc::reflection::InitProtoReflectionServerBuilderPlugin();
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort(health_listen, grpc::InsecureServerCredentials(), &port);
    health = builder.BuildAndStart();
    if (!health || port == 0) {
      std::cerr << "clpsweep-worker: error: cannot serve health on " << health_listen << "\n";
      return 1;
    }
    grpc::HealthCheckServiceInterface* service = health->GetHealthCheckService();
    service->SetServingStatus(false);
    options.on_reachability = [service](bool reachable) { service->SetServingStatus(reachable); };
    clpsweep::LogInfo("health service on port ", port);
    std::cout << "health " << port << std::endl;
  }
  clpsweep::worker::Worker worker(options);
  std::thread waiter([&] {
    int signal = 0;
    sigwait(&signals, &signal);
    clpsweep::LogInfo("signal ", signal, ": no more leases; finishing the jobs in hand");
    worker.Stop();
    sigwait(&signals, &signal);
    clpsweep::LogWarning("second signal: exiting now");
    std::_Exit(1);
  });
  waiter.detach();
  const absl::Status status = worker.Run();
  clpsweep::LogInfo("stopped: ", worker.stats().jobs_done.load(), " jobs, ",
                    worker.stats().points_done.load(), " points done");
  // OpenMP threads still inside a point at the grace deadline may run on:
  // leave without unwinding them.
  std::cout.flush();
  std::_Exit(status.ok() ? 0 : 1);
}
