// The rate and time left that a watched sweep's progress line shows.
#ifndef CLPSWEEP_CLIENT_PROGRESS_H_
#define CLPSWEEP_CLIENT_PROGRESS_H_

#include <cstdint>
#include <string>

namespace clpsweep::client {

// "12.5/s ETA 8s" while a sweep runs, "12.5/s in 9.6s" once it has ended.
// `done` points of `total` are done, `done_at_start` of them when the watch
// began `elapsed` seconds ago. The rate counts only the points done while
// watched; before any is, or in the first 0.2 s, it is unknown: "-/s ETA ?"
// (and "in 9.6s" alone once ended), never a rate of 0 that would mean a
// stalled sweep.
std::string Pace(int64_t done_at_start, int64_t done, int64_t total, double elapsed, bool ended);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_PROGRESS_H_
