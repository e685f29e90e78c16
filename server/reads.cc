#include "server/reads.h"

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "engine/version.h"
#include "proto/convert.h"
#include "server/surface.h"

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
  out->set_points_unreachable(info.points_unreachable);
  out->set_points_cached(info.points_cached);
  out->set_points_to_write(info.points_to_write);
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

void CoordinatesToProto(const PointRef& ref, v1::PointCoordinates* at) {
  at->set_index(ref.index);
  at->set_robot(ref.joints);
  at->set_resolver(wire::ResolverToProto(ref.resolver_kind));
  at->set_r(ref.r);
  at->set_rho(ref.rho);
  at->set_w0(ref.w0);
  at->set_robot_index(ref.robot_index);
  at->set_resolver_index(ref.resolver);
  if (ref.link_scale != 1) at->set_link_scale(ref.link_scale);
  if (ref.dls_lambda) at->set_dls_lambda(*ref.dls_lambda);
  if (ref.gp_gain) at->set_gp_gain(*ref.gp_gain);
}

void PointToProto(const StoredPoint& point, v1::PointCoordinates* at, v1::PointResult* result) {
  CoordinatesToProto(point.ref, at);
  result->set_key(point.ref.key);
  if (point.result) {
    wire::PointResultToProto(*point.result, result);
    result->set_engine_version(std::string(engine::EngineVersion()));
  } else {
    result->set_status(v1::POINT_STATUS_PENDING);
  }
}

absl::StatusOr<v1::SweepSpec> ReadSweepSpec(Store& store, int64_t sweep_id) {
  absl::StatusOr<std::string> bytes = store.GetSweepSpec(sweep_id);
  if (!bytes.ok()) return bytes.status();
  v1::SweepSpec spec;
  if (!spec.ParseFromString(*bytes)) {
    return absl::DataLossError(absl::StrCat("sweep ", sweep_id, ": its stored spec is corrupt"));
  }
  return spec;
}

int ListLimit(int requested) { return requested > 0 ? std::min(requested, 1000) : 100; }

absl::Status ReadSweep(Store& store, const v1::GetSweepRequest& request,
                       v1::GetSweepResponse* response) {
  absl::StatusOr<SweepInfo> info = store.GetSweep(request.sweep_id());
  if (!info.ok()) return info.status();
  absl::StatusOr<v1::SweepSpec> spec = ReadSweepSpec(store, request.sweep_id());
  if (!spec.ok()) return spec.status();
  InfoToProto(*info, response->mutable_status());
  *response->mutable_spec() = *std::move(spec);
  return absl::OkStatus();
}

absl::Status ReadSweeps(Store& store, const v1::ListSweepsRequest& request,
                        v1::ListSweepsResponse* response) {
  absl::StatusOr<std::vector<SweepInfo>> sweeps = store.ListSweeps(ListLimit(request.limit()));
  if (!sweeps.ok()) return sweeps.status();
  for (const SweepInfo& info : *sweeps) InfoToProto(info, response->add_sweeps());
  return absl::OkStatus();
}

absl::StatusOr<SurfaceRead> ReadSurfaceOver(Store& store, const v1::GetSurfaceRequest& request) {
  // A request that is wrong whatever the points is refused before any is
  // read (no points give no series, and every check of the request alone).
  if (absl::StatusOr<v1::Surface> empty = BuildSurface({}, request); !empty.ok()) {
    return empty.status();
  }
  const bool arrays = request.metric() == "spectrum";
  // The points the filters leave, by their place; the whole sweep only when
  // no point is left, for the error (or the empty surface) that gives.
  SurfaceRead read;
  read.axes.emplace();
  absl::StatusOr<std::vector<StoredPoint>> points = store.GetSweepPointsAt(
      request.sweep_id(),
      [&](const SweepAxes& of_sweep) { return SurfaceSelection(request, of_sweep); }, arrays,
      &*read.axes);
  if (!points.ok()) return points.status();
  read.points = *std::move(points);
  absl::StatusOr<v1::Surface> surface = absl::NotFoundError("no point selected");
  if (!read.points.empty()) {
    surface = BuildSurface(read.points, request, *read.axes, &read.cell_points);
  }
  if (absl::IsNotFound(surface.status()) || (surface.ok() && surface->series_size() == 0)) {
    points = store.GetSweepPoints(request.sweep_id(), arrays);
    if (!points.ok()) return points.status();
    read.points = *std::move(points);
    read.axes.reset();
    surface = BuildSurface(read.points, request, &read.cell_points);
  }
  if (!surface.ok()) return surface.status();
  read.surface = *std::move(surface);
  return read;
}

absl::StatusOr<v1::Surface> SurfaceOverRead(const SurfaceRead& read,
                                            const v1::GetSurfaceRequest& request) {
  return read.axes ? BuildSurface(read.points, request, *read.axes)
                   : BuildSurface(read.points, request);
}

absl::StatusOr<SweepAxes> ReadSweepAxes(Store& store, int64_t sweep_id) {
  // The points at no r value: the axes alone.
  SweepAxes axes;
  absl::StatusOr<std::vector<StoredPoint>> none = store.GetSweepPointsAt(
      sweep_id,
      [](const SweepAxes&) {
        PointSelection nothing;
        nothing.r.emplace();
        return nothing;
      },
      /*with_arrays=*/false, &axes);
  if (!none.ok()) return none.status();
  return axes;
}

absl::Status ReadSurface(Store& store, const v1::GetSurfaceRequest& request,
                         v1::GetSurfaceResponse* response) {
  absl::StatusOr<SurfaceRead> read = ReadSurfaceOver(store, request);
  if (!read.ok()) return read.status();
  *response->mutable_surface() = std::move(read->surface);
  return absl::OkStatus();
}

absl::Status ReadFitTable(Store& store, const v1::GetFitTableRequest& request,
                          v1::GetFitTableResponse* response) {
  absl::StatusOr<v1::SweepSpec> spec = ReadSweepSpec(store, request.sweep_id());
  if (!spec.ok()) return spec.status();
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(*spec);
  if (!sweep.ok()) return sweep.status();
  absl::StatusOr<std::vector<StoredPoint>> points =
      store.GetSweepPoints(request.sweep_id(), /*with_arrays=*/true);
  if (!points.ok()) return points.status();
  absl::StatusOr<std::vector<v1::FitRow>> rows =
      BuildFitTable(*points, {sweep->dc_scale, sweep->cycles, sweep->dt});
  if (!rows.ok()) return rows.status();
  for (v1::FitRow& row : *rows) *response->add_rows() = std::move(row);
  return absl::OkStatus();
}

absl::Status ReadPoint(Store& store, const v1::GetPointRequest& request,
                       v1::GetPointResponse* response) {
  absl::StatusOr<StoredPoint> point = store.GetPoint(request.sweep_id(), request.index());
  if (!point.ok()) return point.status();
  PointToProto(*point, response->mutable_coordinates(), response->mutable_result());
  return absl::OkStatus();
}

absl::Status ReadExport(Store& store, const v1::ExportSweepRequest& request,
                        const std::function<absl::Status(const v1::ExportSweepResponse&)>& each) {
  int64_t after = -1;
  v1::ExportSweepResponse message;
  while (true) {
    absl::StatusOr<std::vector<StoredPoint>> page =
        store.GetSweepPointsPage(request.sweep_id(), after, kExportPagePoints, kExportPageBytes);
    if (!page.ok()) return page.status();
    if (page->empty()) return absl::OkStatus();
    for (const StoredPoint& point : *page) {
      message.Clear();
      PointToProto(point, message.mutable_coordinates(), message.mutable_result());
      if (absl::Status s = each(message); !s.ok()) return s;
      after = point.ref.index;
    }
  }
}

}  // namespace clpsweep::server
