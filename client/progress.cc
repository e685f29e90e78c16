#include "client/progress.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"

namespace clpsweep::client {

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

}  // namespace clpsweep::client
