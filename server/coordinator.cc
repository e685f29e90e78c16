#include "server/coordinator.h"

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "common/log.h"
#include "engine/version.h"
#include "proto/convert.h"
#include "server/reads.h"
#include "server/result_check.h"

namespace clpsweep::server {
namespace {

// The most sweeps one ListSweeps returns, and leases one heartbeat renews:
// enough for any real caller, and a bound on one call's work.
constexpr int kMaxLeasesPerHeartbeat = 16384;
// The points a submission makes and stores at a time: a few MB of them.
constexpr size_t kSubmitChunkPoints = 4096;
// Engine versions are short names; a longer one is not repeated back.
constexpr size_t kMaxEngineVersionBytes = 64;

// The chunks a submission's expansion may have made ahead of the store.
constexpr size_t kSubmitChunksAhead = 2;

// An expansion of a sweep's points (ExpandSweepInChunks, ExpandSweepRange),
// handing them to its sink a chunk at a time.
using Expansion = std::function<absl::Status(const engine::SweepChunkSink& sink)>;

// The expansion's chunks into `store`, the points made and keyed on a
// thread of their own while the store writes the chunk before: the same
// chunks in the same order, so the same rows, with at most
// kSubmitChunksAhead chunks more held. The store's error if it failed, else
// the expansion's.
absl::Status ExpandAhead(const Expansion& expand, const Store::PointChunkSink& store) {
  std::mutex mu;
  std::condition_variable changed;
  std::deque<std::vector<engine::SweepPoint>> ready;  // guarded by mu, as are the next two
  bool expanded = false;
  bool stopped = false;  // the store failed: no more chunks
  absl::Status expansion;
  std::thread maker([&] {
    absl::Status s = expand([&](std::vector<engine::SweepPoint>& points) -> absl::Status {
      std::unique_lock<std::mutex> lock(mu);
      changed.wait(lock, [&] { return ready.size() < kSubmitChunksAhead || stopped; });
      if (stopped) return absl::CancelledError("the store took no more points");
      ready.push_back(std::move(points));
      points.clear();
      changed.notify_all();
      return absl::OkStatus();
    });
    std::lock_guard<std::mutex> lock(mu);
    expansion = std::move(s);
    expanded = true;
    changed.notify_all();
  });
  absl::Status stored;
  while (true) {
    std::vector<engine::SweepPoint> points;
    {
      std::unique_lock<std::mutex> lock(mu);
      changed.wait(lock, [&] { return !ready.empty() || expanded; });
      if (ready.empty()) break;
      points = std::move(ready.front());
      ready.pop_front();
      changed.notify_all();
    }
    stored = store(points);
    if (!stored.ok()) {
      std::lock_guard<std::mutex> lock(mu);
      stopped = true;
      changed.notify_all();
      break;
    }
  }
  maker.join();
  return stored.ok() ? expansion : stored;
}

// Every worker call names its worker: not empty, and bounded.
absl::Status CheckWorkerId(const std::string& worker_id) {
  if (worker_id.empty()) return absl::InvalidArgumentError("worker_id is empty");
  return wire::CheckLength("worker_id", worker_id, wire::kMaxWorkerIdBytes);
}

absl::Status CheckEngineVersion(const std::string& version, absl::string_view what) {
  if (version == engine::EngineVersion()) return absl::OkStatus();
  if (absl::Status s = wire::CheckLength("engine_version", version, kMaxEngineVersionBytes);
      !s.ok()) {
    return absl::FailedPreconditionError(s.message());
  }
  return absl::FailedPreconditionError(absl::StrCat("engine version mismatch: ", what, " '",
                                                    version, "', the coordinator runs '",
                                                    engine::EngineVersion(), "'"));
}

}  // namespace

Coordinator::Coordinator(Store* store, Clock* clock, CoordinatorOptions options)
    : store_(store),
      clock_(clock),
      options_(std::move(options)),
      activity_(clock, options_.activity_window_s) {}

Coordinator::~Coordinator() {
  {
    absl::MutexLock lock(&write_mutex_);
    stopping_ = true;
  }
  if (writer_.joinable()) writer_.join();
}

absl::Status Coordinator::ResumeWriting() {
  absl::StatusOr<std::vector<SweepToWrite>> sweeps = store_->SweepsToWrite();
  if (!sweeps.ok()) return sweeps.status();
  for (const SweepToWrite& sweep : *sweeps) {
    LogInfo("sweep ", sweep.sweep_id, ": ", sweep.points, " points still to store; storing them");
    WriteLater(sweep.sweep_id);
  }
  return absl::OkStatus();
}

void Coordinator::AwaitWritten() {
  absl::MutexLock lock(&write_mutex_);
  write_mutex_.Await(absl::Condition(
      +[](Coordinator* c) ABSL_EXCLUSIVE_LOCKS_REQUIRED(c->write_mutex_) {
        return (c->to_write_.empty() && !c->writing_) || c->stopping_;
      },
      this));
}

void Coordinator::WriteLater(int64_t sweep_id) {
  absl::MutexLock lock(&write_mutex_);
  if (std::find(to_write_.begin(), to_write_.end(), sweep_id) == to_write_.end()) {
    to_write_.push_back(sweep_id);
  }
  if (!writer_.joinable()) writer_ = std::thread([this] { WriteLoop(); });
}

void Coordinator::WriteLoop() {
  int failures = 0;  // in a row, of the sweep at the front
  while (true) {
    int64_t sweep_id = 0;
    {
      absl::MutexLock lock(&write_mutex_);
      write_mutex_.Await(absl::Condition(
          +[](Coordinator* c) ABSL_EXCLUSIVE_LOCKS_REQUIRED(c->write_mutex_) {
            return !c->to_write_.empty() || c->stopping_;
          },
          this));
      if (stopping_) return;
      sweep_id = to_write_.front();
      writing_ = true;
    }
    const absl::Status s = WriteSweep(sweep_id);
    absl::MutexLock lock(&write_mutex_);
    writing_ = false;
    if (stopping_) return;
    if (!s.ok()) {
      // The database's trouble (busy, full, I/O): tried again, less often
      // the longer it lasts, until the coordinator stops.
      if (failures++ == 0) {
        LogError("sweep ", sweep_id, ": storing its points: ", s.message(), " (trying again)");
      }
      const absl::Duration wait = absl::Milliseconds(std::min(100 << std::min(failures, 6), 5000));
      write_mutex_.AwaitWithTimeout(absl::Condition(&stopping_), wait);
      continue;
    }
    if (failures > 0) LogInfo("sweep ", sweep_id, ": storing its points again");
    failures = 0;
    to_write_.pop_front();
  }
}

absl::Status Coordinator::WriteSweep(int64_t sweep_id) {
  absl::StatusOr<SweepInfo> info = store_->GetSweep(sweep_id);
  if (absl::IsNotFound(info.status())) return absl::OkStatus();
  if (!info.ok()) return info.status();
  if (info->points_to_write == 0 || info->state == SweepState::kCancelled) {
    return absl::OkStatus();
  }
  absl::StatusOr<v1::SweepSpec> spec = GetSpec(sweep_id);
  if (!spec.ok()) return spec.status();
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(*spec);
  if (!sweep.ok()) return absl::InternalError(absl::StrCat("its spec: ", sweep.status().message()));
  absl::StatusOr<int64_t> next = store_->NextPointIndex(sweep_id);
  if (!next.ok()) return next.status();
  const int64_t end = *next + info->points_to_write;
  // Made as its submission was checked, under a limit no lower than its
  // size, should a later coordinator's be lower.
  engine::SweepLimits limits = options_.limits;
  limits.max_points = std::max(limits.max_points, info->points_total);
  const int64_t least = std::max<int64_t>(options_.points_per_write, 1);
  const int64_t most = std::max(least, options_.max_points_per_write);
  int64_t piece = std::clamp(*next, least, most);
  bool stopped = false;  // cancelled or gone meanwhile
  // The points made and not yet written, from *next on: a piece ends at the
  // end of a job, so what follows it is written with the next one.
  std::vector<engine::SweepPoint> held;
  absl::Status s = ExpandAhead(
      [&](const engine::SweepChunkSink& each) {
        return engine::ExpandSweepRange(*sweep, limits, *next, end, kSubmitChunkPoints, each);
      },
      [&](std::vector<engine::SweepPoint>& chunk) -> absl::Status {
        for (engine::SweepPoint& p : chunk) held.push_back(std::move(p));
        while (static_cast<int64_t>(held.size()) >= piece ||
               (!held.empty() && *next + static_cast<int64_t>(held.size()) == end)) {
          {
            absl::MutexLock lock(&write_mutex_);
            if (stopping_) return absl::CancelledError("the coordinator is stopping");
          }
          absl::StatusOr<int64_t> written = store_->AppendPoints(sweep_id, held, clock_->Now());
          if (absl::IsFailedPrecondition(written.status()) || absl::IsNotFound(written.status())) {
            stopped = true;
            return absl::CancelledError("the sweep takes no more points");
          }
          if (!written.ok()) return written.status();
          if (*written == 0) {
            // No job ends among them (a job longer than the piece, or its
            // points cached but for the start of one): more are needed.
            piece = 2 * static_cast<int64_t>(held.size());
            continue;
          }
          held.erase(held.begin(), held.begin() + *written);
          *next += *written;
          piece = std::clamp(*next, least, most);
          Publish(sweep_id);
        }
        return absl::OkStatus();
      });
  if (stopped) return absl::OkStatus();
  if (!s.ok()) return s;
  if (*next != end) {
    return absl::InternalError(absl::StrCat("its grid ended at point ", *next, ", not ", end));
  }
  LogInfo("sweep ", sweep_id, ": its ", info->points_total, " points are stored");
  return absl::OkStatus();
}

absl::StatusOr<SweepInfo> Coordinator::Submit(const v1::SweepSpec& spec) {
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec);
  if (!sweep.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("invalid sweep: ", sweep.status().message()));
  }
  NewSweep created;
  created.name = spec.name();
  created.points_per_job =
      sweep->points_per_job > 0 ? sweep->points_per_job : options_.default_points_per_job;
  if (!spec.SerializeToString(&created.spec)) {
    return absl::InternalError("cannot encode the sweep spec");
  }
  // Every point checked first, without keys (a fraction of a microsecond
  // each): a sweep too large to write in one transaction is then stored
  // without its points, and they are written after this returns. Written so,
  // its keys are not held against each other as ExpandSweepInChunks holds a
  // whole sweep's: CheckSweep refuses a value repeated on any axis, so two
  // points differ in an input their keys hash, and that check only guards
  // the expansion against a fault of its own.
  absl::StatusOr<int64_t> size = engine::CheckSweepPoints(*sweep, options_.limits);
  if (!size.ok()) return size.status();
  if (*size > options_.points_written_at_once) {
    created.points_to_write = *size;
    absl::StatusOr<SweepInfo> info = store_->CreateSweep(created, clock_->Now());
    if (!info.ok()) return info;
    WriteLater(info->id);
    Publish(info->id);
    return info;
  }
  // The points go into the store as they are made, a chunk at a time, so
  // that a sweep of millions is never held whole (the next chunks are made
  // while the store writes one); an invalid one is found in the same pass
  // and leaves nothing stored.
  absl::StatusOr<SweepInfo> info = store_->CreateSweepFrom(
      created,
      [&](const Store::PointChunkSink& sink) {
        return ExpandAhead(
            [&](const engine::SweepChunkSink& each) {
              return engine::ExpandSweepInChunks(*sweep, options_.limits, kSubmitChunkPoints,
                                                 each);
            },
            sink);
      },
      clock_->Now());
  if (info.ok()) Publish(info->id);
  return info;
}

absl::StatusOr<SweepInfo> Coordinator::Get(int64_t sweep_id) { return store_->GetSweep(sweep_id); }

absl::StatusOr<v1::SweepSpec> Coordinator::GetSpec(int64_t sweep_id) {
  return ReadSweepSpec(*store_, sweep_id);
}

absl::StatusOr<std::vector<SweepInfo>> Coordinator::List(int limit) {
  return store_->ListSweeps(ListLimit(limit));
}

absl::StatusOr<SweepInfo> Coordinator::Cancel(int64_t sweep_id) {
  absl::StatusOr<SweepInfo> info = store_->CancelSweep(sweep_id, clock_->Now());
  if (info.ok()) Publish(sweep_id);
  return info;
}

absl::StatusOr<SweepInfo> Coordinator::Extend(const Extension& extension, int64_t* added) {
  absl::StatusOr<v1::SweepSpec> spec = GetSpec(extension.sweep_id);
  if (!spec.ok()) return spec.status();
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(*spec);
  if (!sweep.ok()) return sweep.status();
  // Extensions of one coordinator one at a time: each numbers its points
  // after the last point stored, which the one before it may have added.
  absl::MutexLock lock(&extend_mutex_);
  // The sweep's size and its next index, from its counts and one seek: no
  // point is read, so a map's batch costs the same on a sweep of a million.
  absl::StatusOr<SweepInfo> existing = store_->GetSweep(extension.sweep_id);
  if (!existing.ok()) return existing.status();
  absl::StatusOr<int64_t> next_index = store_->NextPointIndex(extension.sweep_id);
  if (!next_index.ok()) return next_index.status();
  // The same expansion and checks as a submission, at the new r values.
  if (!extension.r.empty() && !extension.at.empty()) {
    return absl::InvalidArgumentError("give new r values or places (at), not both");
  }
  absl::StatusOr<std::vector<engine::SweepPoint>> points =
      extension.at.empty() ? engine::ExpandSweepAtR(*sweep, extension.robots, extension.r,
                                                    *next_index, options_.limits)
                           : engine::ExpandSweepAt(*sweep, extension.robots, extension.at,
                                                   *next_index, options_.limits);
  if (!points.ok()) return points.status();
  const int64_t before = existing->points_total;
  if (before + static_cast<int64_t>(points->size()) > options_.limits.max_points) {
    return absl::InvalidArgumentError(
        absl::StrCat("the sweep would have ", before + static_cast<int64_t>(points->size()),
                     " points, more than the limit of ", options_.limits.max_points));
  }
  absl::StatusOr<SweepInfo> info = store_->AddPoints(extension.sweep_id, *points, clock_->Now());
  if (!info.ok()) return info.status();
  *added = info->points_total - before;
  Publish(extension.sweep_id);
  return info;
}

absl::StatusOr<Leases> Coordinator::Lease(const LeaseRequest& request) {
  if (absl::Status s = CheckEngineVersion(request.engine_version, "the worker runs"); !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckWorkerId(request.worker_id); !s.ok()) return s;
  activity_.WorkerCall(request.worker_id);
  const int max_jobs = std::max(
      1, std::min(request.max_jobs > 0 ? request.max_jobs : 1, options_.max_jobs_per_lease));
  absl::StatusOr<std::vector<LeasedJob>> jobs =
      store_->LeaseJobs(request.worker_id, max_jobs, std::max(0, request.max_points), clock_->Now(),
                        options_.lease_ttl_s);
  if (!jobs.ok()) return jobs.status();
  KeepLeased(*jobs);
  activity_.JobsLeased(static_cast<int64_t>(jobs->size()));
  activity_.WorkerWork(request.worker_id, static_cast<int64_t>(jobs->size()), 0);
  // Leasing may have requeued expired jobs, or stored their points FAILED,
  // which every sweep holding them sees.
  PublishAll();
  return Leases{options_.lease_ttl_s, *std::move(jobs)};
}

absl::StatusOr<std::vector<JobLease>> Coordinator::Heartbeat(const HeartbeatRequest& request) {
  if (absl::Status s = CheckWorkerId(request.worker_id); !s.ok()) return s;
  if (request.leases.size() > static_cast<size_t>(kMaxLeasesPerHeartbeat)) {
    return absl::InvalidArgumentError(absl::StrCat("a heartbeat renews at most ",
                                                   kMaxLeasesPerHeartbeat, " leases, not ",
                                                   request.leases.size()));
  }
  activity_.WorkerCall(request.worker_id);
  return store_->Heartbeat(request.worker_id, request.leases, clock_->Now(), options_.lease_ttl_s);
}

absl::Status Coordinator::Complete(Completion completion) {
  std::vector<Completion> one;
  one.push_back(std::move(completion));
  return CompleteAll(std::move(one))[0];
}

std::vector<absl::Status> Coordinator::CompleteAll(std::vector<Completion> completions) {
  struct Job {
    std::string worker_id;
    int64_t job_id = 0, lease_token = 0, results = 0;
  };
  std::vector<Job> jobs;
  std::vector<absl::Status> statuses(completions.size());
  std::vector<JobResults> checked;  // those that pass the checks, to store
  std::vector<size_t> at;           // their places
  for (size_t i = 0; i < completions.size(); ++i) {
    Completion& completion = completions[i];
    jobs.push_back({completion.worker_id, completion.job_id, completion.lease_token,
                    static_cast<int64_t>(completion.results.size())});
    if (absl::Status s = CheckWorkerId(completion.worker_id); !s.ok()) {
      statuses[i] = s;
      continue;
    }
    activity_.WorkerCall(completion.worker_id);
    absl::StatusOr<std::vector<KeyedResult>> results = CheckResults(std::move(completion));
    if (!results.ok()) {
      statuses[i] = results.status();
      continue;
    }
    checked.push_back(
        {jobs[i].job_id, jobs[i].lease_token, jobs[i].worker_id, *std::move(results)});
    at.push_back(i);
  }
  if (!checked.empty()) {
    std::vector<absl::Status> stored = store_->CompleteJobs(checked, clock_->Now());
    for (size_t k = 0; k < at.size(); ++k) {
      statuses[at[k]] = std::move(stored[k]);
      if (statuses[at[k]].ok()) DropKeptLease(checked[k].job_id, checked[k].lease_token);
    }
  }
  bool changed = false;
  for (size_t i = 0; i < jobs.size(); ++i) {
    const Job& job = jobs[i];
    absl::Status& status = statuses[i];
    if (status.code() == absl::StatusCode::kDataLoss ||
        status.code() == absl::StatusCode::kInternal) {
      // The store itself cannot take these results (a corrupt page, a broken
      // constraint): retrying the upload would meet the same error forever.
      // The job fails with the reason, as if its worker had, and runs again
      // while it has attempts left. (UNAVAILABLE, a full disk or a busy file,
      // passes: the worker's retry succeeds once it clears.)
      const std::string reason =
          absl::StrCat("the coordinator could not store the results: ", status.message());
      absl::Status failed = store_->FailJob(job.job_id, job.lease_token, job.worker_id, reason,
                                            /*release=*/false, clock_->Now());
      if (failed.ok()) {
        changed = true;
        status =
            absl::FailedPreconditionError(absl::StrCat("job ", job.job_id, " failed: ", reason));
      }
    }
    if (status.ok()) {
      activity_.ResultsIngested(job.results);
      activity_.WorkerWork(job.worker_id, 0, job.results);
      changed = true;
    } else if (status.code() == absl::StatusCode::kFailedPrecondition ||
               status.code() == absl::StatusCode::kInvalidArgument) {
      activity_.ResultsRefused(job.results);
    }
  }
  // Results are stored by point: every sweep holding one of these points
  // may have moved, not only the jobs'.
  if (changed) PublishAll();
  return statuses;
}

void Coordinator::CompletionRefused(const std::string& worker_id, int64_t results) {
  if (!CheckWorkerId(worker_id).ok()) return;
  activity_.WorkerCall(worker_id);
  activity_.ResultsRefused(results);
}

namespace {

// The sweep a stored spec describes; DATA_LOSS when it cannot be read.
absl::StatusOr<std::shared_ptr<const engine::SweepSpec>> ParseStoredSpec(int64_t sweep_id,
                                                                         const std::string& bytes) {
  v1::SweepSpec spec;
  if (!spec.ParseFromString(bytes)) {
    return absl::DataLossError(absl::StrCat("sweep ", sweep_id, ": stored spec corrupt"));
  }
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec);
  if (!sweep.ok()) return absl::DataLossError(sweep.status().message());
  return std::make_shared<const engine::SweepSpec>(*std::move(sweep));
}

}  // namespace

void Coordinator::KeepLeased(const std::vector<LeasedJob>& jobs) {
  std::vector<std::pair<int64_t, std::shared_ptr<const LeasedKept>>> kept;
  std::map<int64_t, std::shared_ptr<const engine::SweepSpec>> sweeps;  // of this lease, by id
  for (const LeasedJob& job : jobs) {
    auto sweep = sweeps.find(job.sweep_id);
    if (sweep == sweeps.end()) {
      absl::StatusOr<std::shared_ptr<const engine::SweepSpec>> parsed =
          ParseStoredSpec(job.sweep_id, job.spec);
      // Not kept: its completion reads the job, and says what is wrong.
      if (!parsed.ok()) continue;
      sweep = sweeps.emplace(job.sweep_id, *std::move(parsed)).first;
    }
    auto lease = std::make_shared<LeasedKept>();
    lease->lease_token = job.lease_token;
    lease->sweep = sweep->second;
    lease->points = job.points;
    kept.emplace_back(job.job_id, std::move(lease));
  }
  absl::MutexLock lock(&kept_mutex_);
  if (kept_.size() + kept.size() > kMaxLeasedKept) kept_.clear();
  for (auto& [job_id, lease] : kept) kept_[job_id] = std::move(lease);
}

std::shared_ptr<const Coordinator::LeasedKept> Coordinator::KeptLease(int64_t job_id,
                                                                      int64_t lease_token) {
  absl::MutexLock lock(&kept_mutex_);
  auto it = kept_.find(job_id);
  if (it == kept_.end() || it->second->lease_token != lease_token) return nullptr;
  return it->second;
}

void Coordinator::DropKeptLease(int64_t job_id, int64_t lease_token) {
  absl::MutexLock lock(&kept_mutex_);
  auto it = kept_.find(job_id);
  if (it != kept_.end() && it->second->lease_token == lease_token) kept_.erase(it);
}

absl::StatusOr<std::vector<KeyedResult>> Coordinator::CheckResults(Completion completion) {
  if (absl::Status s = CheckEngineVersion(completion.engine_version, "results from"); !s.ok()) {
    return s;
  }
  // The job's points, to hold each result against (the store checks the
  // lease and the keys again, atomically with the write; a job's points
  // never change, so what is read here stays true): as its lease read them,
  // else read back.
  std::shared_ptr<const LeasedKept> kept = KeptLease(completion.job_id, completion.lease_token);
  if (kept == nullptr) {
    absl::StatusOr<LeasedJob> job = store_->GetJob(completion.job_id);
    if (!job.ok()) return job.status();
    absl::StatusOr<std::shared_ptr<const engine::SweepSpec>> sweep =
        ParseStoredSpec(job->sweep_id, job->spec);
    if (!sweep.ok()) return sweep.status();
    auto read = std::make_shared<LeasedKept>();
    read->sweep = *std::move(sweep);
    read->points = std::move(job->points);
    kept = std::move(read);
  }
  const engine::SweepSpec* const sweep = kept->sweep.get();
  std::map<std::string, const PointRef*> points;
  for (const PointRef& ref : kept->points) points.emplace(ref.key, &ref);

  std::vector<KeyedResult> results;
  results.reserve(completion.results.size());
  for (ComputedResult& result : completion.results) {
    // Keys are hex SHA-256s; anything longer is not one, and is not echoed.
    if (absl::Status s = wire::CheckLength("a result's key", result.key, 64); !s.ok()) return s;
    if (absl::Status s = CheckEngineVersion(result.engine_version,
                                            absl::StrCat("point ", result.key, " computed by"));
        !s.ok()) {
      return s;
    }
    auto point = points.find(result.key);
    if (point == points.end()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "job ", completion.job_id, ": result for point ", result.key, ", not one of the job's"));
    }
    if (result.result.status == engine::PointStatus::kUnreachable) {
      // Only the coordinator marks a point so, when the sweep is created.
      return absl::InvalidArgumentError(
          absl::StrCat("point ", result.key,
                       ": a worker's result cannot be UNREACHABLE (a job's points are reachable)"));
    }
    const PointRef& ref = *point->second;
    if (ref.robot_index < 0 || ref.robot_index >= static_cast<int>(sweep->robots.size()) ||
        ref.resolver < 0 || ref.resolver >= static_cast<int>(sweep->resolvers.size())) {
      return absl::DataLossError(absl::StrCat("point ", ref.key, ": outside its sweep's grid"));
    }
    const engine::PointSpec point_spec =
        engine::SweepPointSpec(*sweep, ref.robot_index, ref.resolver, ref.Place());
    if (absl::Status s = CheckResultFitsPoint(point_spec, result.result); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("point ", ref.key, ": ", s.message()));
    }
    results.push_back({std::move(result.key), std::move(result.result)});
  }
  return results;
}

absl::Status Coordinator::Fail(const JobFailure& failure) {
  if (absl::Status s = CheckWorkerId(failure.worker_id); !s.ok()) return s;
  if (absl::Status s = wire::CheckLength("error", failure.error, wire::kMaxErrorBytes); !s.ok()) {
    return s;
  }
  activity_.WorkerCall(failure.worker_id);
  absl::Status status = store_->FailJob(failure.job_id, failure.lease_token, failure.worker_id,
                                        failure.error, failure.release, clock_->Now());
  // At its last attempt the job's points are stored FAILED, which every
  // sweep holding them sees.
  if (status.ok()) PublishAll();
  return status;
}
absl::StatusOr<std::vector<StoredPoint>> Coordinator::Points(int64_t sweep_id, bool with_arrays) {
  return store_->GetSweepPoints(sweep_id, with_arrays);
}

absl::StatusOr<std::vector<StoredPoint>> Coordinator::PointsPage(int64_t sweep_id,
                                                                 int64_t after_index,
                                                                 int max_points,
                                                                 int64_t max_bytes) {
  return store_->GetSweepPointsPage(sweep_id, after_index, max_points, max_bytes);
}

absl::StatusOr<StoredPoint> Coordinator::Point(int64_t sweep_id, int64_t index) {
  return store_->GetPoint(sweep_id, index);
}

std::vector<WorkerActivity> Coordinator::Workers() { return activity_.Workers(); }

absl::StatusOr<CoordinatorStats> Coordinator::Stats() {
  CoordinatorStats stats;
  absl::StatusOr<StoreStats> store = store_->Stats();
  if (!store.ok()) return store.status();
  stats.store = *store;
  stats.activity = activity_.Snapshot();
  stats.engine_version = std::string(engine::EngineVersion());
  return stats;
}

int64_t Coordinator::Subscribe(int64_t sweep_id, SweepListener listener) {
  absl::MutexLock lock(&listeners_mutex_);
  const int64_t handle = next_listener_++;
  watched_[sweep_id].listeners.emplace(handle, std::move(listener));
  sweep_of_.emplace(handle, sweep_id);
  return handle;
}

void Coordinator::Unsubscribe(int64_t handle) {
  absl::MutexLock lock(&listeners_mutex_);
  auto it = sweep_of_.find(handle);
  if (it == sweep_of_.end()) return;
  auto watched = watched_.find(it->second);
  watched->second.listeners.erase(handle);
  if (watched->second.listeners.empty()) watched_.erase(watched);
  sweep_of_.erase(it);
}

void Coordinator::Publish(int64_t sweep_id) {
  uint64_t read = 0;
  {
    absl::MutexLock lock(&listeners_mutex_);
    if (watched_.find(sweep_id) == watched_.end()) return;
    read = ++next_read_;
  }
  // Outside the lock: other sweeps' changes, and this one's listeners
  // (un)subscribing, do not wait on the store.
  const absl::StatusOr<SweepInfo> status = store_->GetSweep(sweep_id);
  absl::MutexLock lock(&listeners_mutex_);
  auto watched = watched_.find(sweep_id);
  // Read before a status already handed out: older, or no newer, than it.
  if (watched == watched_.end() || read < watched->second.delivered) return;
  watched->second.delivered = read;
  for (auto& [handle, listener] : watched->second.listeners) listener(status);
}

void Coordinator::PublishAll() {
  std::vector<int64_t> sweeps;
  {
    absl::MutexLock lock(&listeners_mutex_);
    for (const auto& [sweep_id, watched] : watched_) sweeps.push_back(sweep_id);
  }
  for (int64_t sweep_id : sweeps) Publish(sweep_id);
}

}  // namespace clpsweep::server
