// Where the commands that read a sweep's results get them: a coordinator
// over gRPC (Connection, client/connection.h) or a database file read in
// process (OpenDatabase, client/local_results.h: `--db FILE`). Both answer
// with the messages of SweepService's read calls, built by the same code
// (server/reads.h), so a command is written once and prints the same from
// either.
#ifndef CLPSWEEP_CLIENT_RESULTS_SOURCE_H_
#define CLPSWEEP_CLIENT_RESULTS_SOURCE_H_

#include <functional>
#include <string>

#include "absl/status/status.h"
#include "clpsweep/v1/clpsweep.pb.h"

namespace clpsweep::client {

class ResultsSource {
 public:
  virtual ~ResultsSource() = default;

  virtual absl::Status GetSweep(const v1::GetSweepRequest& request,
                                v1::GetSweepResponse* response) = 0;
  virtual absl::Status ListSweeps(const v1::ListSweepsRequest& request,
                                  v1::ListSweepsResponse* response) = 0;
  virtual absl::Status GetSurface(const v1::GetSurfaceRequest& request,
                                  v1::GetSurfaceResponse* response) = 0;
  virtual absl::Status GetFitTable(const v1::GetFitTableRequest& request,
                                   v1::GetFitTableResponse* response) = 0;
  virtual absl::Status GetPoint(const v1::GetPointRequest& request,
                                v1::GetPointResponse* response) = 0;
  // Every point of the sweep in index order, each message handed to `each`
  // as it comes; the first error (`each`'s included) ends it.
  virtual absl::Status ExportSweep(
      const v1::ExportSweepRequest& request,
      const std::function<absl::Status(const v1::ExportSweepResponse&)>& each) = 0;
  // The coordinator's counts and engine version. From a file: its store's
  // counts and this build's engine version, with no activity (no workers,
  // rates or uptime: no coordinator serves it).
  virtual absl::Status GetStats(v1::GetStatsResponse* response) = 0;

  // Whether a coordinator serves these results (with workers that may be
  // running the sweep), rather than a file read as it is.
  virtual bool HasCoordinator() const = 0;
};

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_RESULTS_SOURCE_H_
