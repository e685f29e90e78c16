#include "client/progress.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace clpsweep::client {

PointCounts CountsOf(const v1::SweepStatus& status) {
  PointCounts c;
  c.total = status.points_total();
  c.done = status.points_done();
  c.singular = status.points_singular();
  c.diverged = status.points_diverged();
  c.failed = status.points_failed();
  c.unreachable = status.points_unreachable();
  c.cached = status.points_cached();
  c.ok = std::max<int64_t>(0, c.done - c.singular - c.diverged - c.failed - c.unreachable);
  return c;
}

std::string CountsText(const PointCounts& c) {
  std::string text = absl::StrFormat("%d OK, %d SINGULAR, %d DIVERGED, %d FAILED", c.ok,
                                     c.singular, c.diverged, c.failed);
  if (c.unreachable > 0) absl::StrAppend(&text, ", ", c.unreachable, " UNREACHABLE");
  return text;
}

std::string Pace(int64_t done_at_start, int64_t done, int64_t total, double elapsed, bool ended) {
  const int64_t watched = done - done_at_start;
  const bool known = watched > 0 && elapsed > 0.2;
  const double rate = known ? static_cast<double>(watched) / elapsed : 0;
  if (ended) {
    return known ? absl::StrFormat("%.1f/s in %.1fs", rate, elapsed)
                 : absl::StrFormat("in %.1fs", elapsed);
  }
  if (!known) return "-/s ETA ?";
  const double left = static_cast<double>(std::max<int64_t>(0, total - done)) / rate;
  return absl::StrFormat("%.1f/s ETA %.0fs", rate, std::ceil(left));
}

std::string ProgressBar(const PointCounts& c, const std::string& pace, const std::string& state,
                        int columns) {
  std::string counts = absl::StrFormat("%d/%d OK %d", c.done, c.total, c.ok);
  if (c.singular > 0) absl::StrAppend(&counts, " SINGULAR ", c.singular);
  if (c.diverged > 0) absl::StrAppend(&counts, " DIVERGED ", c.diverged);
  if (c.failed > 0) absl::StrAppend(&counts, " FAILED ", c.failed);
  if (c.unreachable > 0) absl::StrAppend(&counts, " UNREACHABLE ", c.unreachable);
  const std::string tail = absl::StrCat(" ", counts, "  ", pace, "  ", state);
  // Two for the brackets, one spare so that the cursor never wraps.
  const int room = columns - static_cast<int>(tail.size()) - 3;
  const int width = std::clamp(room, 10, 30);
  const double fraction =
      c.total > 0 ? std::clamp(static_cast<double>(c.done) / c.total, 0.0, 1.0) : 0.0;
  const int filled = static_cast<int>(fraction * width);
  return absl::StrCat("\r[", std::string(filled, '#'), std::string(width - filled, '.'), "]",
                      tail, "\033[K");
}

std::string ProgressLine(int64_t sweep_id, const PointCounts& c, const std::string& pace,
                         const std::string& state) {
  return absl::StrFormat("sweep %d: %s %d/%d points (%s; %d cached) %s", sweep_id, state, c.done,
                         c.total, CountsText(c), c.cached, pace);
}

}  // namespace clpsweep::client
