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
#include <new>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/types/span.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "common/log.h"
#include "engine/lockstep.h"
#include "engine/point.h"
#include "engine/sweep.h"
#include "engine/version.h"
#include "proto/convert.h"
#include "worker/connection.h"

// The worker is a pipeline, so that its threads never wait for the
// coordinator:
// - the lease loop (Run()'s thread) keeps a queue of leased points and leases
//   the next round while fewer points wait than the compute threads have
//   lanes (threads x lanes), so a lane that finishes a point always finds
//   another; it holds at most twice that many points not yet run, and at
//   most threads x jobs_per_thread jobs (each lease asks for no more than
//   the room left), so that at the end of a sweep the points it has not
//   started are still the coordinator's to lease to another worker;
// - an OpenMP team of `threads` compute threads, each running the lockstep
//   kernel (engine::RunPointsInLockstep) over the queue: it takes points of
//   one robot (LockstepGroup) into its lanes, in lease order, and a lane
//   whose point is done takes the next one of the group at once (a point's
//   result depends on nothing else, so its bits are RunPoint's whatever
//   shared the lanes, on any thread); with lockstep off, each thread takes
//   one point at a time and runs it with engine::RunPoint;
// - an upload thread sends the results of the jobs done, in one
//   CompleteJobs call for every job done since its last call went out (one
//   job at a time to a coordinator without it), while the compute threads
//   go on with the next jobs;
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

// A leased point not started yet: point `index` of `job`, the `order`-th
// point queued (lease order).
struct QueuedPoint {
  std::shared_ptr<HeldJob> job;
  size_t index = 0;
  int64_t order = 0;
};

// What the compute threads share with the rest of the worker. It is shared,
// not owned: a thread still inside its lanes when the grace period ends is
// left to finish the step, and may outlive the worker.
struct Pool {
  std::mutex mutex;
  std::condition_variable work;     // to the compute threads: a point to run, or exit
  std::condition_variable changed;  // from them: a point taken or a job finished
  // Points not started, by lockstep group, each group's in lease order; no
  // group is empty.
  std::map<int, std::deque<QueuedPoint>> queue;
  size_t queued = 0;       // points in `queue`
  int64_t next_order = 0;  // of the next point queued
  // Jobs whose every point has run, waiting for their upload.
  std::deque<std::shared_ptr<HeldJob>> finished;
  int running = 0;     // points taken into lanes and not done
  int unrun_jobs = 0;  // jobs with points queued or in lanes
  // Take no more points; set under `mutex`, read without it by Stopping().
  std::atomic<bool> exit{false};
  // The worker's, written under `mutex` while !exit only: Run() sets exit
  // before it returns, so a thread left behind writes nothing of it.
  WorkerStats* stats = nullptr;
};

// One compute thread's queue for the lockstep runner, over the pool: it
// takes points in lease order (the first of the runner's group), skips those
// of revoked jobs as if run, and when a job's last point is done queues the
// job for its upload, unless the worker has stopped (past the grace period
// the job went back unfinished: nothing to upload).
class PoolQueue final : public engine::PointQueue {
 public:
  explicit PoolQueue(std::shared_ptr<Pool> pool) : pool_(std::move(pool)) {}

  bool Take(int group, const engine::PointSpec** spec, int64_t* token) override {
    std::lock_guard<std::mutex> lock(pool_->mutex);
    while (!pool_->exit.load()) {
      auto from = pool_->queue.end();
      if (group >= 0) {
        from = pool_->queue.find(group);
      } else {
        for (auto it = pool_->queue.begin(); it != pool_->queue.end(); ++it) {
          if (from == pool_->queue.end() || it->second.front().order < from->second.front().order) {
            from = it;
          }
        }
      }
      if (from == pool_->queue.end()) return false;
      QueuedPoint point = std::move(from->second.front());
      from->second.pop_front();
      if (from->second.empty()) pool_->queue.erase(from);
      --pool_->queued;
      pool_->changed.notify_all();  // the lease loop keeps the queue filled
      if (point.job->revoked.load()) {
        // Not run; the upload thread drops the job once it is through.
        if (--point.job->left == 0) {
          --pool_->unrun_jobs;
          pool_->finished.push_back(std::move(point.job));
        }
        continue;
      }
      ++pool_->running;
      *spec = &point.job->specs[point.index];
      *token = next_token_++;
      in_lanes_.emplace(*token, std::make_pair(std::move(point.job), point.index));
      const auto in_lanes = static_cast<int64_t>(in_lanes_.size());
      if (in_lanes > pool_->stats->max_points_in_lanes.load()) {
        pool_->stats->max_points_in_lanes.store(in_lanes);
      }
      return true;
    }
    return false;
  }

  void Done(int64_t token, engine::PointResult result) override {
    auto it = in_lanes_.find(token);
    std::shared_ptr<HeldJob> job = std::move(it->second.first);
    const size_t index = it->second.second;
    in_lanes_.erase(it);
    job->results[index] = std::move(result);
    std::lock_guard<std::mutex> lock(pool_->mutex);
    --pool_->running;
    // After exit the job went back unfinished (and a point ended by the
    // stop is FAILED "stopped before it finished"): nothing is uploaded.
    if (--job->left == 0 && !pool_->exit.load()) {
      --pool_->unrun_jobs;
      pool_->finished.push_back(std::move(job));
    }
    pool_->changed.notify_all();
  }

  bool Stopping() override { return pool_->exit.load(); }

 private:
  const std::shared_ptr<Pool> pool_;
  // The points in this thread's lanes, by token: their jobs are kept alive
  // (and their specs valid) until Done.
  std::map<int64_t, std::pair<std::shared_ptr<HeldJob>, size_t>> in_lanes_;
  int64_t next_token_ = 0;
};

// Each point alone, the one-point kernel (WorkerOptions::lockstep false).
void RunPointsOneByOne(engine::PointQueue& queue) {
  const engine::PointSpec* spec;
  int64_t token;
  while (!queue.Stopping() && queue.Take(-1, &spec, &token)) {
    engine::PointResult result;
    try {
      result = engine::RunPoint(*spec);
    } catch (const std::bad_alloc&) {
      result.status = engine::PointStatus::kFailed;
      result.error = "out of memory";
    }
    queue.Done(token, std::move(result));
  }
}

void ComputeLoop(const std::shared_ptr<Pool>& pool, bool lockstep,
                 const engine::LockstepOptions& options) {
  PoolQueue queue(pool);
  while (true) {
    {
      std::unique_lock<std::mutex> lock(pool->mutex);
      pool->work.wait(lock, [&] { return pool->exit.load() || pool->queued > 0; });
      if (pool->exit.load()) return;
    }
    // Until the queue is empty and the lanes with it.
    lockstep ? engine::RunPointsInLockstep(queue, options) : RunPointsOneByOne(queue);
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
    pool_->stats = stats_;
  }

  absl::Status Run() {
    if (absl::Status valid = ValidateWorkerOptions(options_); !valid.ok()) return valid;
    threads_ = WorkerThreads(options_);
    const int lanes = options_.lockstep ? engine::LockstepLanes(options_.lockstep_options) : 1;
    waiting_ = static_cast<size_t>(threads_) * lanes;
    max_held_ = static_cast<size_t>(MaxPointsHeld(options_));
    max_jobs_ = threads_ * options_.jobs_per_thread;
    LogInfo("worker ", options_.worker_id, " with ", threads_, " threads (",
            options_.lockstep
                ? absl::StrCat(lanes, " lanes each, ",
                               engine::VectorIsaName(options_.lockstep_options.isa
                                                         ? *options_.lockstep_options.isa
                                                         : engine::BestVectorIsa()))
                : std::string("one point at a time"),
            "), coordinator ", options_.coordinator, ", engine ", engine::EngineVersion());
    // The team runs under a thread of its own, so that a stop past the grace
    // period can leave it behind.
    std::thread compute([pool = pool_, threads = threads_, lockstep = options_.lockstep,
                         lockstep_options = options_.lockstep_options] {
#pragma omp parallel num_threads(threads)
      ComputeLoop(pool, lockstep, lockstep_options);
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
    // Points still in lanes past the grace period (a thread ends them at
    // its next step): the process is about to exit, and the thread owns what
    // it touches.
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
      size_t room = 0;
      int jobs_room = 0;
      {
        // Lease while fewer points wait than the threads have lanes
        // (threads x lanes): the next round comes back before a lane finds
        // the queue empty. But hold at most threads x jobs_per_thread jobs
        // and max_held_ points not yet run (waiting and in lanes), and lease
        // only when a job as large as the largest so far fits (or nothing
        // is held): the coordinator leases whole jobs, at least one,
        // whatever max_points says.
        std::unique_lock<std::mutex> lock(pool_->mutex);
        pool_->changed.wait(lock, [this] {
          const size_t held = pool_->queued + pool_->running;
          return stopping_ || (pool_->queued < waiting_ && pool_->unrun_jobs < max_jobs_ &&
                               (held == 0 || held + largest_job_ <= max_held_));
        });
        if (stopping_) return absl::OkStatus();
        room = max_held_ - std::min(max_held_, pool_->queued + pool_->running);
        jobs_room = max_jobs_ - pool_->unrun_jobs;
      }
      v1::LeaseJobsRequest request;
      request.set_worker_id(options_.worker_id);
      request.set_engine_version(std::string(engine::EngineVersion()));
      request.set_max_jobs(jobs_room);
      request.set_max_points(static_cast<int32_t>(std::max<size_t>(1, room)));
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
      largest_job_ = std::max(largest_job_, leased->specs.size());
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
        if (job->left > 0) ++pool_->unrun_jobs;
        for (size_t i = 0; i < job->specs.size(); ++i) {
          pool_->queue[engine::LockstepGroup(job->specs[i])].push_back(
              {job, i, pool_->next_order++});
        }
        pool_->queued += job->specs.size();
      }
      const auto held = static_cast<int64_t>(pool_->queued + pool_->running);
      if (held > stats_->max_points_held.load()) stats_->max_points_held.store(held);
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
      pool_->queued = 0;
      pool_->unrun_jobs = 0;
    }
    pool_->work.notify_all();
    if (unfinished.empty()) return;
    LogWarning("grace period over: handing back ", unfinished.size(), " jobs unrun");
    for (const v1::Job& job : unfinished) Fail(job, "worker shutting down", /*release=*/true);
  }

  void UploadLoop() {
    while (true) {
      std::vector<std::shared_ptr<HeldJob>> jobs;
      {
        std::unique_lock<std::mutex> lock(pool_->mutex);
        pool_->changed.wait(lock, [this] { return uploads_exit_ || !pool_->finished.empty(); });
        if (pool_->finished.empty()) return;
        // Every job done since the last upload went out, in one call.
        while (!pool_->finished.empty() && jobs.size() < kMaxJobsPerUpload) {
          jobs.push_back(std::move(pool_->finished.front()));
          pool_->finished.pop_front();
        }
      }
      UploadAll(jobs);
      {
        std::lock_guard<std::mutex> lock(pool_->mutex);
        // Not a later lease of the same job, should the coordinator have
        // handed it out again.
        for (const std::shared_ptr<HeldJob>& job : jobs) {
          auto it = in_hand_.find(job->job.job_id());
          if (it != in_hand_.end() && it->second == job) in_hand_.erase(it);
        }
      }
      pool_->changed.notify_all();
    }
  }

  // A job's upload: its results, as CompleteJob takes them (and each job of
  // CompleteJobs).
  v1::CompleteJobRequest Completion(const HeldJob& job) const {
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
    return request;
  }

  // Sends the jobs in one CompleteJobs call, or, to a coordinator without
  // it (from its first UNIMPLEMENTED on), in a CompleteJob call each, whose
  // status is then the job's outcome.
  absl::Status Send(const v1::CompleteJobsRequest& request, v1::CompleteJobsResponse* response) {
    if (!one_job_uploads_) {
      const absl::Status status = coordinator_->CompleteJobs(request, response);
      if (status.code() != absl::StatusCode::kUnimplemented) return status;
      LogInfo("the coordinator takes one job an upload: uploading so from now on");
      one_job_uploads_ = true;
      response->Clear();
    }
    for (const v1::CompleteJobRequest& job : request.jobs()) {
      const absl::Status status = coordinator_->CompleteJob(job);
      v1::JobOutcome* outcome = response->add_outcomes();
      outcome->set_job_id(job.job_id());
      outcome->set_code(static_cast<int>(status.code()));
      outcome->set_message(std::string(status.message()));
    }
    return absl::OkStatus();
  }

  // The jobs' upload (Send), each job's outcome its own: stored, refused
  // (dropped), or sent again, with the others still to land, after a wait.
  void UploadAll(const std::vector<std::shared_ptr<HeldJob>>& jobs) {
    std::vector<const HeldJob*> left;
    for (const std::shared_ptr<HeldJob>& job : jobs) {
      if (job->revoked.load()) {
        ++stats_->jobs_refused;
        LogWarning("job ", job->job.job_id(), ": lease revoked, result dropped");
      } else {
        left.push_back(job.get());
      }
    }
    v1::CompleteJobsRequest request;
    for (const HeldJob* job : left) *request.add_jobs() = Completion(*job);
    double backoff = 0.1;
    while (!left.empty()) {
      v1::CompleteJobsResponse response;
      absl::Status status = Send(request, &response);
      if (status.ok() && response.outcomes_size() != request.jobs_size()) {
        status =
            absl::InternalError(absl::StrCat("the coordinator answered ", response.outcomes_size(),
                                             " outcomes for ", request.jobs_size(), " jobs"));
      }
      std::vector<const HeldJob*> again;
      v1::CompleteJobsRequest retry;
      for (size_t i = 0; i < left.size(); ++i) {
        const HeldJob& job = *left[i];
        const absl::Status outcome =
            !status.ok() ? status
                         : absl::Status(static_cast<absl::StatusCode>(response.outcomes(i).code()),
                                        response.outcomes(i).message());
        if (outcome.ok()) {
          ++stats_->jobs_done;
          stats_->points_done += job.specs.size();
        } else if (UploadCannotLand(outcome.code())) {
          ++stats_->jobs_refused;
          LogWarning("job ", job.job.job_id(), ": result refused: ", outcome.message());
        } else {
          again.push_back(&job);
          *retry.add_jobs() = std::move(*request.mutable_jobs(static_cast<int>(i)));
        }
      }
      if (again.empty()) return;
      if (PastDeadline()) {
        LogWarning(again.size(), " jobs could not be uploaded before the grace period ended");
        return;
      }
      WaitToRetry(backoff, /*stoppable=*/false);  // uploads go on while stopping
      backoff = std::min(2 * backoff, options_.max_backoff_s);
      left = std::move(again);
      request = std::move(retry);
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
  size_t waiting_ = 1;      // points to keep waiting: threads x lanes
  size_t max_held_ = 2;     // points not yet run to hold at most: twice that
  size_t largest_job_ = 0;  // points of the largest job leased; the lease loop's
  int max_jobs_ = 1;        // jobs not yet run to hold at most: threads x jobs_per_thread
  // The most jobs in one CompleteJobs call (the coordinator takes 256).
  static constexpr size_t kMaxJobsPerUpload = 64;
  std::unique_ptr<CoordinatorConnection> coordinator_;
  std::atomic<double> lease_ttl_s_{30.0};
  std::optional<bool> reachable_;  // as last reported; only Run()'s thread

  // pool_->mutex also guards the members below it.
  std::shared_ptr<Pool> pool_;
  std::condition_variable heartbeat_cv_;
  bool stopping_ = false;
  bool uploads_exit_ = false;
  // The upload thread's: the coordinator has no CompleteJobs.
  bool one_job_uploads_ = false;
  bool heartbeat_exit_ = false;
  Clock::time_point deadline_{};
  std::map<int64_t, std::shared_ptr<HeldJob>> in_hand_;  // by job id: leased, not yet uploaded
};

absl::Status ParseLockstepFlag(absl::string_view value, WorkerOptions* options) {
  std::string runs;
  for (engine::VectorIsa isa : engine::SupportedVectorIsas()) {
    absl::StrAppend(&runs, runs.empty() ? "" : ", ", engine::VectorIsaName(isa));
  }
  const std::string word = absl::AsciiStrToLower(value);
  if (word == "off" || word == "auto") {
    options->lockstep = word == "auto";
    options->lockstep_options.isa.reset();
    return absl::OkStatus();
  }
  absl::StatusOr<engine::VectorIsa> isa = engine::ParseVectorIsa(word);
  if (!isa.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--lockstep must be auto, off, baseline, avx2 or avx512, got '", value, "'"));
  }
  if (!engine::VectorIsaSupported(*isa)) {
    return absl::FailedPreconditionError(absl::StrCat("--lockstep ", value,
                                                      ": this CPU does not run the ", word,
                                                      " kernel (it runs ", runs, ")"));
  }
  options->lockstep = true;
  options->lockstep_options.isa = *isa;
  return absl::OkStatus();
}

absl::Status ValidateWorkerOptions(const WorkerOptions& options) {
  if (options.threads < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("threads must be 0 (every core) or more, got ", options.threads));
  }
  if (options.jobs_per_thread < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("jobs per thread must be at least 1, got ", options.jobs_per_thread));
  }
  if (options.lockstep) {
    if (absl::Status s = engine::ValidateLockstepOptions(options.lockstep_options); !s.ok()) {
      return absl::Status(s.code(), absl::StrCat("lockstep: ", s.message()));
    }
  }
  return absl::OkStatus();
}

int WorkerThreads(const WorkerOptions& options) {
  return options.threads > 0 ? options.threads
                             : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

int MaxPointsHeld(const WorkerOptions& options) {
  const int lanes = options.lockstep ? engine::LockstepLanes(options.lockstep_options) : 1;
  return 2 * WorkerThreads(options) * lanes;
}

Worker::Worker(WorkerOptions options) : Worker(options, ConnectGrpc(options)) {}

Worker::Worker(WorkerOptions options, std::unique_ptr<CoordinatorConnection> connection)
    : options_(std::move(options)),
      impl_(std::make_unique<Impl>(options_, std::move(connection), &stats_)) {}

Worker::~Worker() = default;

absl::Status Worker::Run() { return impl_->Run(); }

void Worker::Stop() { impl_->Stop(); }

}  // namespace clpsweep::worker
