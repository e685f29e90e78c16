#include "server/reads.h"

#include <string>

#include "engine/version.h"
#include "proto/convert.h"

namespace clpsweep::server {

void StatsToProto(const CoordinatorStats& stats, v1::GetStatsResponse* out) {
  out->set_jobs_queued(stats.store.jobs_queued);
  out->set_jobs_leased(stats.store.jobs_leased);
  out->set_jobs_done(stats.store.jobs_done);
  out->set_jobs_failed(stats.store.jobs_failed);
  out->set_leases_expired(stats.store.leases_expired);
  out->set_results_stored(stats.store.results);
  const ActivitySnapshot& a = stats.activity;
  out->set_results_ingested(a.results_ingested);
  out->set_results_refused(a.results_refused);
  out->set_jobs_leased_total(a.jobs_leased);
  out->set_workers_seen(a.workers_seen);
  out->set_results_per_s(a.results_per_s);
  out->set_jobs_per_s(a.jobs_per_s);
  out->set_workers_active(a.workers_active);
  out->set_window_s(a.window_s);
  out->set_started_at(a.started_at);
  out->set_uptime_s(a.uptime_s);
  out->set_engine_version(stats.engine_version);
}

v1::SweepState StateToProto(SweepState state) {
  switch (state) {
    case SweepState::kPending:
      return v1::SWEEP_STATE_PENDING;
    case SweepState::kRunning:
      return v1::SWEEP_STATE_RUNNING;
    case SweepState::kDone:
      return v1::SWEEP_STATE_DONE;
    case SweepState::kCancelled:
      return v1::SWEEP_STATE_CANCELLED;
    case SweepState::kFailed:
      return v1::SWEEP_STATE_FAILED;
  }
  return v1::SWEEP_STATE_UNSPECIFIED;
}

void InfoToProto(const SweepInfo& info, v1::SweepStatus* out) {
  out->set_sweep_id(info.id);
  out->set_name(info.name);
  out->set_state(StateToProto(info.state));
  out->set_points_total(info.points_total);
  out->set_points_done(info.points_done);
  out->set_points_failed(info.points_failed);
  out->set_points_singular(info.points_singular);
  out->set_points_diverged(info.points_diverged);
  out->set_points_cached(info.points_cached);
  out->set_jobs_total(info.jobs_total);
  out->set_jobs_done(info.jobs_done);
  out->set_jobs_cancelled(info.jobs_cancelled);
  out->set_created_at(info.created_at);
  out->set_updated_at(info.updated_at);
}

bool IsFinal(SweepState state) {
  return state == SweepState::kDone || state == SweepState::kCancelled ||
         state == SweepState::kFailed;
}

void PointToProto(const StoredPoint& point, v1::PointCoordinates* at, v1::PointResult* result) {
  at->set_index(point.ref.index);
  at->set_robot(point.ref.joints);
  at->set_resolver(wire::ResolverToProto(point.ref.resolver_kind));
  at->set_r(point.ref.r);
  at->set_rho(point.ref.rho);
  at->set_w0(point.ref.w0);
  at->set_robot_index(point.ref.robot);
  at->set_resolver_index(point.ref.resolver);
  if (point.ref.link_scale != 1) at->set_link_scale(point.ref.link_scale);
  if (point.ref.dls_lambda) at->set_dls_lambda(*point.ref.dls_lambda);
  if (point.ref.gp_gain) at->set_gp_gain(*point.ref.gp_gain);
  result->set_key(point.ref.key);
  if (point.result) {
    wire::PointResultToProto(*point.result, result);
    result->set_engine_version(std::string(engine::EngineVersion()));
  } else {
    result->set_status(v1::POINT_STATUS_PENDING);
  }
}

}  // namespace clpsweep::server
