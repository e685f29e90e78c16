#include "worker/connection.h"

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "absl/strings/str_cat.h"
#include "clpsweep/v1/clpsweep.grpc.pb.h"
#include "common/channel.h"
#include "proto/convert.h"

namespace clpsweep::worker {
namespace {

class GrpcConnection : public CoordinatorConnection {
 public:
  explicit GrpcConnection(const WorkerOptions& options)
      : token_(options.token), rpc_timeout_s_(options.rpc_timeout_s) {
    ChannelOptions channel;
    channel.tls_ca_pem = options.tls_ca_pem;
    channel.tls_server_name = options.tls_server_name;
    // Reconnect quickly after the coordinator comes back.
    channel.max_reconnect_backoff_s = options.max_backoff_s;
    channel_ = MakeChannel(options.coordinator, channel);
    stub_ = v1::WorkerService::NewStub(channel_);
  }

  absl::Status LeaseJobs(const v1::LeaseJobsRequest& request,
                         v1::LeaseJobsResponse* response) override {
    return wire::FromGrpcStatus(stub_->LeaseJobs(Context().get(), request, response));
  }
  absl::Status Heartbeat(const v1::HeartbeatRequest& request,
                         v1::HeartbeatResponse* response) override {
    return wire::FromGrpcStatus(stub_->Heartbeat(Context().get(), request, response));
  }
  absl::Status CompleteJob(const v1::CompleteJobRequest& request) override {
    v1::CompleteJobResponse response;
    return wire::FromGrpcStatus(stub_->CompleteJob(Context().get(), request, &response));
  }
  absl::Status CompleteJobs(const v1::CompleteJobsRequest& request,
                            v1::CompleteJobsResponse* response) override {
    return wire::FromGrpcStatus(stub_->CompleteJobs(Context().get(), request, response));
  }
  absl::Status FailJob(const v1::FailJobRequest& request) override {
    v1::FailJobResponse response;
    return wire::FromGrpcStatus(stub_->FailJob(Context().get(), request, &response));
  }

  bool Connected() override { return channel_->GetState(false) == GRPC_CHANNEL_READY; }
  bool WaitForConnected(std::chrono::system_clock::time_point deadline) override {
    return channel_->WaitForConnected(deadline);
  }

 private:
  std::unique_ptr<grpc::ClientContext> Context() {
    auto context = std::make_unique<grpc::ClientContext>();
    context->AddMetadata("authorization", absl::StrCat("Bearer ", token_));
    context->set_deadline(std::chrono::system_clock::now() +
                          std::chrono::milliseconds(static_cast<int64_t>(rpc_timeout_s_ * 1000)));
    return context;
  }

  const std::string token_;
  const double rpc_timeout_s_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::WorkerService::Stub> stub_;
};

}  // namespace

std::unique_ptr<CoordinatorConnection> ConnectGrpc(const WorkerOptions& options) {
  return std::make_unique<GrpcConnection>(options);
}

}  // namespace clpsweep::worker
