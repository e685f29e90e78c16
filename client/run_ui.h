// `clpsweep run --ui`: the dashboard (server/http_api.h) of the embedded
// coordinator on a loopback port, opened already signed in through a
// one-time secret in the printed address (as Jupyter does), and served
// until Ctrl-C once the sweep has ended.
#ifndef CLPSWEEP_CLIENT_RUN_UI_H_
#define CLPSWEEP_CLIENT_RUN_UI_H_

#include <memory>
#include <ostream>
#include <string>

#include "absl/status/statusor.h"
#include "server/clock.h"
#include "server/coordinator.h"

namespace clpsweep::client {

class RunDashboard {
 public:
  // Starts serving `coordinator` on 127.0.0.1:port (0: a free port) and
  // writes "dashboard http://127.0.0.1:PORT/login?once=SECRET" to out.
  // Takes SIGINT and SIGTERM from here on: call it before any other thread
  // starts, so that every thread inherits the blocked signals. Until
  // SweepEnded, a signal ends the process at once, as it would without
  // --ui (status 130 for SIGINT); after, it ends ServeUntilInterrupted.
  // REQUIRES: coordinator and clock outlive the object.
  static absl::StatusOr<std::unique_ptr<RunDashboard>> Start(server::Coordinator* coordinator,
                                                             server::Clock* clock,
                                                             const std::string& client_token,
                                                             int port, std::ostream& out);
  virtual ~RunDashboard() = default;  // stops serving, gives the signals back

  // Says the sweep is over, then serves until SIGINT or SIGTERM.
  virtual void ServeUntilInterrupted(std::ostream& out) = 0;
};

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_RUN_UI_H_
