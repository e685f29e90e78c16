// A client's connection to a coordinator: the channel, its credentials and
// the bearer token attached to every call.
#ifndef CLPSWEEP_CLIENT_CONNECTION_H_
#define CLPSWEEP_CLIENT_CONNECTION_H_

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "client/results_source.h"
#include "clpsweep/v1/clpsweep.grpc.pb.h"

namespace clpsweep::client {

struct ConnectionOptions {
  std::string server;       // host:port; default $CLPSWEEP_SERVER, else 127.0.0.1:7461
  std::string token;        // the client bearer token
  std::string token_file;   // else this file, else $CLPSWEEP_CLIENT_TOKEN
  std::string tls_ca_file;  // set: TLS, verifying the server with this CA
  std::string tls_ca_pem;   // or the CA itself
  std::string tls_server_name;
  double timeout_s = 60;  // per unary call
};

// A coordinator's results are one ResultsSource: each read call is its RPC,
// its errors as CallError says them.
class Connection : public ResultsSource {
 public:
  // Resolves the defaults above; NOT_FOUND when no token can be had.
  static absl::StatusOr<std::unique_ptr<Connection>> Open(ConnectionOptions options);

  absl::Status GetSweep(const v1::GetSweepRequest& request,
                        v1::GetSweepResponse* response) override;
  absl::Status ListSweeps(const v1::ListSweepsRequest& request,
                          v1::ListSweepsResponse* response) override;
  absl::Status GetSurface(const v1::GetSurfaceRequest& request,
                          v1::GetSurfaceResponse* response) override;
  absl::Status GetFitTable(const v1::GetFitTableRequest& request,
                           v1::GetFitTableResponse* response) override;
  absl::Status GetPoint(const v1::GetPointRequest& request,
                        v1::GetPointResponse* response) override;
  absl::Status ExportSweep(
      const v1::ExportSweepRequest& request,
      const std::function<absl::Status(const v1::ExportSweepResponse&)>& each) override;
  absl::Status GetStats(v1::GetStatsResponse* response) override;
  bool HasCoordinator() const override { return true; }

  v1::SweepService::Stub& stub() { return *stub_; }
  // A context carrying the token, with the unary deadline (none when
  // `streaming`).
  std::unique_ptr<grpc::ClientContext> Context(bool streaming = false) const;
  const std::string& server() const { return options_.server; }

 private:
  ConnectionOptions options_;
  std::unique_ptr<v1::SweepService::Stub> stub_;
};

// The message of a failed call: the coordinator's own error as it said it
// (naming the coordinator for its UNAVAILABLE), or "coordinator ADDRESS
// unreachable: ..." when the call never got an answer from it.
absl::Status CallError(const grpc::Status& status, const std::string& server);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_CONNECTION_H_
