// The gRPC edge of the coordinator: both services on one server, with
// bearer-token roles, optional TLS, the health service and reflection.
#ifndef CLPSWEEP_SERVER_SERVICE_H_
#define CLPSWEEP_SERVER_SERVICE_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "server/coordinator.h"

namespace clpsweep::server {

struct ServerOptions {
  std::string listen = "127.0.0.1:7461";  // host:port; port 0 picks a free one
  std::string client_token;               // SweepService calls need this one
  std::string worker_token;               // WorkerService calls need this one
  std::string tls_cert_pem, tls_key_pem;  // both set: TLS; both empty: plaintext
  int max_message_bytes = 256 << 20;      // results with spectra are large
  // Threads running the bodies of the calls that write (submissions,
  // cancellations, every worker call). Writes wait on the store's commits;
  // the more of them wait at once, the more share one commit.
  int handler_threads = 16;
  // Threads running the queries (and reading exports' pages), apart from
  // the writers: a query never waits for a thread behind writes stuck on
  // the store, nor a write behind long queries.
  int read_threads = 4;
};

// A started server. Destroying it shuts it down (in-flight calls get a
// grace period of `shutdown_grace_s`).
class RunningServer {
 public:
  virtual ~RunningServer() = default;
  virtual int port() const = 0;
  // Stops accepting calls, lets running ones finish for up to grace_s, then
  // cancels the rest. Idempotent.
  virtual void Shutdown(double grace_s) = 0;
  virtual void Wait() = 0;
};

// Starts serving `coordinator` (which must outlive the server).
// INVALID_ARGUMENT when a token is missing or both tokens are equal (the
// roles must differ), UNAVAILABLE when the address cannot be bound.
absl::StatusOr<std::unique_ptr<RunningServer>> StartServer(Coordinator* coordinator,
                                                           const ServerOptions& options);

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_SERVICE_H_
