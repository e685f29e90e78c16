#include "worker/worker.h"

#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <optional>
#include <set>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "clpsweep/v1/clpsweep.grpc.pb.h"
#include "common/channel.h"
#include "common/log.h"
#include "engine/batch.h"
#include "engine/sweep.h"
#include "engine/version.h"
#include "proto/convert.h"

namespace clpsweep::worker {
namespace {

using Clock = std::chrono::steady_clock;

std::chrono::milliseconds Millis(double seconds) {
  return std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000));
}

// Errors that retrying cannot mend.
bool Permanent(absl::StatusCode code) {
  return code == absl::StatusCode::kFailedPrecondition ||
         code == absl::StatusCode::kPermissionDenied ||
         code == absl::StatusCode::kUnauthenticated || code == absl::StatusCode::kInvalidArgument ||
         code == absl::StatusCode::kUnimplemented;
}

std::string DefaultWorkerId() {
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  return absl::StrCat(host, ":", getpid());
}

// One leased job ready to run: its points' specs, in the job's order.
struct PreparedJob {
  v1::Job job;
  std::vector<engine::PointSpec> specs;
  size_t first = 0;  // offset of its points in the batch
};

}  // namespace

class Worker::Impl {
 public:
  Impl(const WorkerOptions& options, WorkerStats* stats) : options_(options), stats_(stats) {
    ChannelOptions channel;
    channel.tls_ca_pem = options_.tls_ca_pem;
    channel.tls_server_name = options_.tls_server_name;
    // Reconnect quickly after the coordinator comes back.
    channel.max_reconnect_backoff_s = options_.max_backoff_s;
    stub_ = v1::WorkerService::NewStub(MakeChannel(options_.coordinator, channel));
    if (options_.worker_id.empty()) options_.worker_id = DefaultWorkerId();
    threads_ = options_.threads > 0
                   ? options_.threads
                   : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  }

  absl::Status Run() {
    LogInfo("worker ", options_.worker_id, " with ", threads_, " threads, coordinator ",
            options_.coordinator, ", engine ", engine::EngineVersion());
    std::thread heartbeat([this] { HeartbeatLoop(); });
    absl::Status result = LeaseLoop();
    Reachable(false);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopping_ = true;
      heartbeat_exit_ = true;
    }
    cv_.notify_all();
    heartbeat.join();
    return result;
  }

  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!stopping_) {
        stopping_ = true;
        deadline_ = Clock::now() + Millis(options_.grace_s);
      }
    }
    cv_.notify_all();
  }

 private:
  std::unique_ptr<grpc::ClientContext> Context() {
    auto context = std::make_unique<grpc::ClientContext>();
    context->AddMetadata("authorization", absl::StrCat("Bearer ", options_.token));
    context->set_deadline(std::chrono::system_clock::now() + Millis(options_.rpc_timeout_s));
    return context;
  }

  // Waits up to `seconds`; true when a stop was asked for.
  bool WaitOrStop(double seconds) {
    std::unique_lock<std::mutex> lock(mutex_);
    return cv_.wait_for(lock, Millis(seconds), [this] { return stopping_; });
  }

  bool stopping() {
    std::lock_guard<std::mutex> lock(mutex_);
    return stopping_;
  }

  bool PastDeadline() {
    std::lock_guard<std::mutex> lock(mutex_);
    return stopping_ && Clock::now() >= deadline_;
  }

  void Reachable(bool reachable) {
    if (reachable_ == reachable) return;
    reachable_ = reachable;
    if (options_.on_reachability) options_.on_reachability(reachable);
  }

  absl::Status LeaseLoop() {
    double backoff = 0.1;
    bool away = false;
    while (!stopping()) {
      v1::LeaseJobsRequest request;
      request.set_worker_id(options_.worker_id);
      request.set_engine_version(std::string(engine::EngineVersion()));
      request.set_max_jobs(threads_ * options_.jobs_per_thread);
      v1::LeaseJobsResponse response;
      const absl::Status status =
          wire::FromGrpcStatus(stub_->LeaseJobs(Context().get(), request, &response));
      if (!status.ok()) {
        if (Permanent(status.code())) {
          LogError("the coordinator refuses this worker: ", status.message());
          return status;
        }
        if (!away) LogWarning("coordinator unavailable (", status.message(), "); retrying");
        away = true;
        Reachable(false);
        WaitOrStop(backoff);
        backoff = std::min(2 * backoff, options_.max_backoff_s);
        continue;
      }
      if (away) LogInfo("coordinator reachable again");
      away = false;
      Reachable(true);
      backoff = 0.1;
      lease_ttl_s_.store(response.lease_ttl_s() > 0 ? response.lease_ttl_s() : 30.0);
      if (response.jobs_size() == 0) {
        WaitOrStop(options_.idle_poll_s);
        continue;
      }
      RunJobs(response);
    }
    return absl::OkStatus();
  }

  void RunJobs(const v1::LeaseJobsResponse& response) {
    std::vector<PreparedJob> jobs;
    auto specs = std::make_shared<std::vector<engine::PointSpec>>();
    for (const v1::Job& job : response.jobs()) {
      PreparedJob prepared;
      prepared.job = job;
      prepared.first = specs->size();
      absl::Status problem;
      for (const v1::PointJob& point : job.points()) {
        absl::StatusOr<engine::PointSpec> spec =
            wire::PointSpecFromProto(job.spec(), point.coordinates());
        if (!spec.ok()) {
          problem = spec.status();
          break;
        }
        // The key binds the result to the inputs the coordinator meant.
        if (engine::PointKey(*spec) != point.key()) {
          problem = absl::FailedPreconditionError(
              absl::StrCat("point ", point.coordinates().index(),
                           ": key mismatch between coordinator and worker"));
          break;
        }
        prepared.specs.push_back(*std::move(spec));
      }
      if (!problem.ok()) {
        Fail(job, std::string(problem.message()), /*release=*/false);
        continue;
      }
      specs->insert(specs->end(), prepared.specs.begin(), prepared.specs.end());
      jobs.push_back(std::move(prepared));
    }
    if (jobs.empty()) return;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      active_.clear();
      revoked_.clear();
      for (const PreparedJob& job : jobs)
        active_.push_back({job.job.job_id(), job.job.lease_token()});
    }
    cv_.notify_all();  // heartbeat the new leases right away

    // The batch runs on its own thread so that a stop past the grace
    // period can hand the jobs back without waiting for it. Its state is
    // shared, not ours, since a detached batch may outlive this object.
    struct BatchState {
      std::mutex mutex;
      std::condition_variable cv;
      bool done = false;
      std::vector<engine::PointResult> results;
    };
    auto state = std::make_shared<BatchState>();
    state->results.resize(specs->size());
    const int threads = threads_;
    std::thread batch([specs, state, threads] {
      engine::RunBatch(*specs, absl::MakeSpan(state->results), threads);
      std::lock_guard<std::mutex> lock(state->mutex);
      state->done = true;
      state->cv.notify_all();
    });
    bool finished = false;
    while (!finished && !PastDeadline()) {
      std::unique_lock<std::mutex> lock(state->mutex);
      finished =
          state->cv.wait_for(lock, std::chrono::milliseconds(100), [&] { return state->done; });
    }
    if (!finished) {
      batch.detach();  // the process is about to exit; the thread owns its data
      LogWarning("grace period over: handing back ", jobs.size(), " jobs unrun");
      for (const PreparedJob& job : jobs) Fail(job.job, "worker shutting down", /*release=*/true);
      ClearActive();
      return;
    }
    batch.join();
    for (const PreparedJob& job : jobs) Upload(job, state->results);
    ClearActive();
  }

  void ClearActive() {
    std::lock_guard<std::mutex> lock(mutex_);
    active_.clear();
  }

  void Upload(const PreparedJob& job, const std::vector<engine::PointResult>& results) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (revoked_.count(job.job.job_id())) {
        ++stats_->jobs_refused;
        LogWarning("job ", job.job.job_id(), ": lease revoked, result dropped");
        return;
      }
    }
    v1::CompleteJobRequest request;
    request.set_worker_id(options_.worker_id);
    request.set_job_id(job.job.job_id());
    request.set_lease_token(job.job.lease_token());
    request.set_engine_version(std::string(engine::EngineVersion()));
    for (size_t i = 0; i < job.specs.size(); ++i) {
      v1::PointResult* out = request.add_results();
      wire::PointResultToProto(results[job.first + i], out);
      out->set_key(job.job.points(static_cast<int>(i)).key());
      out->set_engine_version(std::string(engine::EngineVersion()));
    }
    double backoff = 0.1;
    while (true) {
      v1::CompleteJobResponse response;
      const absl::Status status =
          wire::FromGrpcStatus(stub_->CompleteJob(Context().get(), request, &response));
      if (status.ok()) {
        ++stats_->jobs_done;
        stats_->points_done += job.specs.size();
        return;
      }
      if (Permanent(status.code())) {
        ++stats_->jobs_refused;
        LogWarning("job ", job.job.job_id(), ": result refused: ", status.message());
        return;
      }
      if (PastDeadline()) {
        LogWarning("job ", job.job.job_id(), ": could not upload before the grace period ended");
        return;
      }
      WaitFor(backoff);
      backoff = std::min(2 * backoff, options_.max_backoff_s);
    }
  }

  // Sleeps without returning early on a stop (uploads go on while stopping).
  void WaitFor(double seconds) { std::this_thread::sleep_for(Millis(seconds)); }

  void Fail(const v1::Job& job, const std::string& error, bool release) {
    v1::FailJobRequest request;
    request.set_worker_id(options_.worker_id);
    request.set_job_id(job.job_id());
    request.set_lease_token(job.lease_token());
    request.set_error(error);
    request.set_release(release);
    v1::FailJobResponse response;
    const absl::Status status =
        wire::FromGrpcStatus(stub_->FailJob(Context().get(), request, &response));
    if (release) ++stats_->jobs_released;
    if (!status.ok()) {
      LogWarning("job ", job.job_id(), ": could not hand back: ", status.message(),
                 " (its lease will expire)");
    }
  }

  void HeartbeatLoop() {
    std::unique_lock<std::mutex> lock(mutex_);
    while (!heartbeat_exit_) {
      const double period = std::max(0.05, lease_ttl_s_.load() / 4);
      cv_.wait_for(lock, Millis(period));
      if (heartbeat_exit_ || active_.empty()) continue;
      v1::HeartbeatRequest request;
      request.set_worker_id(options_.worker_id);
      for (const auto& [job_id, token] : active_) {
        v1::JobLease* lease = request.add_leases();
        lease->set_job_id(job_id);
        lease->set_lease_token(token);
      }
      lock.unlock();
      v1::HeartbeatResponse response;
      const absl::Status status =
          wire::FromGrpcStatus(stub_->Heartbeat(Context().get(), request, &response));
      lock.lock();
      if (!status.ok()) continue;  // the lease loop reports outages
      for (const v1::JobLease& lease : response.revoked()) revoked_.insert(lease.job_id());
    }
  }

  WorkerOptions options_;
  WorkerStats* stats_;
  int threads_ = 1;
  std::unique_ptr<v1::WorkerService::Stub> stub_;
  std::atomic<double> lease_ttl_s_{30.0};
  std::optional<bool> reachable_;  // as last reported; only Run()'s thread

  std::mutex mutex_;
  std::condition_variable cv_;
  bool stopping_ = false;
  bool heartbeat_exit_ = false;
  Clock::time_point deadline_{};
  std::vector<std::pair<int64_t, int64_t>> active_;  // (job id, lease token)
  std::set<int64_t> revoked_;
};

Worker::Worker(WorkerOptions options)
    : options_(std::move(options)), impl_(std::make_unique<Impl>(options_, &stats_)) {}

Worker::~Worker() = default;

absl::Status Worker::Run() { return impl_->Run(); }

void Worker::Stop() { impl_->Stop(); }

}  // namespace clpsweep::worker
