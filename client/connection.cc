#include "client/connection.h"

#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "common/channel.h"
#include "common/file.h"
#include "common/secrets.h"
#include "proto/convert.h"

namespace clpsweep::client {

absl::StatusOr<std::unique_ptr<Connection>> Connection::Open(ConnectionOptions options) {
  if (options.server.empty()) {
    const char* env = std::getenv("CLPSWEEP_SERVER");
    options.server = env != nullptr && *env != '\0' ? env : "127.0.0.1:7461";
  }
  if (options.token.empty()) {
    absl::StatusOr<std::string> token = ReadToken(options.token_file, "CLPSWEEP_CLIENT_TOKEN");
    if (!token.ok()) return token.status();
    options.token = *token;
  }
  if (!options.tls_ca_file.empty()) {
    absl::StatusOr<std::string> ca = ReadFile(options.tls_ca_file);
    if (!ca.ok()) return ca.status();
    options.tls_ca_pem = *ca;
  }
  ChannelOptions channel;
  channel.tls_ca_pem = options.tls_ca_pem;
  channel.tls_server_name = options.tls_server_name;
  channel.max_send_bytes = 64 << 20;
  auto connection = std::unique_ptr<Connection>(new Connection);
  connection->stub_ = v1::SweepService::NewStub(MakeChannel(options.server, channel));
  connection->options_ = std::move(options);
  return connection;
}

std::unique_ptr<grpc::ClientContext> Connection::Context(bool streaming) const {
  auto context = std::make_unique<grpc::ClientContext>();
  context->AddMetadata("authorization", absl::StrCat("Bearer ", options_.token));
  if (!streaming) {
    context->set_deadline(
        std::chrono::system_clock::now() +
        std::chrono::milliseconds(static_cast<int64_t>(options_.timeout_s * 1000)));
  }
  return context;
}

absl::Status Connection::GetSweep(const v1::GetSweepRequest& request,
                                  v1::GetSweepResponse* response) {
  return CallError(stub_->GetSweep(Context().get(), request, response), server());
}

absl::Status Connection::ListSweeps(const v1::ListSweepsRequest& request,
                                    v1::ListSweepsResponse* response) {
  return CallError(stub_->ListSweeps(Context().get(), request, response), server());
}

absl::Status Connection::GetSurface(const v1::GetSurfaceRequest& request,
                                    v1::GetSurfaceResponse* response) {
  return CallError(stub_->GetSurface(Context().get(), request, response), server());
}

absl::Status Connection::GetFitTable(const v1::GetFitTableRequest& request,
                                     v1::GetFitTableResponse* response) {
  return CallError(stub_->GetFitTable(Context().get(), request, response), server());
}

absl::Status Connection::GetPoint(const v1::GetPointRequest& request,
                                  v1::GetPointResponse* response) {
  return CallError(stub_->GetPoint(Context().get(), request, response), server());
}

absl::Status Connection::ExportSweep(
    const v1::ExportSweepRequest& request,
    const std::function<absl::Status(const v1::ExportSweepResponse&)>& each) {
  auto context = Context(/*streaming=*/true);
  auto reader = stub_->ExportSweep(context.get(), request);
  v1::ExportSweepResponse response;
  while (reader->Read(&response)) {
    if (absl::Status s = each(response); !s.ok()) {
      context->TryCancel();
      reader->Finish();
      return s;
    }
  }
  return CallError(reader->Finish(), server());
}

absl::Status Connection::GetStats(v1::GetStatsResponse* response) {
  return CallError(stub_->GetStats(Context().get(), v1::GetStatsRequest(), response), server());
}

absl::Status CallError(const grpc::Status& status, const std::string& server) {
  absl::Status s = wire::FromGrpcStatus(status);
  if (wire::FromCoordinator(status)) {
    // The coordinator answered: its own UNAVAILABLE (a busy or full
    // database) is not a network problem.
    if (s.code() == absl::StatusCode::kUnavailable) {
      return absl::Status(s.code(), absl::StrCat("coordinator ", server,
                                                 " could not serve the call: ", s.message()));
    }
    return s;
  }
  if (s.code() == absl::StatusCode::kUnavailable ||
      s.code() == absl::StatusCode::kDeadlineExceeded) {
    return absl::Status(s.code(),
                        absl::StrCat("coordinator ", server, " unreachable: ", s.message()));
  }
  return s;
}

}  // namespace clpsweep::client
