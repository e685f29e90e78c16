#include "server/coordinator.h"

#include <algorithm>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/version.h"
#include "proto/convert.h"
#include "server/result_check.h"

namespace clpsweep::server {
namespace {

// The most sweeps one ListSweeps returns, and leases one heartbeat renews:
// enough for any real caller, and a bound on one call's work.
constexpr int kMaxListLimit = 1000;
constexpr int kMaxLeasesPerHeartbeat = 16384;
// Engine versions are short names; a longer one is not repeated back.
constexpr size_t kMaxEngineVersionBytes = 64;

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

absl::StatusOr<SweepInfo> Coordinator::Submit(const v1::SweepSpec& spec) {
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec);
  if (!sweep.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("invalid sweep: ", sweep.status().message()));
  }
  absl::StatusOr<std::vector<engine::SweepPoint>> points =
      engine::ExpandSweep(*sweep, options_.limits);
  if (!points.ok()) return points.status();
  NewSweep created;
  created.name = spec.name();
  created.points = *std::move(points);
  created.points_per_job =
      sweep->points_per_job > 0 ? sweep->points_per_job : options_.default_points_per_job;
  if (!spec.SerializeToString(&created.spec)) {
    return absl::InternalError("cannot encode the sweep spec");
  }
  absl::StatusOr<SweepInfo> info = store_->CreateSweep(created, clock_->Now());
  if (info.ok()) Publish(info->id);
  return info;
}

absl::StatusOr<SweepInfo> Coordinator::Get(int64_t sweep_id) { return store_->GetSweep(sweep_id); }

absl::StatusOr<v1::SweepSpec> Coordinator::GetSpec(int64_t sweep_id) {
  absl::StatusOr<std::string> bytes = store_->GetSweepSpec(sweep_id);
  if (!bytes.ok()) return bytes.status();
  v1::SweepSpec spec;
  if (!spec.ParseFromString(*bytes)) {
    return absl::DataLossError(absl::StrCat("sweep ", sweep_id, ": its stored spec is corrupt"));
  }
  return spec;
}

absl::StatusOr<std::vector<SweepInfo>> Coordinator::List(int limit) {
  return store_->ListSweeps(limit > 0 ? std::min(limit, kMaxListLimit) : 100);
}

absl::StatusOr<SweepInfo> Coordinator::Cancel(int64_t sweep_id) {
  absl::StatusOr<SweepInfo> info = store_->CancelSweep(sweep_id, clock_->Now());
  if (info.ok()) Publish(sweep_id);
  return info;
}

absl::StatusOr<SweepInfo> Coordinator::Extend(const v1::ExtendSweepRequest& request,
                                              int64_t* added) {
  absl::StatusOr<v1::SweepSpec> spec = GetSpec(request.sweep_id());
  if (!spec.ok()) return spec.status();
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(*spec);
  if (!sweep.ok()) return sweep.status();
  absl::StatusOr<std::vector<StoredPoint>> existing =
      store_->GetSweepPoints(request.sweep_id(), false);
  if (!existing.ok()) return existing.status();
  int64_t next_index = 0;
  for (const StoredPoint& p : *existing) next_index = std::max(next_index, p.ref.index + 1);
  // The same expansion and checks as a submission, at the new r values.
  const std::vector<int> robots(request.robot_indexes().begin(), request.robot_indexes().end());
  const std::vector<double> r(request.r().begin(), request.r().end());
  if (!r.empty() && request.at_size() > 0) {
    return absl::InvalidArgumentError("give new r values or places (at), not both");
  }
  absl::StatusOr<std::vector<engine::SweepPoint>> points;
  if (request.at_size() > 0) {
    std::vector<engine::GridPlace> at;
    for (const v1::GridPlace& place : request.at()) {
      at.push_back({place.has_r() ? std::optional(place.r()) : std::nullopt,
                    place.has_rho() ? std::optional(place.rho()) : std::nullopt,
                    place.has_w0() ? std::optional(place.w0()) : std::nullopt,
                    place.has_dls_lambda() ? std::optional(place.dls_lambda()) : std::nullopt,
                    place.has_gp_gain() ? std::optional(place.gp_gain()) : std::nullopt,
                    place.has_link_scale() ? std::optional(place.link_scale()) : std::nullopt});
    }
    points = engine::ExpandSweepAt(*sweep, robots, at, next_index, options_.limits);
  } else {
    points = engine::ExpandSweepAtR(*sweep, robots, r, next_index, options_.limits);
  }
  if (!points.ok()) return points.status();
  if (static_cast<int64_t>(existing->size() + points->size()) > options_.limits.max_points) {
    return absl::InvalidArgumentError(
        absl::StrCat("the sweep would have ", existing->size() + points->size(),
                     " points, more than the limit of ", options_.limits.max_points));
  }
  const int64_t before = static_cast<int64_t>(existing->size());
  absl::StatusOr<SweepInfo> info = store_->AddPoints(request.sweep_id(), *points, clock_->Now());
  if (!info.ok()) return info.status();
  *added = info->points_total - before;
  Publish(request.sweep_id());
  return info;
}

absl::StatusOr<v1::LeaseJobsResponse> Coordinator::Lease(const v1::LeaseJobsRequest& request) {
  if (absl::Status s = CheckEngineVersion(request.engine_version(), "the worker runs"); !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckWorkerId(request.worker_id()); !s.ok()) return s;
  activity_.WorkerCall(request.worker_id());
  const int max_jobs = std::max(
      1, std::min(request.max_jobs() > 0 ? request.max_jobs() : 1, options_.max_jobs_per_lease));
  absl::StatusOr<std::vector<LeasedJob>> jobs =
      store_->LeaseJobs(request.worker_id(), max_jobs, std::max(0, request.max_points()),
                        clock_->Now(), options_.lease_ttl_s);
  if (!jobs.ok()) return jobs.status();
  activity_.JobsLeased(static_cast<int64_t>(jobs->size()));
  activity_.WorkerWork(request.worker_id(), static_cast<int64_t>(jobs->size()), 0);
  v1::LeaseJobsResponse response;
  response.set_lease_ttl_s(options_.lease_ttl_s);
  for (const LeasedJob& leased : *jobs) {
    v1::Job* job = response.add_jobs();
    job->set_job_id(leased.job_id);
    job->set_lease_token(leased.lease_token);
    job->set_sweep_id(leased.sweep_id);
    if (!job->mutable_spec()->ParseFromString(leased.spec)) {
      return absl::DataLossError(absl::StrCat("sweep ", leased.sweep_id, ": stored spec corrupt"));
    }
    for (const PointRef& ref : leased.points) {
      v1::PointJob* point = job->add_points();
      point->set_key(ref.key);
      v1::PointCoordinates* at = point->mutable_coordinates();
      at->set_index(ref.index);
      at->set_robot(ref.joints);
      at->set_resolver(wire::ResolverToProto(ref.resolver_kind));
      at->set_r(ref.r);
      at->set_rho(ref.rho);
      at->set_w0(ref.w0);
      at->set_robot_index(ref.robot);
      at->set_resolver_index(ref.resolver);
      if (ref.link_scale != 1) at->set_link_scale(ref.link_scale);
      if (ref.dls_lambda) at->set_dls_lambda(*ref.dls_lambda);
      if (ref.gp_gain) at->set_gp_gain(*ref.gp_gain);
    }
  }
  // Leasing may have requeued expired jobs, or stored their points FAILED,
  // which every sweep holding them sees.
  PublishAll();
  return response;
}

absl::StatusOr<v1::HeartbeatResponse> Coordinator::Heartbeat(const v1::HeartbeatRequest& request) {
  if (absl::Status s = CheckWorkerId(request.worker_id()); !s.ok()) return s;
  if (request.leases_size() > kMaxLeasesPerHeartbeat) {
    return absl::InvalidArgumentError(absl::StrCat("a heartbeat renews at most ",
                                                   kMaxLeasesPerHeartbeat, " leases, not ",
                                                   request.leases_size()));
  }
  activity_.WorkerCall(request.worker_id());
  std::vector<JobLease> leases;
  for (const v1::JobLease& lease : request.leases()) {
    leases.push_back({lease.job_id(), lease.lease_token()});
  }
  absl::StatusOr<std::vector<JobLease>> revoked =
      store_->Heartbeat(request.worker_id(), leases, clock_->Now(), options_.lease_ttl_s);
  if (!revoked.ok()) return revoked.status();
  v1::HeartbeatResponse response;
  for (const JobLease& lease : *revoked) {
    v1::JobLease* out = response.add_revoked();
    out->set_job_id(lease.job_id);
    out->set_lease_token(lease.lease_token);
  }
  return response;
}

absl::Status Coordinator::Complete(const v1::CompleteJobRequest& request) {
  if (absl::Status s = CheckWorkerId(request.worker_id()); !s.ok()) return s;
  activity_.WorkerCall(request.worker_id());
  absl::Status status = CompleteJob(request);
  if (status.code() == absl::StatusCode::kDataLoss ||
      status.code() == absl::StatusCode::kInternal) {
    // The store itself cannot take these results (a corrupt page, a broken
    // constraint): retrying the upload would meet the same error forever.
    // The job fails with the reason, as if its worker had, and runs again
    // while it has attempts left. (UNAVAILABLE, a full disk or a busy file,
    // passes: the worker's retry succeeds once it clears.)
    const std::string reason =
        absl::StrCat("the coordinator could not store the results: ", status.message());
    absl::Status failed =
        store_->FailJob(request.job_id(), request.lease_token(), request.worker_id(), reason,
                        /*release=*/false, clock_->Now());
    if (failed.ok()) {
      PublishAll();
      status = absl::FailedPreconditionError(
          absl::StrCat("job ", request.job_id(), " failed: ", reason));
    }
  }
  if (status.ok()) {
    activity_.ResultsIngested(request.results_size());
    activity_.WorkerWork(request.worker_id(), 0, request.results_size());
    // Results are stored by point: every sweep holding one of these points
    // may have moved, not only the job's.
    PublishAll();
  } else if (status.code() == absl::StatusCode::kFailedPrecondition ||
             status.code() == absl::StatusCode::kInvalidArgument) {
    activity_.ResultsRefused(request.results_size());
  }
  return status;
}

absl::Status Coordinator::CompleteJob(const v1::CompleteJobRequest& request) {
  if (absl::Status s = CheckEngineVersion(request.engine_version(), "results from"); !s.ok()) {
    return s;
  }
  // The job's points, to hold each result against (the store checks the
  // lease and the keys again, atomically with the write; a job's points
  // never change, so what is read here stays true).
  absl::StatusOr<LeasedJob> job = store_->GetJob(request.job_id());
  if (!job.ok()) return job.status();
  v1::SweepSpec spec;
  if (!spec.ParseFromString(job->spec)) {
    return absl::DataLossError(absl::StrCat("sweep ", job->sweep_id, ": stored spec corrupt"));
  }
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec);
  if (!sweep.ok()) return absl::DataLossError(sweep.status().message());
  std::map<std::string, const PointRef*> points;
  for (const PointRef& ref : job->points) points.emplace(ref.key, &ref);

  std::vector<KeyedResult> results;
  results.reserve(request.results_size());
  for (const v1::PointResult& result : request.results()) {
    // Keys are hex SHA-256s; anything longer is not one, and is not echoed.
    if (absl::Status s = wire::CheckLength("a result's key", result.key(), 64); !s.ok()) return s;
    if (absl::Status s = CheckEngineVersion(result.engine_version(),
                                            absl::StrCat("point ", result.key(), " computed by"));
        !s.ok()) {
      return s;
    }
    auto point = points.find(result.key());
    if (point == points.end()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "job ", request.job_id(), ": result for point ", result.key(), ", not one of the job's"));
    }
    absl::StatusOr<engine::PointResult> domain = wire::PointResultFromProto(result);
    if (!domain.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("point ", result.key(), ": ", domain.status().message()));
    }
    const PointRef& ref = *point->second;
    if (ref.robot < 0 || ref.robot >= static_cast<int>(sweep->robots.size()) || ref.resolver < 0 ||
        ref.resolver >= static_cast<int>(sweep->resolvers.size())) {
      return absl::DataLossError(absl::StrCat("point ", ref.key, ": outside its sweep's grid"));
    }
    const engine::PointSpec point_spec =
        engine::SweepPointSpec(*sweep, ref.robot, ref.resolver, ref.Place());
    if (absl::Status s = CheckResultFitsPoint(point_spec, *domain); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat("point ", ref.key, ": ", s.message()));
    }
    results.push_back({result.key(), *std::move(domain)});
  }
  return store_->CompleteJob(request.job_id(), request.lease_token(), request.worker_id(), results,
                             clock_->Now());
}

absl::Status Coordinator::Fail(const v1::FailJobRequest& request) {
  if (absl::Status s = CheckWorkerId(request.worker_id()); !s.ok()) return s;
  if (absl::Status s = wire::CheckLength("error", request.error(), wire::kMaxErrorBytes); !s.ok()) {
    return s;
  }
  activity_.WorkerCall(request.worker_id());
  absl::Status status =
      store_->FailJob(request.job_id(), request.lease_token(), request.worker_id(), request.error(),
                      request.release(), clock_->Now());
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
