// clpsweep_queries_bench: what status, list and surfaces cost on a large
// sweep (docs/BENCHMARKS.md, "Queries at a million points"). It submits a
// sweep of 2 robots x 500 r x 100 rho x 10 w0 = 1,000,000 points through the
// coordinator into a temporary SQLite file, in a child process so that the
// submission's peak RSS (VmHWM) is its own; then writes synthetic results
// for the first 40,000 points straight into the store (leases and
// completions, no gRPC), and times, each against the old way in the same
// process on the same file:
//   status   the sweep's counts (GetSweep)       against a recount of its rows
//   list     ListSweeps(100)                     against a recount of each sweep listed
//   axes     the values of r, rho, w0 (the sweep page's menus, ReadSweepAxes)
//                                                against every point read
//   surface  a one-axis surface of 500 cells and a two-axis one of 1,000,
//            read by place (ReadSurface)          against every point read and filtered
// and checks that each pair gives the same answer.
// Usage: clpsweep_queries_bench [--quick] [--submit-only] [--dir DIR]
//   --quick        2 x 50 x 10 x 10 points, 400 of them with results: CI's smoke run
//   --submit-only  the submission and nothing after it (to time it alone)
#include <sqlite3.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <set>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "proto/deterministic.h"
#include "server/clock.h"
#include "server/coordinator.h"
#include "server/reads.h"
#include "server/store.h"
#include "server/surface.h"
#include "server/sweep_recount.h"

namespace {

using namespace clpsweep;  // NOLINT: a benchmark's main

struct Size {
  int r = 500, rho = 100, w0 = 10;
  int64_t results = 40000;
};

// kB from a line "Name:   1234 kB" of /proc/self/status; -1 if absent.
int64_t ProcStatusKb(const std::string& name) {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(name + ":", 0) != 0) continue;
    int64_t kb = -1;
    std::string digits;
    for (char c : line) {
      if (c >= '0' && c <= '9') digits.push_back(c);
    }
    if (!absl::SimpleAtoi(digits, &kb)) return -1;
    return kb;
  }
  return -1;
}

int64_t FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  return in ? static_cast<int64_t>(in.tellg()) : 0;
}

v1::SweepSpec BenchSpec(const Size& size) {
  v1::SweepSpec spec;
  spec.set_name("queries bench");
  spec.add_robots()->set_joints(3);
  spec.add_robots()->set_joints(4);
  spec.add_resolvers()->set_kind(v1::RESOLVER_CLP);
  spec.mutable_r()->set_start(0.5);
  spec.mutable_r()->set_stop(2.5);
  spec.mutable_r()->set_count(size.r);
  spec.mutable_rho()->set_start(0.01);
  spec.mutable_rho()->set_stop(0.45);
  spec.mutable_rho()->set_count(size.rho);
  spec.mutable_w0()->set_start(1.0);
  spec.mutable_w0()->set_stop(10.0);
  spec.mutable_w0()->set_count(size.w0);
  return spec;
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// This process's CPU time so far, user and system, s: on a shared machine
// the part of a wall time that is this process's own work.
double CpuSeconds() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const auto s = [](const timeval& t) { return static_cast<double>(t.tv_sec) + 1e-6 * t.tv_usec; };
  return s(usage.ru_utime) + s(usage.ru_stime);
}

// The child's part: submits the sweep and reports the time the submission
// took to return, until the first job could be leased and until every
// point was written (a sweep this large is written after its submission
// returns, a piece at a time), the CPU time of each, and VmHWM.
int SubmitInChild(const std::string& db, const Size& size, int fd) {
  absl::StatusOr<std::unique_ptr<server::Store>> store = server::OpenSqliteStore(db, {});
  if (!store.ok()) {
    std::cerr << store.status() << "\n";
    return 1;
  }
  server::SystemClock clock;
  server::CoordinatorOptions options;
  options.limits.max_points = 2000000;
  server::Coordinator coordinator(store->get(), &clock, options);
  const int64_t before_kb = ProcStatusKb("VmHWM");
  const auto start = std::chrono::steady_clock::now();
  const double cpu_start = CpuSeconds();
  absl::StatusOr<server::SweepInfo> info = coordinator.Submit(BenchSpec(size));
  const double seconds = Seconds(start);
  const double cpu_seconds = CpuSeconds() - cpu_start;
  if (!info.ok()) {
    std::cerr << "submit: " << info.status() << "\n";
    return 1;
  }
  const int64_t returned_kb = ProcStatusKb("VmHWM");
  while (true) {
    absl::StatusOr<server::SweepInfo> now = coordinator.Get(info->id);
    if (!now.ok()) {
      std::cerr << "status: " << now.status() << "\n";
      return 1;
    }
    if (now->jobs_total > 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  const double first_job_s = Seconds(start);
  coordinator.AwaitWritten();
  const double written_s = Seconds(start);
  const double written_cpu_s = CpuSeconds() - cpu_start;
  absl::StatusOr<server::SweepInfo> written = coordinator.Get(info->id);
  if (!written.ok() || written->points_to_write != 0 ||
      written->points_total != info->points_total) {
    std::cerr << "the sweep was not written whole\n";
    return 1;
  }
  const std::string report = absl::StrCat(
      seconds, " ", cpu_seconds, " ", before_kb, " ", returned_kb, " ", info->points_total, " ",
      first_job_s, " ", written_s, " ", written_cpu_s, " ", ProcStatusKb("VmHWM"), "\n");
  if (write(fd, report.data(), report.size()) != static_cast<ssize_t>(report.size())) return 1;
  return 0;
}

engine::PointResult SyntheticResult(const server::PointRef& p) {
  engine::PointResult r;
  r.status = engine::PointStatus::kOk;
  r.q0.assign(static_cast<size_t>(p.joints), 0.1);
  r.dim_l = 1.0 + p.rho;
  r.lambda1 = p.r;
  r.lambda2 = p.w0;
  r.mu_mean = p.r * p.rho;
  r.joints.resize(static_cast<size_t>(p.joints));
  for (int j = 0; j < p.joints; ++j) r.joints[j].dc = 0.1 * (j + 1) * p.r;
  return r;
}

// Results for the first `count` points, in lease order, from a few threads
// (each completion its own call, as workers make them).
absl::Status WriteResults(server::Store& store, int64_t count) {
  server::SystemClock clock;
  int64_t written = 0;
  while (written < count) {
    absl::StatusOr<std::vector<server::LeasedJob>> jobs =
        store.LeaseJobs("bench", 256, static_cast<int>(std::min<int64_t>(count - written, 1 << 20)),
                        clock.Now(), 3600);
    if (!jobs.ok()) return jobs.status();
    if (jobs->empty()) break;
    std::atomic<size_t> next{0};
    std::vector<absl::Status> errors(8);
    std::vector<std::thread> threads;
    for (int t = 0; t < 8; ++t) {
      threads.emplace_back([&, t] {
        for (size_t i = next++; i < jobs->size(); i = next++) {
          const server::LeasedJob& job = (*jobs)[i];
          std::vector<server::KeyedResult> results;
          for (const server::PointRef& p : job.points)
            results.push_back({p.key, SyntheticResult(p)});
          absl::Status s =
              store.CompleteJob(job.job_id, job.lease_token, "bench", results, clock.Now());
          if (!s.ok()) errors[t] = s;
        }
      });
    }
    for (std::thread& t : threads) t.join();
    for (const absl::Status& s : errors) {
      if (!s.ok()) return s;
    }
    for (const server::LeasedJob& job : *jobs) written += static_cast<int64_t>(job.points.size());
  }
  return absl::OkStatus();
}

// The median of `runs` timings of f, in ms.
template <typename F>
double MedianMs(int runs, F f) {
  std::vector<double> ms;
  for (int i = 0; i < runs; ++i) {
    const auto start = std::chrono::steady_clock::now();
    f();
    ms.push_back(1e3 * Seconds(start));
  }
  std::sort(ms.begin(), ms.end());
  return ms[ms.size() / 2];
}

bool SameInfo(const server::SweepInfo& a, const server::SweepInfo& b) {
  return a.state == b.state && a.points_total == b.points_total && a.points_done == b.points_done &&
         a.points_failed == b.points_failed && a.points_cached == b.points_cached &&
         a.jobs_total == b.jobs_total && a.jobs_done == b.jobs_done &&
         a.jobs_cancelled == b.jobs_cancelled && a.updated_at == b.updated_at;
}

void Report(const std::string& what, double new_ms, double old_ms) {
  std::cout << absl::StrFormat("%-34s %10.3f ms   old way %10.1f ms   %8.0fx\n", what, new_ms,
                               old_ms, old_ms / new_ms);
}

}  // namespace

int main(int argc, char** argv) {
  Size size;
  bool submit_only = false;
  std::string dir = std::getenv("TMPDIR") != nullptr ? std::getenv("TMPDIR") : "/tmp";
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--quick") {
      size = {.r = 50, .rho = 10, .w0 = 10, .results = 400};
    } else if (arg == "--submit-only") {
      submit_only = true;
    } else if (arg == "--dir" && i + 1 < argc) {
      dir = argv[++i];
    } else {
      std::cerr << "usage: clpsweep_queries_bench [--quick] [--submit-only] [--dir DIR]\n";
      return 2;
    }
  }
  const std::string db = absl::StrCat(dir, "/clpsweep_queries_bench_", getpid(), ".db");
  const auto remove_db = [&] {
    for (const char* suffix : {"", "-wal", "-shm"}) std::remove((db + suffix).c_str());
  };
  remove_db();

  // The submission, in a child forked before this process holds anything.
  int pipe_fds[2];
  if (pipe(pipe_fds) != 0) return 1;
  const pid_t child = fork();
  if (child < 0) return 1;
  if (child == 0) {
    close(pipe_fds[0]);
    _exit(SubmitInChild(db, size, pipe_fds[1]));
  }
  close(pipe_fds[1]);
  std::string report;
  char buffer[256];
  for (ssize_t n; (n = read(pipe_fds[0], buffer, sizeof(buffer))) > 0;) report.append(buffer, n);
  close(pipe_fds[0]);
  int wait_status = 0;
  waitpid(child, &wait_status, 0);
  if (!WIFEXITED(wait_status) || WEXITSTATUS(wait_status) != 0) {
    std::cerr << "the submission failed\n";
    remove_db();
    return 1;
  }
  double submit_s = 0, submit_cpu_s = 0, first_job_s = 0, written_s = 0, written_cpu_s = 0;
  int64_t before_kb = 0, returned_kb = 0, points = 0, peak_kb = 0;
  if (std::sscanf(report.c_str(), "%lf %lf %ld %ld %ld %lf %lf %lf %ld", &submit_s, &submit_cpu_s,
                  &before_kb, &returned_kb, &points, &first_job_s, &written_s, &written_cpu_s,
                  &peak_kb) != 9) {
    std::cerr << "the submission's report is unreadable: " << report << "\n";
    remove_db();
    return 1;
  }
  std::cout << absl::StrFormat(
      "submit     %ld points: returned in %.3f s (%.3f s of CPU), peak RSS %.0f MB (%.0f MB "
      "before)\n"
      "           first job queued after %.3f s; every point written after %.2f s (%.2f s of "
      "CPU), the coordinator's peak RSS %.0f MB; database and WAL %.0f MB\n",
      points, submit_s, submit_cpu_s, returned_kb / 1024.0, before_kb / 1024.0, first_job_s,
      written_s, written_cpu_s, peak_kb / 1024.0, (FileBytes(db) + FileBytes(db + "-wal")) / 1e6);
  if (submit_only) {
    remove_db();
    return 0;
  }

  int rc = 0;
  {
    absl::StatusOr<std::unique_ptr<server::Store>> opened = server::OpenSqliteStore(db, {});
    if (!opened.ok()) {
      std::cerr << opened.status() << "\n";
      remove_db();
      return 1;
    }
    server::Store& store = **opened;
    const auto write_start = std::chrono::steady_clock::now();
    if (absl::Status s = WriteResults(store, size.results); !s.ok()) {
      std::cerr << "results: " << s << "\n";
      remove_db();
      return 1;
    }
    std::cout << absl::StrFormat("results    %ld written straight into the store in %.1f s\n",
                                 size.results, Seconds(write_start));
    sqlite3* raw = nullptr;
    if (sqlite3_open_v2(db.c_str(), &raw, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) return 1;
    const int quick_runs = size.results < 1000 ? 3 : 1;

    // status
    absl::StatusOr<server::SweepInfo> counted = store.GetSweep(1);
    absl::StatusOr<server::SweepInfo> recounted = server::RecountSweep(raw, 1);
    if (!counted.ok() || !recounted.ok() || !SameInfo(*counted, *recounted)) {
      std::cerr << "status: the counts and the recount differ\n";
      rc = 1;
    }
    std::cout << absl::StrFormat("           %ld of %ld points done\n", counted->points_done,
                                 counted->points_total);
    const double status_ms = MedianMs(50, [&] { (void)store.GetSweep(1); });
    const double recount_ms = MedianMs(2 * quick_runs, [&] { (void)server::RecountSweep(raw, 1); });
    Report("status (GetSweep)", status_ms, recount_ms);
    const double list_ms = MedianMs(50, [&] { (void)store.ListSweeps(100); });
    const double relist_ms = MedianMs(2 * quick_runs, [&] {
      absl::StatusOr<std::vector<server::SweepInfo>> listed = store.ListSweeps(100);
      for (const server::SweepInfo& s : *listed) (void)server::RecountSweep(raw, s.id);
    });
    Report("list (ListSweeps 100)", list_ms, relist_ms);

    // The sweep page's axes (the dashboard's menus): the store's, against
    // the values every point takes.
    const auto axes_of_points = [&] {
      std::set<double> r, rho, w0;
      absl::StatusOr<std::vector<server::StoredPoint>> all = store.GetSweepPoints(1, false);
      for (const server::StoredPoint& p : *all) {
        r.insert(p.ref.r);
        rho.insert(p.ref.rho);
        w0.insert(p.ref.w0);
      }
      return std::make_tuple(std::vector<double>(r.begin(), r.end()),
                             std::vector<double>(rho.begin(), rho.end()),
                             std::vector<double>(w0.begin(), w0.end()));
    };
    absl::StatusOr<server::SweepAxes> axes = server::ReadSweepAxes(store, 1);
    if (!axes.ok() || std::make_tuple(axes->r, axes->rho, axes->w0) != axes_of_points()) {
      std::cerr << "axes: the store's axes are not the points' values\n";
      rc = 1;
    }
    const double axes_ms = MedianMs(50, [&] { (void)server::ReadSweepAxes(store, 1); });
    const double scan_axes_ms = MedianMs(quick_runs, [&] { (void)axes_of_points(); });
    Report("axes (the sweep page's menus)", axes_ms, scan_axes_ms);

    // surfaces
    struct SurfaceCase {
      std::string name, x, y;
      std::map<std::string, std::string> where;
    };
    const std::vector<SurfaceCase> cases = {
        {absl::StrCat("surface r, ", size.r, " cells"),
         "r",
         "",
         {{"robot", "#0"}, {"rho", "0.01"}, {"w0", "1"}}},
        {absl::StrCat("surface rho x w0, ", size.rho * size.w0, " cells"),
         "rho",
         "w0",
         {{"robot", "#0"}, {"r", "0.5"}}},
    };
    for (const SurfaceCase& c : cases) {
      v1::GetSurfaceRequest request;
      request.set_sweep_id(1);
      request.set_metric("dim_l");
      request.set_x_axis(c.x);
      request.set_y_axis(c.y);
      for (const auto& [axis, value] : c.where) (*request.mutable_where())[axis] = value;
      v1::GetSurfaceResponse by_place;
      if (absl::Status s = server::ReadSurface(store, request, &by_place); !s.ok()) {
        std::cerr << c.name << ": " << s << "\n";
        rc = 1;
        continue;
      }
      absl::StatusOr<std::vector<server::StoredPoint>> all = store.GetSweepPoints(1, false);
      absl::StatusOr<v1::Surface> whole = server::BuildSurface(*all, request);
      if (!whole.ok() ||
          wire::DeterministicBytes(*whole) != wire::DeterministicBytes(by_place.surface())) {
        std::cerr << c.name << ": the surface read by place is not the whole sweep's\n";
        rc = 1;
      }
      const double place_ms = MedianMs(10, [&] {
        v1::GetSurfaceResponse response;
        (void)server::ReadSurface(store, request, &response);
      });
      const double scan_ms = MedianMs(quick_runs, [&] {
        absl::StatusOr<std::vector<server::StoredPoint>> points = store.GetSweepPoints(1, false);
        (void)server::BuildSurface(*points, request);
      });
      Report(c.name, place_ms, scan_ms);
    }
    sqlite3_close(raw);
  }
  remove_db();
  return rc;
}
