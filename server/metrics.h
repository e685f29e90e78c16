// What operators watch on a running coordinator: the store's job counts plus
// the activity seen since the process started (results ingested, results
// refused, workers seen), with a rate over a sliding window. One snapshot
// feeds both the Prometheus text served over HTTP and the GetStats RPC
// behind `clpsweep stats`, so the two always agree.
//
// Thread safety: every method of Activity may be called from any thread.
#ifndef CLPSWEEP_SERVER_METRICS_H_
#define CLPSWEEP_SERVER_METRICS_H_

#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "server/clock.h"
#include "server/store.h"

namespace clpsweep::server {

// The coordinator's activity since it started, over a window of the last
// `window_s` seconds.
struct ActivitySnapshot {
  double started_at = 0;  // Unix seconds
  double uptime_s = 0;
  double window_s = 0;           // the window of the two rates and of workers_active
  int64_t results_ingested = 0;  // results accepted (a late or duplicate one is not)
  int64_t results_refused = 0;   // results of completions refused (stale lease, bad result)
  int64_t jobs_leased = 0;       // jobs handed out
  double results_per_s = 0;      // ingested over the window (or the uptime, if shorter)
  double jobs_per_s = 0;         // leased over the window (or the uptime, if shorter)
  int64_t workers_active = 0;    // distinct worker ids with a call within the window
  int64_t workers_seen = 0;      // distinct worker ids since start (one quiet for
                                 // a day counts again when it comes back)
};

// One worker as the coordinator has seen it (for the dashboard's workers
// page): the time of its last call of any kind, and what it leased and
// delivered since the coordinator started.
struct WorkerActivity {
  std::string worker_id;
  double last_call_at = 0;    // Unix seconds
  int64_t jobs_leased = 0;    // since the coordinator started
  int64_t results = 0;        // results accepted from it since then
  double results_per_s = 0;   // accepted over the window (or the uptime, if shorter)
};

class Activity {
 public:
  // REQUIRES: clock outlives this object; window_s > 0.
  explicit Activity(Clock* clock, double window_s = 60);

  void WorkerCall(const std::string& worker_id);
  void JobsLeased(int64_t jobs);
  void ResultsIngested(int64_t results);
  void ResultsRefused(int64_t results);
  // Credits one worker with jobs leased or results accepted (beside the
  // totals above, which JobsLeased and ResultsIngested keep).
  void WorkerWork(const std::string& worker_id, int64_t jobs_leased, int64_t results);

  ActivitySnapshot Snapshot();
  // Every worker with a call in the last day, most recent call first.
  std::vector<WorkerActivity> Workers();

 private:
  // Counts per whole second of the clock, oldest first, inside the window.
  struct Second {
    int64_t at = 0;
    int64_t results = 0;
    int64_t jobs = 0;
  };
  void Count(int64_t results, int64_t jobs);  // ingested, leased
  Second& Current(double now);                // REQUIRES: mutex_ held
  void Trim(double now);                      // REQUIRES: mutex_ held

  Clock* const clock_;
  const double window_s_;
  const double started_at_;
  std::mutex mutex_;
  std::deque<Second> seconds_;
  std::map<std::string, double> last_call_;  // worker id -> time of its last call
  struct Work {
    int64_t jobs = 0, results = 0;
    std::deque<std::pair<int64_t, int64_t>> seconds;  // (second, results) inside the window
  };
  std::map<std::string, Work> work_;  // pruned with last_call_
  int64_t results_ingested_ = 0, results_refused_ = 0, jobs_leased_ = 0, workers_seen_ = 0;
};

// Everything the coordinator reports at one moment.
struct CoordinatorStats {
  StoreStats store;
  ActivitySnapshot activity;
  std::string engine_version;
};

// The Prometheus text exposition format (version 0.0.4) of `stats`.
std::string RenderPrometheus(const CoordinatorStats& stats);

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_METRICS_H_
