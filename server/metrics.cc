#include "server/metrics.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "common/number.h"

namespace clpsweep::server {

Activity::Activity(Clock* clock, double window_s)
    : clock_(clock), window_s_(window_s), started_at_(clock->Now()) {}

Activity::Second& Activity::Current(double now) {
  const auto at = static_cast<int64_t>(std::floor(now));
  if (seconds_.empty() || seconds_.back().at < at) seconds_.push_back({at, 0, 0});
  return seconds_.back();
}

void Activity::Trim(double now) {
  const double oldest = now - window_s_;
  while (!seconds_.empty() && static_cast<double>(seconds_.front().at) + 1 <= oldest) {
    seconds_.pop_front();
  }
}

void Activity::WorkerCall(const std::string& worker_id) {
  const double now = clock_->Now();
  std::lock_guard<std::mutex> lock(mutex_);
  auto [it, inserted] = last_call_.try_emplace(worker_id, now);
  it->second = now;
  if (inserted) ++workers_seen_;
  // Bounds the map on a coordinator that outlives many generations of
  // workers (every Slurm job names its worker anew): ids quiet for a day
  // are forgotten, and count again if they come back.
  if (inserted && last_call_.size() % 1024 == 0) {
    std::erase_if(last_call_, [&](const auto& entry) { return entry.second < now - 86400; });
    std::erase_if(work_, [&](const auto& entry) { return !last_call_.contains(entry.first); });
  }
}

void Activity::Count(int64_t results, int64_t jobs) {
  const double now = clock_->Now();
  std::lock_guard<std::mutex> lock(mutex_);
  results_ingested_ += results;
  jobs_leased_ += jobs;
  Second& second = Current(now);
  second.results += results;
  second.jobs += jobs;
  Trim(now);
}

void Activity::JobsLeased(int64_t jobs) { Count(0, jobs); }

void Activity::ResultsIngested(int64_t results) { Count(results, 0); }

void Activity::ResultsRefused(int64_t results) {
  std::lock_guard<std::mutex> lock(mutex_);
  results_refused_ += results;
}

void Activity::WorkerWork(const std::string& worker_id, int64_t jobs_leased, int64_t results) {
  const double now = clock_->Now();
  const auto second = static_cast<int64_t>(std::floor(now));
  std::lock_guard<std::mutex> lock(mutex_);
  Work& work = work_[worker_id];
  work.jobs += jobs_leased;
  work.results += results;
  if (results == 0) return;
  if (work.seconds.empty() || work.seconds.back().first < second) {
    work.seconds.push_back({second, 0});
  }
  work.seconds.back().second += results;
  while (!work.seconds.empty() &&
         static_cast<double>(work.seconds.front().first) + 1 <= now - window_s_) {
    work.seconds.pop_front();
  }
}

std::vector<WorkerActivity> Activity::Workers() {
  const double now = clock_->Now();
  std::lock_guard<std::mutex> lock(mutex_);
  const double span = std::clamp(now - started_at_, 1.0, window_s_);
  std::vector<WorkerActivity> out;
  for (const auto& [id, last] : last_call_) {
    if (last < now - 86400) continue;
    WorkerActivity w{.worker_id = id, .last_call_at = last};
    if (auto it = work_.find(id); it != work_.end()) {
      w.jobs_leased = it->second.jobs;
      w.results = it->second.results;
      int64_t recent = 0;
      for (const auto& [at, n] : it->second.seconds) {
        if (static_cast<double>(at) + 1 > now - window_s_) recent += n;
      }
      w.results_per_s = static_cast<double>(recent) / span;
    }
    out.push_back(std::move(w));
  }
  std::sort(out.begin(), out.end(), [](const WorkerActivity& a, const WorkerActivity& b) {
    return a.last_call_at != b.last_call_at ? a.last_call_at > b.last_call_at
                                            : a.worker_id < b.worker_id;
  });
  return out;
}

ActivitySnapshot Activity::Snapshot() {
  const double now = clock_->Now();
  std::lock_guard<std::mutex> lock(mutex_);
  Trim(now);
  ActivitySnapshot s;
  s.started_at = started_at_;
  s.uptime_s = std::max(0.0, now - started_at_);
  s.window_s = window_s_;
  s.results_ingested = results_ingested_;
  s.results_refused = results_refused_;
  s.jobs_leased = jobs_leased_;
  int64_t results = 0, jobs = 0;
  for (const Second& second : seconds_) {
    if (static_cast<double>(second.at) + 1 > now - window_s_) {
      results += second.results;
      jobs += second.jobs;
    }
  }
  // Over the uptime while the process is younger than the window, so a
  // fresh coordinator does not report a rate diluted by time it did not run.
  const double span = std::clamp(s.uptime_s, 1.0, window_s_);
  s.results_per_s = static_cast<double>(results) / span;
  s.jobs_per_s = static_cast<double>(jobs) / span;
  s.workers_seen = workers_seen_;
  s.workers_active = std::count_if(last_call_.begin(), last_call_.end(), [&](const auto& entry) {
    return entry.second > now - window_s_;
  });
  return s;
}

namespace {

// One metric family: HELP, TYPE and its samples.
class Exposition {
 public:
  void Family(absl::string_view name, absl::string_view type, absl::string_view help) {
    absl::StrAppend(&text_, "# HELP ", name, " ", help, "\n# TYPE ", name, " ", type, "\n");
  }
  void Sample(absl::string_view name, double value, absl::string_view labels = "") {
    absl::StrAppend(&text_, name, labels.empty() ? "" : "{", labels, labels.empty() ? "" : "}", " ",
                    Number(value), "\n");
  }
  std::string Take() { return std::move(text_); }

 private:
  static std::string Number(double value) {
    if (std::isnan(value)) return "NaN";
    if (std::isinf(value)) return value > 0 ? "+Inf" : "-Inf";
    if (value == std::floor(value) && std::fabs(value) < 1e15) {
      return absl::StrCat(static_cast<int64_t>(value));
    }
    return RoundTrip(value);
  }
  std::string text_;
};

std::string LabelValue(absl::string_view value) {
  return absl::StrReplaceAll(value, {{"\\", "\\\\"}, {"\"", "\\\""}, {"\n", "\\n"}});
}

}  // namespace

std::string RenderPrometheus(const CoordinatorStats& stats) {
  const StoreStats& store = stats.store;
  const ActivitySnapshot& activity = stats.activity;
  Exposition out;
  out.Family("clpsweep_build_info", "gauge", "The coordinator's engine version (always 1).");
  out.Sample("clpsweep_build_info", 1,
             absl::StrCat("engine_version=\"", LabelValue(stats.engine_version), "\""));
  out.Family("clpsweep_jobs", "gauge", "Jobs in the database by state.");
  out.Sample("clpsweep_jobs", static_cast<double>(store.jobs_queued), "state=\"queued\"");
  out.Sample("clpsweep_jobs", static_cast<double>(store.jobs_leased), "state=\"leased\"");
  out.Sample("clpsweep_jobs", static_cast<double>(store.jobs_done), "state=\"done\"");
  out.Sample("clpsweep_jobs", static_cast<double>(store.jobs_failed), "state=\"failed\"");
  out.Family("clpsweep_leases_expired_total", "counter",
             "Leases that expired without a result, over the database's life.");
  out.Sample("clpsweep_leases_expired_total", static_cast<double>(store.leases_expired));
  out.Family("clpsweep_results_stored", "gauge", "Point results in the database.");
  out.Sample("clpsweep_results_stored", static_cast<double>(store.results));
  out.Family("clpsweep_results_ingested_total", "counter",
             "Point results accepted from workers since the coordinator started.");
  out.Sample("clpsweep_results_ingested_total", static_cast<double>(activity.results_ingested));
  out.Family("clpsweep_results_refused_total", "counter",
             "Point results refused (stale lease or malformed) since the coordinator started.");
  out.Sample("clpsweep_results_refused_total", static_cast<double>(activity.results_refused));
  out.Family("clpsweep_results_per_second", "gauge",
             "Point results accepted per second over the recent window.");
  out.Sample("clpsweep_results_per_second", activity.results_per_s);
  out.Family("clpsweep_jobs_leased_total", "counter",
             "Jobs handed out to workers since the coordinator started.");
  out.Sample("clpsweep_jobs_leased_total", static_cast<double>(activity.jobs_leased));
  out.Family("clpsweep_workers_active", "gauge",
             "Distinct workers that called within the recent window.");
  out.Sample("clpsweep_workers_active", static_cast<double>(activity.workers_active));
  out.Family("clpsweep_workers_seen", "gauge",
             "Distinct workers that called since the coordinator started.");
  out.Sample("clpsweep_workers_seen", static_cast<double>(activity.workers_seen));
  out.Family("clpsweep_window_seconds", "gauge",
             "The window of the rates and of clpsweep_workers_active.");
  out.Sample("clpsweep_window_seconds", activity.window_s);
  out.Family("clpsweep_start_time_seconds", "gauge", "When the coordinator started, Unix time.");
  out.Sample("clpsweep_start_time_seconds", activity.started_at);
  return out.Take();
}

}  // namespace clpsweep::server
