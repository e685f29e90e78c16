#include "client/boundaries.h"

#include <cmath>
#include <optional>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/queries.h"

namespace clpsweep::client {

absl::StatusOr<std::vector<Sample>> SamplesAlongR(ResultsSource& c, int64_t sweep_id, int robot,
                                                  const BoundaryQuery& query) {
  SurfaceQuery surface_query{query.metric, "r", "", query.joint, query.where};
  surface_query.where["robot"] = absl::StrCat("#", robot);
  absl::StatusOr<v1::Surface> surface = GetSurface(c, sweep_id, surface_query);
  if (!surface.ok()) return surface.status();
  if (surface->series_size() != 1) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the metric along r splits into ", surface->series_size(),
        " curves for this robot; fix the other axes with --where (e.g. --where rho=0.1)"));
  }
  const v1::Series& series = surface->series(0);
  std::vector<Sample> samples;
  for (int i = 0; i < series.x_size(); ++i) {
    const double r = series.x(i);
    if ((query.r_min >= 0 && r < query.r_min) || (query.r_max >= 0 && r > query.r_max)) continue;
    std::optional<double> value;
    if (series.done(i)) value = series.values(i);
    if (value && query.log) value = *value > 0 ? std::optional(std::log10(*value)) : std::nullopt;
    samples.push_back({r, value});
  }
  return samples;
}

absl::StatusOr<std::vector<RobotBoundary>> LocateBoundaries(ResultsSource& c, int64_t sweep_id,
                                                            const BoundaryQuery& query) {
  absl::StatusOr<std::vector<std::pair<int, int>>> robots = SweepRobots(c, sweep_id);
  if (!robots.ok()) return robots.status();
  std::vector<RobotBoundary> out;
  for (const auto& [robot, joints] : *robots) {
    absl::StatusOr<std::vector<Sample>> samples = SamplesAlongR(c, sweep_id, robot, query);
    if (!samples.ok()) return samples.status();
    out.push_back({robot, joints, LocateBoundary(*std::move(samples)), 0});
  }
  return out;
}

absl::StatusOr<std::vector<RobotBoundary>> RefineBoundaries(Connection& c, int64_t sweep_id,
                                                            const BoundaryQuery& query,
                                                            double tolerance, int max_rounds) {
  absl::StatusOr<std::vector<std::pair<int, int>>> robots = SweepRobots(c, sweep_id);
  if (!robots.ok()) return robots.status();
  absl::StatusOr<v1::SweepStatus> ended = WaitForSweep(c, sweep_id);
  if (!ended.ok()) return ended.status();
  std::vector<RobotBoundary> out;
  for (const auto& [robot, joints] : *robots) {
    absl::StatusOr<std::vector<Sample>> samples = SamplesAlongR(c, sweep_id, robot, query);
    if (!samples.ok()) return samples.status();
    const size_t initial = samples->size();
    size_t final_count = initial;
    auto evaluate =
        [&, robot = robot](const std::vector<double>& rs) -> absl::StatusOr<std::vector<Sample>> {
      v1::ExtendSweepRequest request;
      request.set_sweep_id(sweep_id);
      for (double r : rs) request.add_r(r);
      request.add_robot_indexes(robot);
      v1::ExtendSweepResponse response;
      grpc::Status extended = c.stub().ExtendSweep(c.Context().get(), request, &response);
      if (!extended.ok()) return CallError(extended, c.server());
      absl::StatusOr<v1::SweepStatus> done = WaitForSweep(c, sweep_id);
      if (!done.ok()) return done.status();
      absl::StatusOr<std::vector<Sample>> next = SamplesAlongR(c, sweep_id, robot, query);
      if (next.ok()) final_count = next->size();
      return next;
    };
    RobotBoundary boundary{robot, joints, RefineBoundary(*samples, tolerance, max_rounds, evaluate),
                           0};
    boundary.added = static_cast<int>(final_count - initial);
    if (!boundary.bracket.ok() && boundary.bracket.status().code() != absl::StatusCode::kNotFound) {
      return absl::Status(boundary.bracket.status().code(),
                          absl::StrCat(joints, "R: ", boundary.bracket.status().message()));
    }
    out.push_back(std::move(boundary));
  }
  return out;
}

std::string FormatBoundary(const RobotBoundary& b, const std::string& metric) {
  if (!b.bracket.ok()) return absl::StrFormat("%dR: %s", b.joints, b.bracket.status().message());
  return absl::StrFormat(
      "%dR: r_s = %.4f m, bracket [%.4f, %.4f] m (%s %.4g below, %.4g above, significance "
      "%.1f; %d points added)",
      b.joints, b.bracket->r_s, b.bracket->lo, b.bracket->hi, metric, b.bracket->left_mean,
      b.bracket->right_mean, b.bracket->significance, b.added);
}

}  // namespace clpsweep::client
