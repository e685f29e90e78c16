// clpsweep_load: a load test of a real coordinator. It starts clpsweep-server
// and several clpsweep-worker processes on loopback, submits a sweep of
// small points so that results stream in fast, and meanwhile runs many
// client threads that query surfaces and sweep status in a loop and others
// that watch the sweep's progress stream. It reports throughput and p50/p99
// latency per call kind, and fails (exit 1) if any call failed, a watcher
// missed the end of the sweep, or a point is not stored exactly once.
//
//   clpsweep_load --clients 16 --watchers 8 --workers 2 --points 800
#include <sqlite3.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "CLI/CLI.hpp"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/connection.h"
#include "client/sweep_file.h"
#include "common/secrets.h"
#include "tests/process.h"

namespace {

using clpsweep::testing::Process;
using Clock = std::chrono::steady_clock;

struct Flags {
  int clients = 16;        // threads querying in a loop
  int watchers = 8;        // threads following the progress stream
  int workers = 2;         // worker processes
  int worker_threads = 1;  // OpenMP threads per worker
  int points = 800;        // sweep size
  int cycles = 3;          // per point: small, so results arrive fast
  int points_per_job = 2;
  double timeout_s = 300;
  std::string dir;  // work directory (default: a fresh one under /tmp)
};

// Latencies of one kind of call, in microseconds, and its failures.
struct Series {
  std::mutex mutex;
  std::vector<double> micros;
  int64_t failures = 0;
  std::string first_error;

  void Add(double us) {
    std::lock_guard<std::mutex> lock(mutex);
    micros.push_back(us);
  }
  void Fail(const std::string& error) {
    std::lock_guard<std::mutex> lock(mutex);
    if (failures++ == 0) first_error = error;
  }
};

double Quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  return v[i];
}

int64_t Count(const std::string& db_path, const std::string& sql) {
  sqlite3* db = nullptr;
  int64_t n = -1;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* stmt = nullptr;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr) == SQLITE_OK &&
        sqlite3_step(stmt) == SQLITE_ROW) {
      n = sqlite3_column_int64(stmt, 0);
    }
    sqlite3_finalize(stmt);
  }
  sqlite3_close(db);
  return n;
}

std::string SweepJson(const Flags& f) {
  // f.points values of r for a 3R arm (reach 3 m, rho 0.1 m).
  return absl::StrFormat(
      R"({"name": "load", "robots": [3], "resolver": "CLP",
          "r": {"start": 0.2, "stop": 2.8, "count": %d}, "rho": 0.1, "w0": 3.0,
          "cycles": %d, "transient_cycles": 1, "analyses": ["DIMENSIONS"],
          "points_per_job": %d})",
      f.points, f.cycles, f.points_per_job);
}

int Run(const Flags& f) {
  namespace fs = std::filesystem;
  const fs::path dir = f.dir.empty()
                           ? fs::temp_directory_path() / absl::StrCat("clpsweep_load_", getpid())
                           : fs::path(f.dir);
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string db = (dir / "load.db").string();
  const std::string client_token = clpsweep::RandomToken();
  const std::map<std::string, std::string> env = {
      {"CLPSWEEP_CLIENT_TOKEN", client_token}, {"CLPSWEEP_WORKER_TOKEN", clpsweep::RandomToken()}};

  Process server =
      Process::Start({CLPSWEEP_SERVER_BIN, "--listen", "127.0.0.1:0", "--db", db, "--quiet"}, env,
                     (dir / "server.log").string());
  const std::string line = server.ReadLine(30);
  if (line.rfind("listening ", 0) != 0) {
    std::cerr << "clpsweep_load: the server did not start (" << line << "); see " << dir << "\n";
    return 1;
  }
  const std::string address = absl::StrCat("127.0.0.1:", line.substr(10));

  clpsweep::client::ConnectionOptions options;
  options.server = address;
  options.token = client_token;
  options.timeout_s = 30;
  auto open = [&] { return clpsweep::client::Connection::Open(options); };

  absl::StatusOr<clpsweep::v1::SweepSpec> spec = clpsweep::client::ParseSweepJson(SweepJson(f));
  if (!spec.ok()) {
    std::cerr << "clpsweep_load: " << spec.status().message() << "\n";
    return 1;
  }
  auto submitter = open();
  if (!submitter.ok()) {
    std::cerr << "clpsweep_load: " << submitter.status().message() << "\n";
    return 1;
  }
  clpsweep::v1::SubmitSweepRequest submit;
  *submit.mutable_spec() = *spec;
  clpsweep::v1::SubmitSweepResponse submitted;
  grpc::Status status =
      (*submitter)->stub().SubmitSweep((*submitter)->Context().get(), submit, &submitted);
  if (!status.ok()) {
    std::cerr << "clpsweep_load: submit: " << status.error_message() << "\n";
    return 1;
  }
  const int64_t sweep = submitted.sweep_id();
  const auto start = Clock::now();

  std::vector<Process> workers;
  for (int i = 0; i < f.workers; ++i) {
    workers.push_back(Process::Start(
        {CLPSWEEP_WORKER_BIN, "--coordinator", address, "--threads",
         std::to_string(f.worker_threads), "--worker-id", absl::StrCat("load-", i), "--quiet"},
        env, (dir / absl::StrCat("worker", i, ".log")).string()));
  }

  std::atomic<bool> done{false};
  std::map<std::string, Series> series;
  for (const char* kind : {"GetSurface", "GetSweep", "WatchSweep update"}) series[kind];
  std::atomic<int> watchers_saw_end{0};

  auto timed = [](Series& s, auto call) {
    const auto t0 = Clock::now();
    const grpc::Status result = call();
    const double us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
    if (result.ok()) {
      s.Add(us);
    } else {
      s.Fail(result.error_message());
    }
  };

  std::vector<std::thread> threads;
  for (int c = 0; c < f.clients; ++c) {
    threads.emplace_back([&, c] {
      auto connection = open();
      if (!connection.ok()) {
        series["GetSurface"].Fail(std::string(connection.status().message()));
        return;
      }
      auto& stub = (*connection)->stub();
      while (!done.load()) {
        if (c % 2 == 0) {
          clpsweep::v1::GetSurfaceRequest request;
          request.set_sweep_id(sweep);
          request.set_metric("dim_c");
          request.set_x_axis("r");
          clpsweep::v1::GetSurfaceResponse response;
          timed(series["GetSurface"], [&] {
            return stub.GetSurface((*connection)->Context().get(), request, &response);
          });
        } else {
          clpsweep::v1::GetSweepRequest request;
          request.set_sweep_id(sweep);
          clpsweep::v1::GetSweepResponse response;
          timed(series["GetSweep"],
                [&] { return stub.GetSweep((*connection)->Context().get(), request, &response); });
        }
      }
    });
  }
  for (int w = 0; w < f.watchers; ++w) {
    threads.emplace_back([&] {
      auto connection = open();
      if (!connection.ok()) {
        series["WatchSweep update"].Fail(std::string(connection.status().message()));
        return;
      }
      clpsweep::v1::WatchSweepRequest request;
      request.set_sweep_id(sweep);
      auto context = (*connection)->Context(/*streaming=*/true);
      auto reader = (*connection)->stub().WatchSweep(context.get(), request);
      clpsweep::v1::WatchSweepResponse update;
      auto last = Clock::now();
      while (reader->Read(&update)) {
        const auto now = Clock::now();
        series["WatchSweep update"].Add(
            std::chrono::duration<double, std::micro>(now - last).count());
        last = now;
        if (update.status().state() == clpsweep::v1::SWEEP_STATE_DONE) {
          ++watchers_saw_end;
          break;
        }
      }
      context->TryCancel();
      const grpc::Status end = reader->Finish();
      if (!end.ok() && end.error_code() != grpc::StatusCode::CANCELLED) {
        series["WatchSweep update"].Fail(end.error_message());
      }
    });
  }

  // Waits for the sweep on the submitter's connection.
  bool finished = false;
  while (Clock::now() - start < std::chrono::duration<double>(f.timeout_s)) {
    clpsweep::v1::GetSweepRequest request;
    request.set_sweep_id(sweep);
    clpsweep::v1::GetSweepResponse response;
    if ((*submitter)->stub().GetSweep((*submitter)->Context().get(), request, &response).ok() &&
        response.status().state() == clpsweep::v1::SWEEP_STATE_DONE) {
      finished = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  done = true;
  for (std::thread& t : threads) t.join();
  for (Process& w : workers) w.Signal(SIGTERM);
  for (Process& w : workers) w.WaitFor(30);
  server.Signal(SIGTERM);
  server.WaitFor(30);

  std::cout << absl::StrFormat(
      "load test: %d points, %d workers x %d threads, %d query clients, %d watchers\n"
      "sweep done in %.2f s: %.0f results/s ingested while queried\n\n",
      f.points, f.workers, f.worker_threads, f.clients, f.watchers, elapsed, f.points / elapsed);
  std::cout << absl::StrFormat("%-18s %9s %9s %10s %9s %9s %9s\n", "call", "calls", "failed",
                               "calls/s", "p50 ms", "p99 ms", "max ms");
  int failures = 0;
  for (auto& [kind, s] : series) {
    std::cout << absl::StrFormat("%-18s %9d %9d %10.0f %9.2f %9.2f %9.2f\n", kind, s.micros.size(),
                                 s.failures, s.micros.size() / elapsed,
                                 Quantile(s.micros, 0.5) / 1e3, Quantile(s.micros, 0.99) / 1e3,
                                 Quantile(s.micros, 1.0) / 1e3);
    if (s.failures > 0) {
      std::cout << "  first error: " << s.first_error << "\n";
      ++failures;
    }
  }
  std::cout << "(WatchSweep update: time between updates on one stream)\n";

  const std::string id = std::to_string(sweep);
  const int64_t points = Count(db, "SELECT count(*) FROM sweep_points WHERE sweep_id = " + id);
  const int64_t stored = Count(db,
                               "SELECT count(*) FROM sweep_points p JOIN results r ON "
                               "r.point_id = p.point_id WHERE r.status != 'FAILED' AND "
                               "p.sweep_id = " +
                                   id);
  const int64_t rows = Count(db, "SELECT count(*) FROM results");
  const int64_t keys = Count(db, "SELECT count(DISTINCT point_key) FROM results");
  std::cout << absl::StrFormat("\nstored: %d of %d points, %d result rows for %d keys\n", stored,
                               points, rows, keys);
  bool ok = failures == 0;
  if (!finished) {
    std::cout << "FAIL: the sweep did not finish in " << f.timeout_s << " s\n";
    ok = false;
  }
  if (watchers_saw_end.load() != f.watchers) {
    std::cout << "FAIL: " << watchers_saw_end.load() << " of " << f.watchers
              << " watchers saw the sweep end\n";
    ok = false;
  }
  if (points != f.points || stored != points || rows != keys) {
    std::cout << "FAIL: not every point stored exactly once\n";
    ok = false;
  }
  if (series["GetSurface"].micros.empty() || series["GetSweep"].micros.empty()) {
    std::cout << "FAIL: a kind of query never completed\n";
    ok = false;
  }
  std::cout << (ok ? "PASS" : "FAIL") << "\n";
  if (ok) fs::remove_all(dir);
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  Flags f;
  CLI::App app{"clpsweep_load: concurrent clients against a coordinator while workers upload"};
  app.add_option("--clients", f.clients, "Threads querying surfaces and status in a loop")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024));
  app.add_option("--watchers", f.watchers, "Threads following the progress stream")
      ->capture_default_str()
      ->check(CLI::Range(0, 1024));
  app.add_option("--workers", f.workers, "Worker processes")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  app.add_option("--worker-threads", f.worker_threads, "Threads per worker")
      ->capture_default_str()
      ->check(CLI::Range(1, 256));
  app.add_option("--points", f.points, "Points in the sweep")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  app.add_option("--cycles", f.cycles, "Cycles per point")
      ->capture_default_str()
      ->check(CLI::Range(2, 100000));
  app.add_option("--points-per-job", f.points_per_job, "Points per job")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  app.add_option("--timeout", f.timeout_s, "Seconds the sweep may take")->capture_default_str();
  app.add_option("--dir", f.dir, "Work directory (removed after a pass)");
  CLI11_PARSE(app, argc, argv);
  return Run(f);
}
