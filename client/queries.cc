#include "client/queries.h"

#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/figures.h"
#include "client/formats.h"
#include "client/interrupt.h"
#include "client/progress.h"

namespace clpsweep::client {

absl::StatusOr<v1::SweepStatus> GetStatus(ResultsSource& c, int64_t sweep_id,
                                          v1::SweepSpec* spec) {
  v1::GetSweepRequest request;
  request.set_sweep_id(sweep_id);
  v1::GetSweepResponse response;
  if (absl::Status s = c.GetSweep(request, &response); !s.ok()) return s;
  if (spec != nullptr) *spec = response.spec();
  return response.status();
}

absl::StatusOr<std::vector<std::pair<int, int>>> SweepRobots(ResultsSource& c, int64_t sweep_id) {
  v1::SweepSpec spec;
  absl::StatusOr<v1::SweepStatus> status = GetStatus(c, sweep_id, &spec);
  if (!status.ok()) return status.status();
  std::vector<std::pair<int, int>> robots;
  for (int i = 0; i < spec.robots_size(); ++i) {
    const v1::Robot& robot = spec.robots(i);
    robots.push_back({i, robot.links_size() > 0 ? robot.links_size() : robot.joints()});
  }
  return robots;
}

absl::StatusOr<v1::Surface> GetSurface(ResultsSource& c, int64_t sweep_id,
                                       const SurfaceQuery& query) {
  v1::GetSurfaceResponse response;
  if (absl::Status s = c.GetSurface(SurfaceRequest(sweep_id, query), &response); !s.ok()) return s;
  return response.surface();
}

absl::StatusOr<std::vector<v1::FitRow>> GetFitTable(ResultsSource& c, int64_t sweep_id) {
  v1::GetFitTableRequest request;
  request.set_sweep_id(sweep_id);
  v1::GetFitTableResponse response;
  if (absl::Status s = c.GetFitTable(request, &response); !s.ok()) return s;
  return std::vector<v1::FitRow>(response.rows().begin(), response.rows().end());
}

absl::StatusOr<std::vector<ExportedPoint>> ExportAll(ResultsSource& c, int64_t sweep_id) {
  v1::ExportSweepRequest request;
  request.set_sweep_id(sweep_id);
  std::vector<ExportedPoint> points;
  absl::Status s = c.ExportSweep(request, [&](const v1::ExportSweepResponse& response) {
    points.emplace_back(response.coordinates(), response.result());
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return points;
}

absl::StatusOr<v1::SweepStatus> WaitForSweep(
    Connection& c, int64_t sweep_id, const std::function<void(const v1::SweepStatus&)>& on_status) {
  v1::WatchSweepRequest request;
  request.set_sweep_id(sweep_id);
  auto context = c.Context(/*streaming=*/true);
  auto reader = c.stub().WatchSweep(context.get(), request);
  v1::WatchSweepResponse response;
  while (reader->Read(&response)) {
    if (on_status) on_status(response.status());
    if (Final(response.status().state())) {
      context->TryCancel();
      reader->Finish();
      return response.status();
    }
  }
  grpc::Status status = reader->Finish();
  return CallError(
      status.ok() ? grpc::Status(grpc::StatusCode::UNAVAILABLE, "the watch ended before the sweep")
                  : status,
      c.server());
}

namespace {

// The width of the terminal on stdout, 80 where it does not say.
int TerminalColumns() {
  winsize size{};
  if (ioctl(STDOUT_FILENO, TIOCGWINSZ, &size) == 0 && size.ws_col > 0) return size.ws_col;
  return 80;
}

}  // namespace

absl::StatusOr<v1::SweepStatus> Watch(Connection& c, int64_t id, std::ostream& out, bool tty) {
  const auto start = std::chrono::steady_clock::now();
  int64_t first_done = -1;
  int64_t printed_done = -1;
  v1::SweepState printed_state = v1::SWEEP_STATE_UNSPECIFIED;
  absl::StatusOr<v1::SweepStatus> ended = WaitForSweep(c, id, [&](const v1::SweepStatus& last) {
    if (first_done < 0) first_done = last.points_done();
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const std::string pace =
        Pace(first_done, last.points_done(), last.points_total(), elapsed, Final(last.state()));
    NoteProgress(last.points_done(), last.points_total());
    if (tty) {
      out << ProgressBar(CountsOf(last), pace, StateName(last.state()), TerminalColumns())
          << std::flush;
      NoteBarShown(true);
    } else if (last.points_done() != printed_done || last.state() != printed_state) {
      printed_done = last.points_done();
      printed_state = last.state();
      out << ProgressLine(id, CountsOf(last), pace, StateName(last.state())) << "\n"
          << std::flush;
    }
  });
  if (tty) out << "\n";
  NoteBarShown(false);
  return ended;
}

absl::StatusOr<std::map<std::string, std::string>> ParseWhere(
    const std::vector<std::string>& filters) {
  std::map<std::string, std::string> where;
  for (const std::string& w : filters) {
    std::vector<std::string> parts = absl::StrSplit(w, absl::MaxSplits('=', 1));
    if (parts.size() != 2 || parts[0].empty() || parts[1].empty()) {
      return absl::InvalidArgumentError(absl::StrCat("--where needs AXIS=VALUE, got '", w, "'"));
    }
    // Robots are named as everywhere else: "3R" is the arms of 3 joints.
    where[parts[0]] = parts[0] == "robot" ? RobotFilter(parts[1]) : parts[1];
  }
  return where;
}

}  // namespace clpsweep::client
