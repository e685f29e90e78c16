// What a watched sweep's progress shows: its counts by point status, the
// rate and time left, and the bar or line that carries them.
#ifndef CLPSWEEP_CLIENT_PROGRESS_H_
#define CLPSWEEP_CLIENT_PROGRESS_H_

#include <cstdint>
#include <string>

#include "clpsweep/v1/clpsweep.pb.h"

namespace clpsweep::client {

// A sweep's points by what became of them. A point with a result is done
// whatever its status: OK, SINGULAR (the Jacobian lost rank), DIVERGED (a
// non-finite value), FAILED (an error, or the retry limit) or UNREACHABLE
// (a hole of a sweep that skips the circles its arm cannot reach, never
// run); the statuses are counted apart because only OK points carry metrics.
struct PointCounts {
  int64_t total = 0;
  int64_t done = 0;
  int64_t ok = 0;
  int64_t singular = 0;
  int64_t diverged = 0;
  int64_t failed = 0;
  int64_t unreachable = 0;
  int64_t cached = 0;  // done before the sweep was submitted
};
PointCounts CountsOf(const v1::SweepStatus& status);

// "167 OK, 1 SINGULAR, 0 DIVERGED, 0 FAILED": every status, zeros included,
// so that a reader sees what was looked for; then ", 4 UNREACHABLE" when a
// sweep that skips unreachable points has any.
std::string CountsText(const PointCounts& counts);

// "12.5/s ETA 8s" while a sweep runs, "12.5/s in 9.6s" once it has ended.
// `done` points of `total` are done, `done_at_start` of them when the watch
// began `elapsed` seconds ago. The rate counts only the points done while
// watched; before any is, or in the first 0.2 s, it is unknown: "-/s ETA ?"
// (and "in 9.6s" alone once ended), never a rate of 0 that would mean a
// stalled sweep.
std::string Pace(int64_t done_at_start, int64_t done, int64_t total, double elapsed, bool ended);

// The progress bar of a terminal, one line to be redrawn in place (it starts
// with "\r" and clears to the end of the line):
//   [######........................] 120/168 OK 119 SINGULAR 1  3.2/s ETA 15s  RUNNING
// Statuses other than OK appear once they have a point. At most `columns`
// wide where the terminal allows it (the bar shrinks, down to 10 cells).
std::string ProgressBar(const PointCounts& counts, const std::string& pace,
                        const std::string& state, int columns);

// The line a pipe or a log gets for each change:
//   sweep 3: RUNNING 120/168 points (119 OK, 1 SINGULAR, 0 DIVERGED, 0 FAILED; 4 cached) 3.2/s ETA 15s
std::string ProgressLine(int64_t sweep_id, const PointCounts& counts, const std::string& pace,
                         const std::string& state);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_PROGRESS_H_
