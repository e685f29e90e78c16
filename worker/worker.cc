#include "worker/worker.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/types/span.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "common/log.h"
#include "engine/batch.h"
#include "engine/sweep.h"
#include "engine/version.h"
#include "proto/convert.h"
#include "worker/connection.h"

// The worker is a pipeline, so that its threads never wait for the
// coordinator:
// - the lease loop (Run()'s thread) keeps a queue of leased points and leases
//   the next round while fewer points wait than there are threads, so a
//   thread that finishes a point always finds another;
// - an OpenMP team of `threads` compute threads takes points one at a time
//   from the queue, in lease order, each thread running its point with the
//   engine's batch on one thread (a point's result depends on nothing else,
//   so its bits are the same in any batch, on any thread);
// - an upload thread sends each job's results as soon as its last point is
//   done, while the compute threads go on with the next jobs;
// - the heartbeat thread renews the leases in hand.
// So no thread waits at the end of a round of leases for the slowest point
// of the round, and then for the uploads and the next lease.
// On Stop() the worker leases nothing more, runs and uploads the jobs in
// hand within the grace period, and hands back, unrun, those it could not
// finish.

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

// Upload errors that retrying cannot mend either: the coordinator's store
// cannot take these results (it fails the job itself when it can), or the
// job is gone. The result is dropped; the lease runs out if still held.
bool UploadCannotLand(absl::StatusCode code) {
  return Permanent(code) || code == absl::StatusCode::kDataLoss ||
         code == absl::StatusCode::kInternal || code == absl::StatusCode::kNotFound;
}

std::string DefaultWorkerId() {
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  return absl::StrCat(host, ":", getpid());
}

// A job this worker holds, from its lease until it is uploaded or handed
// back (server::LeasedJob is the store's record of a lease).
struct HeldJob {
  v1::Job job;
  std::vector<engine::PointSpec> specs;      // its points, in the job's order
  std::vector<engine::PointResult> results;  // point i's result in slot i
  size_t left = 0;                           // points not run yet; under Pool::mutex
  std::atomic<bool> revoked{false};          // the lease is not current: skip, drop
  Clock::time_point renewed;                 // leased or last heartbeat; under Pool::mutex
};

// What the compute threads share with the rest of the worker. It is shared,
// not owned: a thread still inside a point when the grace period ends is
// left to finish it, and may outlive the worker.
struct Pool {
  std::mutex mutex;
  std::condition_variable work;     // to the compute threads: a point to run, or exit
  std::condition_variable changed;  // from them: a point taken or a job finished
  // Points not started, in lease order, and jobs whose every point has run,
  // waiting for their upload.
  std::deque<std::pair<std::shared_ptr<HeldJob>, size_t>> queue;
  std::deque<std::shared_ptr<HeldJob>> finished;
  int running = 0;    // points being run
  bool exit = false;  // take no more points
};

void ComputeLoop(const std::shared_ptr<Pool>& pool) {
  std::unique_lock<std::mutex> lock(pool->mutex);
  while (true) {
    pool->work.wait(lock, [&] { return pool->exit || !pool->queue.empty(); });
    if (pool->exit) return;
    auto [job, i] = std::move(pool->queue.front());
    pool->queue.pop_front();
    ++pool->running;
    pool->changed.notify_all();  // the lease loop keeps the queue filled
    lock.unlock();
    if (!job->revoked.load()) {
      engine::RunBatch(absl::MakeConstSpan(&job->specs[i], 1), absl::MakeSpan(&job->results[i], 1),
                       1);
    }
    lock.lock();
    --pool->running;
    // Past the grace period the job went back unfinished: nothing to upload.
    if (--job->left == 0 && !pool->exit) pool->finished.push_back(std::move(job));
    pool->changed.notify_all();
  }
}

}  // namespace

class Worker::Impl {
 public:
  Impl(const WorkerOptions& options, std::unique_ptr<CoordinatorConnection> connection,
       WorkerStats* stats)
      : options_(options),
        stats_(stats),
        coordinator_(std::move(connection)),
        pool_(std::make_shared<Pool>()) {
    if (options_.worker_id.empty()) options_.worker_id = DefaultWorkerId();
    threads_ = options_.threads > 0
                   ? options_.threads
                   : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  }

  absl::Status Run() {
    LogInfo("worker ", options_.worker_id, " with ", threads_, " threads, coordinator ",
            options_.coordinator, ", engine ", engine::EngineVersion());
    // The team runs under a thread of its own, so that a stop past the grace
    // period can leave it behind.
    std::thread compute([pool = pool_, threads = threads_] {
#pragma omp parallel num_threads(threads)
      ComputeLoop(pool);
    });
    std::thread uploader([this] { UploadLoop(); });
    std::thread heartbeat([this] { HeartbeatLoop(); });
    absl::Status result = LeaseLoop();
    Reachable(false);
    FinishJobsInHand();
    bool detach = false;
    {
      std::lock_guard<std::mutex> lock(pool_->mutex);
      pool_->exit = true;
      uploads_exit_ = true;
      heartbeat_exit_ = true;
      detach = pool_->running > 0;
    }
    pool_->work.notify_all();
    pool_->changed.notify_all();
    heartbeat_cv_.notify_all();
    uploader.join();
    heartbeat.join();
    // A point still running past the grace period: the process is about to
    // exit, and the thread owns what it touches.
    detach ? compute.detach() : compute.join();
    return result;
  }

  void Stop() {
    {
      std::lock_guard<std::mutex> lock(pool_->mutex);
      if (!stopping_) {
        stopping_ = true;
        deadline_ = Clock::now() + Millis(options_.grace_s);
      }
    }
    pool_->changed.notify_all();
  }

 private:
  // Waits up to `seconds`; true when a stop was asked for.
  bool WaitOrStop(double seconds) {
    std::unique_lock<std::mutex> lock(pool_->mutex);
    return pool_->changed.wait_for(lock, Millis(seconds), [this] { return stopping_; });
  }

  // Waits out a retry backoff of `seconds`, unless the channel connects
  // first. The channel backs off its own connection attempts while the
  // coordinator is away; waiting out both in turn kept a worker away up to
  // twice the longest backoff after the coordinator came back. A channel that
  // is connected already (the coordinator itself answered UNAVAILABLE) gets
  // the whole backoff. When `stoppable`, a stop ends the wait too.
  void WaitToRetry(double seconds, bool stoppable) {
    if (coordinator_->Connected()) {
      if (stoppable) {
        WaitOrStop(seconds);
      } else {
        std::this_thread::sleep_for(Millis(seconds));
      }
      return;
    }
    const auto until = Clock::now() + Millis(seconds);
    for (auto now = Clock::now(); now < until && !(stoppable && Stopping()); now = Clock::now()) {
      const auto slice = std::min<Clock::duration>(until - now, std::chrono::milliseconds(100));
      if (coordinator_->WaitForConnected(std::chrono::system_clock::now() + slice)) return;
    }
  }

  bool Stopping() {
    std::lock_guard<std::mutex> lock(pool_->mutex);
    return stopping_;
  }

  bool PastDeadline() {
    std::lock_guard<std::mutex> lock(pool_->mutex);
    return PastDeadlineLocked();
  }
  bool PastDeadlineLocked() const { return stopping_ && Clock::now() >= deadline_; }

  void Reachable(bool reachable) {
    if (reachable_ == reachable) return;
    reachable_ = reachable;
    if (options_.on_reachability) options_.on_reachability(reachable);
  }

  absl::Status LeaseLoop() {
    double backoff = 0.1;
    bool away = false;
    while (true) {
      {
        // Lease while fewer points wait than there are threads: the next
        // round comes back before a thread finds the queue empty.
        std::unique_lock<std::mutex> lock(pool_->mutex);
        pool_->changed.wait(lock, [this] {
          return stopping_ || pool_->queue.size() < static_cast<size_t>(threads_);
        });
        if (stopping_) return absl::OkStatus();
      }
      v1::LeaseJobsRequest request;
      request.set_worker_id(options_.worker_id);
      request.set_engine_version(std::string(engine::EngineVersion()));
      request.set_max_jobs(threads_ * options_.jobs_per_thread);
      v1::LeaseJobsResponse response;
      const absl::Status status = coordinator_->LeaseJobs(request, &response);
      if (!status.ok()) {
        if (Permanent(status.code())) {
          LogError("the coordinator refuses this worker: ", status.message());
          return status;
        }
        if (!away) LogWarning("coordinator unavailable (", status.message(), "); retrying");
        away = true;
        Reachable(false);
        WaitToRetry(backoff, /*stoppable=*/true);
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
      AddJobs(response);
    }
  }

  // Queues the points of the leased jobs; a job whose points this worker
  // cannot build as the coordinator meant them is failed at once.
  void AddJobs(const v1::LeaseJobsResponse& response) {
    std::vector<std::shared_ptr<HeldJob>> ready;
    for (const v1::Job& job : response.jobs()) {
      auto leased = std::make_shared<HeldJob>();
      leased->job = job;
      absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(job.spec());
      absl::Status problem = sweep.status();
      for (const v1::PointJob& point : job.points()) {
        if (!problem.ok()) break;  // the spec itself
        absl::StatusOr<engine::PointSpec> spec = wire::PointSpecAt(*sweep, point.coordinates());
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
        leased->specs.push_back(*std::move(spec));
      }
      if (!problem.ok()) {
        Fail(job, std::string(problem.message()), /*release=*/false);
        continue;
      }
      leased->results.resize(leased->specs.size());
      leased->left = leased->specs.size();
      ready.push_back(std::move(leased));
    }
    if (ready.empty()) return;
    {
      std::lock_guard<std::mutex> lock(pool_->mutex);
      const Clock::time_point now = Clock::now();
      for (std::shared_ptr<HeldJob>& job : ready) {
        job->renewed = now;
        in_hand_[job->job.job_id()] = job;
        if (job->left == 0) pool_->finished.push_back(job);
        for (size_t i = 0; i < job->specs.size(); ++i) pool_->queue.emplace_back(job, i);
      }
    }
    pool_->work.notify_all();
    pool_->changed.notify_all();
    heartbeat_cv_.notify_all();  // the lease's TTL may have changed the period
  }

  // After the lease loop: waits until every job in hand is uploaded, or the
  // grace period is over; then hands back, unrun, the jobs not finished.
  void FinishJobsInHand() {
    std::vector<v1::Job> unfinished;
    {
      std::unique_lock<std::mutex> lock(pool_->mutex);
      while (!in_hand_.empty() && !PastDeadlineLocked()) {
        pool_->changed.wait_for(lock, std::chrono::milliseconds(100));
      }
      if (in_hand_.empty()) return;
      pool_->exit = true;  // no more points: what is left goes back
      for (auto it = in_hand_.begin(); it != in_hand_.end();) {
        if (it->second->left > 0) {
          unfinished.push_back(it->second->job);
          it = in_hand_.erase(it);
        } else {
          ++it;  // run and waiting for its upload, which gives up past the deadline
        }
      }
      pool_->queue.clear();
    }
    pool_->work.notify_all();
    if (unfinished.empty()) return;
    LogWarning("grace period over: handing back ", unfinished.size(), " jobs unrun");
    for (const v1::Job& job : unfinished) Fail(job, "worker shutting down", /*release=*/true);
  }

  void UploadLoop() {
    while (true) {
      std::shared_ptr<HeldJob> job;
      {
        std::unique_lock<std::mutex> lock(pool_->mutex);
        pool_->changed.wait(lock, [this] { return uploads_exit_ || !pool_->finished.empty(); });
        if (pool_->finished.empty()) return;
        job = std::move(pool_->finished.front());
        pool_->finished.pop_front();
      }
      Upload(*job);
      {
        std::lock_guard<std::mutex> lock(pool_->mutex);
        // Not a later lease of the same job, should the coordinator have
        // handed it out again.
        auto it = in_hand_.find(job->job.job_id());
        if (it != in_hand_.end() && it->second == job) in_hand_.erase(it);
      }
      pool_->changed.notify_all();
    }
  }

  void Upload(const HeldJob& job) {
    if (job.revoked.load()) {
      ++stats_->jobs_refused;
      LogWarning("job ", job.job.job_id(), ": lease revoked, result dropped");
      return;
    }
    v1::CompleteJobRequest request;
    request.set_worker_id(options_.worker_id);
    request.set_job_id(job.job.job_id());
    request.set_lease_token(job.job.lease_token());
    request.set_engine_version(std::string(engine::EngineVersion()));
    for (size_t i = 0; i < job.specs.size(); ++i) {
      v1::PointResult* out = request.add_results();
      wire::PointResultToProto(job.results[i], out);
      out->set_key(job.job.points(static_cast<int>(i)).key());
      out->set_engine_version(std::string(engine::EngineVersion()));
    }
    double backoff = 0.1;
    while (true) {
      const absl::Status status = coordinator_->CompleteJob(request);
      if (status.ok()) {
        ++stats_->jobs_done;
        stats_->points_done += job.specs.size();
        return;
      }
      if (UploadCannotLand(status.code())) {
        ++stats_->jobs_refused;
        LogWarning("job ", job.job.job_id(), ": result refused: ", status.message());
        return;
      }
      if (PastDeadline()) {
        LogWarning("job ", job.job.job_id(), ": could not upload before the grace period ended");
        return;
      }
      WaitToRetry(backoff, /*stoppable=*/false);  // uploads go on while stopping
      backoff = std::min(2 * backoff, options_.max_backoff_s);
    }
  }

  void Fail(const v1::Job& job, const std::string& error, bool release) {
    v1::FailJobRequest request;
    request.set_worker_id(options_.worker_id);
    request.set_job_id(job.job_id());
    request.set_lease_token(job.lease_token());
    request.set_error(error);
    request.set_release(release);
    const absl::Status status = coordinator_->FailJob(request);
    if (release) ++stats_->jobs_released;
    if (!status.ok()) {
      LogWarning("job ", job.job_id(), ": could not hand back: ", status.message(),
                 " (its lease will expire)");
    }
  }

  // Renews every lease in hand once the oldest renewal is a quarter of the
  // lease's TTL old.
  void HeartbeatLoop() {
    std::unique_lock<std::mutex> lock(pool_->mutex);
    while (!heartbeat_exit_) {
      const auto period = Millis(std::max(0.05, lease_ttl_s_.load() / 4));
      std::optional<Clock::time_point> oldest;
      for (const auto& [id, job] : in_hand_) {
        if (!oldest || job->renewed < *oldest) oldest = job->renewed;
      }
      if (!oldest || Clock::now() < *oldest + period) {
        // Woken early by new leases (which may bring another TTL) or exit.
        if (oldest) {
          heartbeat_cv_.wait_until(lock, *oldest + period);
        } else {
          heartbeat_cv_.wait(lock);
        }
        continue;
      }
      v1::HeartbeatRequest request;
      request.set_worker_id(options_.worker_id);
      const Clock::time_point now = Clock::now();
      for (const auto& [id, job] : in_hand_) {
        v1::JobLease* lease = request.add_leases();
        lease->set_job_id(id);
        lease->set_lease_token(job->job.lease_token());
        job->renewed = now;
      }
      lock.unlock();
      v1::HeartbeatResponse response;
      const absl::Status status = coordinator_->Heartbeat(request, &response);
      lock.lock();
      if (!status.ok()) continue;  // the lease loop reports outages
      for (const v1::JobLease& lease : response.revoked()) {
        auto it = in_hand_.find(lease.job_id());
        if (it != in_hand_.end()) it->second->revoked.store(true);
      }
    }
  }

  WorkerOptions options_;
  WorkerStats* stats_;
  int threads_ = 1;
  std::unique_ptr<CoordinatorConnection> coordinator_;
  std::atomic<double> lease_ttl_s_{30.0};
  std::optional<bool> reachable_;  // as last reported; only Run()'s thread

  // pool_->mutex also guards the members below it.
  std::shared_ptr<Pool> pool_;
  std::condition_variable heartbeat_cv_;
  bool stopping_ = false;
  bool uploads_exit_ = false;
  bool heartbeat_exit_ = false;
  Clock::time_point deadline_{};
  std::map<int64_t, std::shared_ptr<HeldJob>> in_hand_;  // by job id: leased, not yet uploaded
};

Worker::Worker(WorkerOptions options) : Worker(options, ConnectGrpc(options)) {}

Worker::Worker(WorkerOptions options, std::unique_ptr<CoordinatorConnection> connection)
    : options_(std::move(options)),
      impl_(std::make_unique<Impl>(options_, std::move(connection), &stats_)) {}

Worker::~Worker() = default;

absl::Status Worker::Run() { return impl_->Run(); }

void Worker::Stop() { impl_->Stop(); }

}  // namespace clpsweep::worker
