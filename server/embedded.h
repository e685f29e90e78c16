// A whole coordinator in one object: the SQLite store, the clock, the
// coordinator and the gRPC server that serves it, started together and
// stopped in the reverse order. clpsweep-server, `clpsweep run` and the
// service benchmark each hold one.
#ifndef CLPSWEEP_SERVER_EMBEDDED_H_
#define CLPSWEEP_SERVER_EMBEDDED_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "server/clock.h"
#include "server/coordinator.h"
#include "server/service.h"
#include "server/store.h"

namespace clpsweep::server {

struct EmbeddedOptions {
  std::string db;  // SQLite file, created if missing
  StoreOptions store;
  CoordinatorOptions coordinator;
  ServerOptions server;  // listen "host:0" picks a free port: see port()
};

class EmbeddedCoordinator {
 public:
  // Opens the store, builds the coordinator on the system clock and starts
  // serving it. The store's errors (a file that cannot be opened, a
  // corrupt database) and StartServer's (bad tokens, an address that cannot
  // be bound) as they are; nothing is left running on failure.
  static absl::StatusOr<std::unique_ptr<EmbeddedCoordinator>> Start(const EmbeddedOptions& options);

  // Shuts the server down (running calls get 1 s, unless Shutdown came
  // first), then closes the store.
  ~EmbeddedCoordinator();
  EmbeddedCoordinator(const EmbeddedCoordinator&) = delete;
  EmbeddedCoordinator& operator=(const EmbeddedCoordinator&) = delete;

  int port() const { return server_->port(); }
  // "127.0.0.1:PORT": the loopback address of the port bound.
  std::string loopback_address() const;
  Coordinator& coordinator() { return *coordinator_; }
  Store& store() { return *store_; }
  Clock& clock() { return clock_; }

  // Stops accepting calls and lets running ones finish for up to grace_s.
  // Idempotent.
  void Shutdown(double grace_s) { server_->Shutdown(grace_s); }
  // Returns once the server has shut down.
  void Wait() { server_->Wait(); }

 private:
  EmbeddedCoordinator() = default;

  // Declared in the order they are built; destroyed in the reverse.
  std::unique_ptr<Store> store_;
  SystemClock clock_;
  std::unique_ptr<Coordinator> coordinator_;
  std::unique_ptr<RunningServer> server_;
};

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_EMBEDDED_H_
