#include "server/service.h"

#include <google/protobuf/arena.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/support/message_allocator.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <optional>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "clpsweep/v1/clpsweep.grpc.pb.h"
#include "common/channel.h"
#include "common/log.h"
#include "common/secrets.h"
#include "common/thread_pool.h"
#include "proto/convert.h"
#include "server/reads.h"

namespace clpsweep::server {
namespace {

using grpc::CallbackServerContext;
using grpc::ServerUnaryReactor;

enum class Role { kClient, kWorker };

// UNAUTHENTICATED without a valid token of either role, PERMISSION_DENIED
// with the other role's token.
absl::Status Authorize(const CallbackServerContext* context, const ServerOptions& options,
                       Role role) {
  const auto& metadata = context->client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return absl::UnauthenticatedError("missing bearer token (authorization metadata)");
  }
  absl::string_view value(it->second.data(), it->second.size());
  if (!absl::ConsumePrefix(&value, "Bearer ")) {
    return absl::UnauthenticatedError("the authorization metadata must be 'Bearer TOKEN'");
  }
  const std::string token(value);
  const std::string& mine = role == Role::kClient ? options.client_token : options.worker_token;
  const std::string& other = role == Role::kClient ? options.worker_token : options.client_token;
  if (TokensEqual(token, mine)) return absl::OkStatus();
  if (TokensEqual(token, other)) {
    return absl::PermissionDeniedError(role == Role::kClient
                                           ? "a worker token cannot call the sweep service"
                                           : "a client token cannot call the worker service");
  }
  return absl::UnauthenticatedError("invalid bearer token");
}

// How every unary handler runs: the token is checked on gRPC's thread, the
// body (which may wait on the store) on `pool` (common/thread_pool.h): the
// writers' pool or the readers', and the body's status is the call's. The
// body fills the response; the request and response stay valid until
// Finish.
class Calls {
 public:
  explicit Calls(const ServerOptions& options) : options_(options) {}

  template <typename Body>
  ServerUnaryReactor* Run(CallbackServerContext* context, Role role, ThreadPool* pool, Body body) {
    ServerUnaryReactor* reactor = context->DefaultReactor();
    if (absl::Status s = Authorize(context, options_, role); !s.ok()) {
      reactor->Finish(wire::ToGrpcStatus(s));
      return reactor;
    }
    pool->Post([context, reactor, body = std::move(body)]() mutable {
      // A caller that gave up while the call waited for a thread: skip it.
      // Every write is safe to skip or to repeat (a worker retries).
      if (context->IsCancelled()) {
        reactor->Finish(grpc::Status::CANCELLED);
        return;
      }
      reactor->Finish(wire::ToGrpcStatus(body()));
    });
    return reactor;
  }

 private:
  const ServerOptions& options_;
};

// The worker calls' and ExtendSweep's messages, to and from the
// coordinator's types (server/jobs.h).
LeaseRequest LeaseRequestFromProto(const v1::LeaseJobsRequest& request) {
  return {request.worker_id(), request.engine_version(), request.max_jobs(), request.max_points()};
}

absl::Status LeasesToProto(const Leases& leases, v1::LeaseJobsResponse* out) {
  out->set_lease_ttl_s(leases.lease_ttl_s);
  for (const LeasedJob& leased : leases.jobs) {
    v1::Job* job = out->add_jobs();
    job->set_job_id(leased.job_id);
    job->set_lease_token(leased.lease_token);
    job->set_sweep_id(leased.sweep_id);
    if (!job->mutable_spec()->ParseFromString(leased.spec)) {
      return absl::DataLossError(absl::StrCat("sweep ", leased.sweep_id, ": stored spec corrupt"));
    }
    for (const PointRef& ref : leased.points) {
      v1::PointJob* point = job->add_points();
      point->set_key(ref.key);
      CoordinatesToProto(ref, point->mutable_coordinates());
    }
  }
  return absl::OkStatus();
}

HeartbeatRequest HeartbeatFromProto(const v1::HeartbeatRequest& request) {
  HeartbeatRequest out{request.worker_id(), {}};
  out.leases.reserve(request.leases_size());
  for (const v1::JobLease& lease : request.leases()) {
    out.leases.push_back({lease.job_id(), lease.lease_token()});
  }
  return out;
}

// INVALID_ARGUMENT for a result that no engine computes
// (wire::PointResultFromProto), or a key too long to be one.
absl::StatusOr<Completion> CompletionFromProto(const v1::CompleteJobRequest& request) {
  Completion out{
      request.worker_id(), request.job_id(), request.lease_token(), request.engine_version(), {}};
  out.results.reserve(request.results_size());
  for (const v1::PointResult& result : request.results()) {
    // Keys are hex SHA-256s; anything longer is not one, and is not echoed.
    if (absl::Status s = wire::CheckLength("a result's key", result.key(), 64); !s.ok()) return s;
    absl::StatusOr<engine::PointResult> domain = wire::PointResultFromProto(result);
    if (!domain.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("point ", result.key(), ": ", domain.status().message()));
    }
    out.results.push_back({result.key(), result.engine_version(), *std::move(domain)});
  }
  return out;
}

JobFailure JobFailureFromProto(const v1::FailJobRequest& request) {
  return {request.worker_id(), request.job_id(), request.lease_token(), request.error(),
          request.release()};
}

Extension ExtensionFromProto(const v1::ExtendSweepRequest& request) {
  Extension out;
  out.sweep_id = request.sweep_id();
  out.robots.assign(request.robot_indexes().begin(), request.robot_indexes().end());
  out.r.assign(request.r().begin(), request.r().end());
  for (const v1::GridPlace& place : request.at()) {
    out.at.push_back(
        {place.has_r() ? std::optional(place.r()) : std::nullopt,
         place.has_rho() ? std::optional(place.rho()) : std::nullopt,
         place.has_w0() ? std::optional(place.w0()) : std::nullopt,
         place.has_dls_lambda() ? std::optional(place.dls_lambda()) : std::nullopt,
         place.has_gp_gain() ? std::optional(place.gp_gain()) : std::nullopt,
         place.has_link_scale() ? std::optional(place.link_scale()) : std::nullopt});
  }
  return out;
}

// WatchSweep: one message at once, then one per change of the counts (at
// most ten a second), until the sweep ends or the client goes away. Woken
// by the coordinator's change notifications, so it holds no thread.
class WatchReactor : public grpc::ServerWriteReactor<v1::WatchSweepResponse> {
 public:
  WatchReactor(Coordinator* coordinator, int64_t sweep_id) : coordinator_(coordinator) {
    // Subscribed before the first status is asked for, so no change in
    // between is missed, and unsubscribed in OnDone, so no status reaches a
    // deleted reactor. The coordinator calls listeners under its own lock:
    // never call it while holding mutex_. The listener reads nothing: the
    // coordinator hands it the status. One handed over before handle_ is set
    // is dropped (the Publish below hands over one as new), so that the call
    // cannot end, and OnDone run, before the handle is known.
    const int64_t handle =
        coordinator_->Subscribe(sweep_id, [this](const absl::StatusOr<SweepInfo>& status) {
          std::lock_guard<std::mutex> lock(mutex_);
          if (handle_ != 0) OfferLocked(status);
        });
    {
      std::lock_guard<std::mutex> lock(mutex_);
      handle_ = handle;
    }
    coordinator_->Publish(sweep_id);  // the first status
  }

  void OnWriteDone(bool ok) override {
    std::lock_guard<std::mutex> lock(mutex_);
    writing_ = false;
    if (!ok) {
      FinishLocked(grpc::Status(grpc::StatusCode::CANCELLED, "the watcher went away"));
    } else if (final_sent_) {
      FinishLocked(grpc::Status::OK);
    } else if (pending_) {
      pending_ = false;
      WriteLocked();
    }
  }

  void OnCancel() override {
    std::lock_guard<std::mutex> lock(mutex_);
    FinishLocked(grpc::Status::CANCELLED);
  }

  void OnDone() override {
    coordinator_->Unsubscribe(handle_);
    delete this;
  }

 private:
  // A status from the coordinator: written now, or kept for when the write
  // in flight is done; one that changes nothing the watcher sees is
  // dropped, and changes short of the end are written at most every 100 ms
  // (a throttled one waits for the next change).
  void OfferLocked(const absl::StatusOr<SweepInfo>& status) {
    if (finished_) return;
    latest_ = status;
    if (writing_) {
      pending_ = true;
      return;
    }
    if (latest_.ok() && !IsFinal(latest_->state)) {
      if (latest_->points_done == last_done_ && latest_->state == last_state_) return;
      if (std::chrono::steady_clock::now() - last_write_ < std::chrono::milliseconds(100)) {
        pending_ = true;
        return;
      }
    }
    WriteLocked();
  }

  // Writes the latest status (or ends the call with its error).
  void WriteLocked() {
    if (finished_) return;
    if (!latest_.ok()) {
      FinishLocked(wire::ToGrpcStatus(latest_.status()));
      return;
    }
    last_done_ = latest_->points_done;
    last_state_ = latest_->state;
    last_write_ = std::chrono::steady_clock::now();
    final_sent_ = IsFinal(latest_->state);
    InfoToProto(*latest_, response_.mutable_status());
    writing_ = true;
    StartWrite(&response_);
  }

  void FinishLocked(const grpc::Status& status) {
    if (finished_) return;
    finished_ = true;
    Finish(status);
  }

  Coordinator* const coordinator_;
  int64_t handle_ = 0;
  std::mutex mutex_;
  absl::StatusOr<SweepInfo> latest_ = absl::UnavailableError("no status yet");
  bool writing_ = false, pending_ = false, final_sent_ = false, finished_ = false;
  int64_t last_done_ = -1;
  SweepState last_state_ = SweepState::kPending;
  std::chrono::steady_clock::time_point last_write_{};
  v1::WatchSweepResponse response_;
};

// ExportSweep: every point in index order, one message each, read from the
// store a page at a time on the read pool. At most one page is held: the
// next is read only once the last message of this one has been written
// (OnWriteDone), so an export the client does not read holds a page and one
// message, whatever the sweep's size, and a cancelled one reads nothing
// more. Everything is released in OnDone.
class ExportReactor : public grpc::ServerWriteReactor<v1::ExportSweepResponse> {
 public:
  ExportReactor(Coordinator* coordinator, int64_t sweep_id, ThreadPool* pool)
      : coordinator_(coordinator), sweep_id_(sweep_id), pool_(pool) {
    ReadPageLater();
  }

  void OnWriteDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status(grpc::StatusCode::CANCELLED, "the reader went away"));
      return;
    }
    WriteNextOrRead();
  }
  void OnCancel() override { cancelled_.store(true); }
  void OnDone() override { delete this; }

 private:
  void ReadPageLater() {
    pool_->Post([this] { ReadPage(); });
  }

  // On the pool: the page after the last point written, then its first
  // message. Each path ends in Finish or StartWrite, which gRPC follows with
  // OnDone or OnWriteDone: nothing here touches the reactor after them.
  void ReadPage() {
    if (cancelled_.load()) {
      Finish(grpc::Status::CANCELLED);
      return;
    }
    absl::StatusOr<std::vector<StoredPoint>> page =
        coordinator_->PointsPage(sweep_id_, after_index_, kExportPagePoints, kExportPageBytes);
    if (!page.ok()) {
      Finish(wire::ToGrpcStatus(page.status()));
      return;
    }
    page_ = *std::move(page);
    next_ = 0;
    if (page_.empty()) {
      Finish(grpc::Status::OK);
      return;
    }
    WriteNextOrRead();
  }

  void WriteNextOrRead() {
    if (next_ == page_.size()) {
      page_.clear();
      ReadPageLater();
      return;
    }
    StoredPoint& point = page_[next_++];
    after_index_ = point.ref.index;
    response_.Clear();
    PointToProto(point, response_.mutable_coordinates(), response_.mutable_result());
    point.result.reset();  // the message holds it now
    StartWrite(&response_);
  }

  Coordinator* const coordinator_;
  const int64_t sweep_id_;
  ThreadPool* const pool_;
  std::atomic<bool> cancelled_{false};
  // Used by one step at a time: each step starts the next (a page read, a
  // write) only when it is done with them.
  int64_t after_index_ = -1;
  std::vector<StoredPoint> page_;
  size_t next_ = 0;
  v1::ExportSweepResponse response_;
};

template <typename Response>
class ErrorWriter : public grpc::ServerWriteReactor<Response> {
 public:
  explicit ErrorWriter(const absl::Status& status) { this->Finish(wire::ToGrpcStatus(status)); }
  void OnDone() override { delete this; }
};

class SweepServiceImpl final : public v1::SweepService::CallbackService {
 public:
  SweepServiceImpl(Coordinator* coordinator, const ServerOptions& options, ThreadPool* writes,
                   ThreadPool* reads)
      : coordinator_(coordinator),
        options_(options),
        writes_(writes),
        reads_(reads),
        calls_(options) {}

  ServerUnaryReactor* SubmitSweep(CallbackServerContext* context,
                                  const v1::SubmitSweepRequest* request,
                                  v1::SubmitSweepResponse* response) override {
    return calls_.Run(context, Role::kClient, writes_, [=, this]() -> absl::Status {
      absl::StatusOr<SweepInfo> info = coordinator_->Submit(request->spec());
      if (!info.ok()) return info.status();
      if (info->points_to_write > 0) {
        LogInfo("sweep ", info->id, " '", info->name, "' accepted: ", info->points_total,
                " points, to be stored in pieces");
      } else {
        LogInfo("sweep ", info->id, " '", info->name, "' accepted: ", info->points_total,
                " points, ", info->points_cached, " cached");
      }
      response->set_sweep_id(info->id);
      InfoToProto(*info, response->mutable_status());
      return absl::OkStatus();
    });
  }

  ServerUnaryReactor* GetSweep(CallbackServerContext* context, const v1::GetSweepRequest* request,
                               v1::GetSweepResponse* response) override {
    return calls_.Run(context, Role::kClient, reads_, [=, this] {
      return ReadSweep(coordinator_->store(), *request, response);
    });
  }

  ServerUnaryReactor* ListSweeps(CallbackServerContext* context,
                                 const v1::ListSweepsRequest* request,
                                 v1::ListSweepsResponse* response) override {
    return calls_.Run(context, Role::kClient, reads_, [=, this] {
      return ReadSweeps(coordinator_->store(), *request, response);
    });
  }

  ServerUnaryReactor* CancelSweep(CallbackServerContext* context,
                                  const v1::CancelSweepRequest* request,
                                  v1::CancelSweepResponse* response) override {
    return calls_.Run(context, Role::kClient, writes_, [=, this]() -> absl::Status {
      absl::StatusOr<SweepInfo> info = coordinator_->Cancel(request->sweep_id());
      if (!info.ok()) return info.status();
      LogInfo("sweep ", info->id, " cancelled");
      InfoToProto(*info, response->mutable_status());
      return absl::OkStatus();
    });
  }

  ServerUnaryReactor* ExtendSweep(CallbackServerContext* context,
                                  const v1::ExtendSweepRequest* request,
                                  v1::ExtendSweepResponse* response) override {
    return calls_.Run(context, Role::kClient, writes_, [=, this]() -> absl::Status {
      int64_t added = 0;
      absl::StatusOr<SweepInfo> info = coordinator_->Extend(ExtensionFromProto(*request), &added);
      if (!info.ok()) return info.status();
      LogInfo("sweep ", info->id, " extended by ", added, " points");
      response->set_points_added(added);
      InfoToProto(*info, response->mutable_status());
      return absl::OkStatus();
    });
  }

  grpc::ServerWriteReactor<v1::WatchSweepResponse>* WatchSweep(
      CallbackServerContext* context, const v1::WatchSweepRequest* request) override {
    if (absl::Status s = Authorize(context, options_, Role::kClient); !s.ok()) {
      return new ErrorWriter<v1::WatchSweepResponse>(s);
    }
    return new WatchReactor(coordinator_, request->sweep_id());
  }

  ServerUnaryReactor* GetSurface(CallbackServerContext* context,
                                 const v1::GetSurfaceRequest* request,
                                 v1::GetSurfaceResponse* response) override {
    return calls_.Run(context, Role::kClient, reads_, [=, this] {
      return ReadSurface(coordinator_->store(), *request, response);
    });
  }

  ServerUnaryReactor* GetFitTable(CallbackServerContext* context,
                                  const v1::GetFitTableRequest* request,
                                  v1::GetFitTableResponse* response) override {
    return calls_.Run(context, Role::kClient, reads_, [=, this] {
      return ReadFitTable(coordinator_->store(), *request, response);
    });
  }

  ServerUnaryReactor* GetPoint(CallbackServerContext* context, const v1::GetPointRequest* request,
                               v1::GetPointResponse* response) override {
    return calls_.Run(context, Role::kClient, reads_, [=, this] {
      return ReadPoint(coordinator_->store(), *request, response);
    });
  }

  grpc::ServerWriteReactor<v1::ExportSweepResponse>* ExportSweep(
      CallbackServerContext* context, const v1::ExportSweepRequest* request) override {
    if (absl::Status s = Authorize(context, options_, Role::kClient); !s.ok()) {
      return new ErrorWriter<v1::ExportSweepResponse>(s);
    }
    return new ExportReactor(coordinator_, request->sweep_id(), reads_);
  }

  ServerUnaryReactor* GetStats(CallbackServerContext* context, const v1::GetStatsRequest*,
                               v1::GetStatsResponse* response) override {
    return calls_.Run(context, Role::kClient, reads_, [=, this]() -> absl::Status {
      absl::StatusOr<CoordinatorStats> stats = coordinator_->Stats();
      if (!stats.ok()) return stats.status();
      StatsToProto(*stats, response);
      return absl::OkStatus();
    });
  }

 private:
  Coordinator* const coordinator_;
  const ServerOptions& options_;
  ThreadPool* const writes_;
  ThreadPool* const reads_;  // queries, and ExportSweep's pages
  Calls calls_;
};

// A call's request and reply on a protobuf arena of their own. A
// completion's request is a few hundred nested messages (each result's
// joints and box counts), which the arena makes from a few blocks as the
// request is parsed and frees at once when the call ends, instead of one
// allocation and one free each.
template <typename Request, typename Reply>
class ArenaMessages final : public grpc::MessageAllocator<Request, Reply> {
 public:
  grpc::MessageHolder<Request, Reply>* AllocateMessages() override { return new Holder; }

 private:
  class Holder final : public grpc::MessageHolder<Request, Reply> {
   public:
    Holder() : arena_(Options()) {
      this->set_request(google::protobuf::Arena::CreateMessage<Request>(&arena_));
      this->set_response(google::protobuf::Arena::CreateMessage<Reply>(&arena_));
    }
    void Release() override { delete this; }

   private:
    static google::protobuf::ArenaOptions Options() {
      google::protobuf::ArenaOptions options;
      options.start_block_size = 16 << 10;  // about a completion of 8 results
      return options;
    }
    google::protobuf::Arena arena_;
  };
};

class WorkerServiceImpl final : public v1::WorkerService::CallbackService {
 public:
  WorkerServiceImpl(Coordinator* coordinator, const ServerOptions& options, ThreadPool* pool)
      : coordinator_(coordinator), pool_(pool), calls_(options) {
    SetMessageAllocatorFor_CompleteJob(&completion_);
    SetMessageAllocatorFor_CompleteJobs(&completions_);
  }

  ServerUnaryReactor* LeaseJobs(CallbackServerContext* context, const v1::LeaseJobsRequest* request,
                                v1::LeaseJobsResponse* response) override {
    return calls_.Run(context, Role::kWorker, pool_, [=, this]() -> absl::Status {
      absl::StatusOr<Leases> leased = coordinator_->Lease(LeaseRequestFromProto(*request));
      if (!leased.ok()) return leased.status();
      return LeasesToProto(*leased, response);
    });
  }

  ServerUnaryReactor* Heartbeat(CallbackServerContext* context, const v1::HeartbeatRequest* request,
                                v1::HeartbeatResponse* response) override {
    return calls_.Run(context, Role::kWorker, pool_, [=, this]() -> absl::Status {
      absl::StatusOr<std::vector<JobLease>> revoked =
          coordinator_->Heartbeat(HeartbeatFromProto(*request));
      if (!revoked.ok()) return revoked.status();
      for (const JobLease& lease : *revoked) {
        v1::JobLease* out = response->add_revoked();
        out->set_job_id(lease.job_id);
        out->set_lease_token(lease.lease_token);
      }
      return absl::OkStatus();
    });
  }

  ServerUnaryReactor* CompleteJob(CallbackServerContext* context,
                                  const v1::CompleteJobRequest* request,
                                  v1::CompleteJobResponse*) override {
    return calls_.Run(context, Role::kWorker, pool_, [=, this]() -> absl::Status {
      absl::StatusOr<Completion> completion = CompletionFromProto(*request);
      if (!completion.ok()) {
        coordinator_->CompletionRefused(request->worker_id(), request->results_size());
      }
      absl::Status status =
          completion.ok() ? coordinator_->Complete(*std::move(completion)) : completion.status();
      if (!status.ok()) {
        LogWarning("job ", request->job_id(), " from ", request->worker_id(),
                   ": result refused: ", status.message());
      }
      return status;
    });
  }

  ServerUnaryReactor* CompleteJobs(CallbackServerContext* context,
                                   const v1::CompleteJobsRequest* request,
                                   v1::CompleteJobsResponse* response) override {
    return calls_.Run(context, Role::kWorker, pool_, [=, this]() -> absl::Status {
      if (request->jobs_size() == 0) {
        return absl::InvalidArgumentError("CompleteJobs: no jobs");
      }
      if (request->jobs_size() > kMaxJobsPerCall) {
        return absl::InvalidArgumentError(absl::StrCat("CompleteJobs: ", request->jobs_size(),
                                                       " jobs; at most ", kMaxJobsPerCall));
      }
      // Each job as its CompleteJob: one it cannot decode is refused alone.
      std::vector<absl::Status> statuses(request->jobs_size());
      std::vector<Completion> completions;
      std::vector<int> at;
      for (int i = 0; i < request->jobs_size(); ++i) {
        const v1::CompleteJobRequest& job = request->jobs(i);
        absl::StatusOr<Completion> completion = CompletionFromProto(job);
        if (!completion.ok()) {
          coordinator_->CompletionRefused(job.worker_id(), job.results_size());
          statuses[i] = completion.status();
          continue;
        }
        completions.push_back(*std::move(completion));
        at.push_back(i);
      }
      std::vector<absl::Status> done = coordinator_->CompleteAll(std::move(completions));
      for (size_t k = 0; k < at.size(); ++k) statuses[at[k]] = std::move(done[k]);
      for (int i = 0; i < request->jobs_size(); ++i) {
        const v1::CompleteJobRequest& job = request->jobs(i);
        if (!statuses[i].ok()) {
          LogWarning("job ", job.job_id(), " from ", job.worker_id(),
                     ": result refused: ", statuses[i].message());
        }
        v1::JobOutcome* outcome = response->add_outcomes();
        outcome->set_job_id(job.job_id());
        outcome->set_code(static_cast<int>(statuses[i].code()));
        outcome->set_message(std::string(statuses[i].message()));
      }
      return absl::OkStatus();
    });
  }

  ServerUnaryReactor* FailJob(CallbackServerContext* context, const v1::FailJobRequest* request,
                              v1::FailJobResponse*) override {
    return calls_.Run(context, Role::kWorker, pool_, [=, this]() -> absl::Status {
      if (!request->release()) {
        LogWarning("job ", request->job_id(), " failed on ", request->worker_id(), ": ",
                   request->error());
      }
      return coordinator_->Fail(JobFailureFromProto(*request));
    });
  }

 private:
  Coordinator* const coordinator_;
  ThreadPool* const pool_;  // every worker call writes
  Calls calls_;
  // The most jobs a CompleteJobs call may carry.
  static constexpr int kMaxJobsPerCall = 256;
  ArenaMessages<v1::CompleteJobRequest, v1::CompleteJobResponse> completion_;
  ArenaMessages<v1::CompleteJobsRequest, v1::CompleteJobsResponse> completions_;
};

class GrpcRunningServer : public RunningServer {
 public:
  GrpcRunningServer(Coordinator* coordinator, const ServerOptions& options)
      : options_(options),
        writes_(options_.handler_threads),
        reads_(options_.read_threads),
        sweeps_(coordinator, options_, &writes_, &reads_),
        workers_(coordinator, options_, &writes_) {}

  absl::Status Start() {
    grpc::EnableDefaultHealthCheckService(true);
    grpc::reflection::InitProtoReflectionServerBuilderPlugin();
    grpc::ServerBuilder builder;
    std::shared_ptr<grpc::ServerCredentials> credentials;
    if (!options_.tls_cert_pem.empty()) {
      grpc::SslServerCredentialsOptions ssl;
      ssl.pem_key_cert_pairs.push_back({options_.tls_key_pem, options_.tls_cert_pem});
      credentials = grpc::SslServerCredentials(ssl);
    } else {
      credentials = grpc::InsecureServerCredentials();
    }
    builder.AddListeningPort(options_.listen, credentials, &port_);
    builder.SetMaxReceiveMessageSize(options_.max_message_bytes);
    builder.SetMaxSendMessageSize(options_.max_message_bytes);
    // Workers ping idle connections to find cut links (common/channel.h);
    // pings that frequent are expected, not abuse.
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
    builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS,
                               static_cast<int>(kMinPingIntervalS * 1000));
    builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 0);
    builder.RegisterService(&sweeps_);
    builder.RegisterService(&workers_);
    server_ = builder.BuildAndStart();
    if (!server_ || port_ == 0) {
      return absl::UnavailableError(absl::StrCat("cannot listen on ", options_.listen));
    }
    return absl::OkStatus();
  }

  // Shutdown waits for the calls in flight, which the pool finishes; the pool
  // is destroyed, and its threads joined, after the server.
  ~GrpcRunningServer() override {
    Shutdown(1.0);
    server_.reset();
  }

  int port() const override { return port_; }

  void Shutdown(double grace_s) override {
    std::lock_guard<std::mutex> lock(mutex_);
    if (shut_down_ || !server_) return;
    shut_down_ = true;
    server_->Shutdown(std::chrono::system_clock::now() +
                      std::chrono::milliseconds(static_cast<int64_t>(grace_s * 1000)));
  }

  void Wait() override { server_->Wait(); }

 private:
  const ServerOptions options_;
  ThreadPool writes_;  // runs the bodies of the calls that write
  ThreadPool reads_;   // and of the queries
  SweepServiceImpl sweeps_;
  WorkerServiceImpl workers_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::mutex mutex_;
  bool shut_down_ = false;
};

}  // namespace

absl::StatusOr<std::unique_ptr<RunningServer>> StartServer(Coordinator* coordinator,
                                                           const ServerOptions& options) {
  if (options.client_token.empty() || options.worker_token.empty()) {
    return absl::InvalidArgumentError("both a client token and a worker token are required");
  }
  if (options.client_token == options.worker_token) {
    return absl::InvalidArgumentError("the client and worker tokens must differ");
  }
  if (options.handler_threads < 1 || options.read_threads < 1) {
    return absl::InvalidArgumentError("handler_threads and read_threads must be at least 1");
  }
  if (options.tls_cert_pem.empty() != options.tls_key_pem.empty()) {
    return absl::InvalidArgumentError("TLS needs both a certificate and its key");
  }
  auto server = std::make_unique<GrpcRunningServer>(coordinator, options);
  if (absl::Status s = server->Start(); !s.ok()) return s;
  return server;
}

}  // namespace clpsweep::server
