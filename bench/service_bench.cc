// clpsweep_service_bench: the two service figures, each a ratio or a rate
// measured in this process.
//  1. Ingest: results stored per second by the coordinator (SQLite file,
//     gRPC on loopback) from several workers sending trivial results.
//  2. Overhead of `clpsweep run` (embedded coordinator, local worker, the
//     same RPCs as the service) over a plain loop of the engine's batch on
//     the same points.
// Usage: clpsweep_service_bench [--quick] [--part ingest|store|run|settle]
//                                [--repeat N] [--in-flight N] [--workers N]
//                                [--one-job-uploads] [--points N] [--preset NAME]
//   --quick   small sizes, one repetition (the smoke run of CI)
//   --part    measure only one of the figures; `store` (not run by default)
//             sends the ingest traffic straight into the store, without
//             gRPC, to tell the store's share from the RPCs'
//   --repeat  repetitions of each measurement (default 3, 1 with --quick).
//             Ingest reports the median rate; the overhead is the median of
//             paired ratios, the plain loop and `clpsweep run` alternating
//             first, so a change in the machine's load hits both sides.
//   Ingest's workers run as worker.cc does (a lease loop, and an upload
//   loop sending every job finished meanwhile in one call), unless
//   --in-flight N  they work in lockstep, as the bench's workers of earlier
//             stops: each uploads a lease's jobs while it leases the next,
//             and leases no more until at most N jobs are outstanding (4:
//             one lease's; 1: each job completed before the next is sent)
//   --one-job-uploads  in lockstep (4 jobs in flight unless --in-flight
//             says), a CompleteJob call a job instead of one CompleteJobs
//             call for a lease's jobs (as a worker uploads to a coordinator
//             without CompleteJobs)
//   --workers  ingest from N workers (the store: N callers) alone, instead
//             of 1, 4 and 16 in turn
//   --points  results an ingest or store measurement stores (default
//             20,000; 500 with --quick)
//   --preset  the overhead on a shipped preset's sweep (fig4: the paper's
//             Fig. 4, 168 points of 500 cycles) instead of 56 points of 100
//             cycles; plots are not drawn.
//   `settle` (not run by default): the fig4 preset's wall time with settling
//             transients and its r_s refinement, against the same sweep with
//             the fixed 10-cycle transient of the engine before, as a ratio.
#include <grpcpp/grpcpp.h>
#include <sqlite3.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/commands.h"
#include "client/presets.h"
#include "client/sweep_file.h"
#include "clpsweep/v1/clpsweep.grpc.pb.h"
#include "engine/batch.h"
#include "engine/version.h"
#include "proto/convert.h"
#include "server/embedded.h"

namespace clpsweep {
namespace {

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// The CPU time of every thread of this process so far, and its page faults.
struct Usage {
  double cpu = 0;
  long faults = 0;
};

Usage ProcessUsage() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  auto seconds = [](const timeval& t) { return t.tv_sec + 1e-6 * t.tv_usec; };
  return {seconds(usage.ru_utime) + seconds(usage.ru_stime), usage.ru_minflt + usage.ru_majflt};
}

// Wall and CPU seconds and page faults of one measurement.
struct Timing {
  double wall = 0, cpu = 0;
  long faults = 0;
};

double Median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  return n % 2 == 1 ? values[n / 2] : (values[n / 2 - 1] + values[n / 2]) / 2;
}

// " (median of N, min-max)" for more than one rate; nothing for one.
std::string Spread(const std::vector<double>& rates) {
  if (rates.size() < 2) return "";
  return absl::StrFormat(" (median of %d, %.0f-%.0f)", rates.size(),
                         *std::min_element(rates.begin(), rates.end()),
                         *std::max_element(rates.begin(), rates.end()));
}

// A typical scalar result: every metric, box counts, no arrays; the shape
// of a 3R point of the ingest sweeps' (dimensions only), which the
// coordinator checks.
engine::PointResult CannedResult() {
  engine::PointResult canned;
  canned.status = engine::PointStatus::kOk;
  canned.q0 = {0.1, 0.2, 0.3};
  canned.joints.resize(3);
  for (auto& j : canned.joints) {
    j.dim_c.emplace();
    j.dim_c->dim = 1.5;
    j.dim_c->r2 = 0.99;
    for (int level = 2; level <= 10; ++level)
      j.dim_c->counts.push_back({level, 1.0 / (1 << level), 100});
  }
  canned.dim_l = 1.1;
  return canned;
}

// An ingest measurement: results stored per second, and CPU seconds of the
// whole process (coordinator, and workers or callers) per result.
struct Ingest {
  double rate = 0, cpu_per_result = 0;
};

// A fresh SQLite file in a folder of its own, with a coordinator serving on
// a loopback port and one sweep of `points` one-cycle points in jobs of
// `points_per_job`: what the ingest measurements feed. The folder goes with
// it.
struct IngestSweep {
  IngestSweep(const char* name, int points, int points_per_job)
      : points(points),
        dir(std::filesystem::temp_directory_path() /
            absl::StrCat("clpsweep_", name, "_", getpid())) {
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    server::EmbeddedOptions options;
    options.db = (dir / "ingest.db").string();
    options.server.listen = "127.0.0.1:0";
    options.server.client_token = "client-token-for-the-bench";
    options.server.worker_token = kWorkerToken;
    absl::StatusOr<std::unique_ptr<server::EmbeddedCoordinator>> started =
        server::EmbeddedCoordinator::Start(options);
    if (!started.ok()) Die(started.status().ToString());
    embedded = *std::move(started);
    const std::string spec_json = absl::StrCat(
        R"({"robots": [3], "r": {"start": 0.5, "stop": 2.5, "count": )", points,
        R"(}, "rho": [0.1], "cycles": 1, "transient_cycles": 0, "analyses": ["DIMENSIONS"],)"
        R"( "points_per_job": )",
        points_per_job, "}");
    if (absl::StatusOr<server::SweepInfo> info =
            embedded->coordinator().Submit(*client::ParseSweepJson(spec_json));
        !info.ok()) {
      Die(info.status().ToString());
    }
    // A sweep above the coordinator's points_written_at_once is written
    // after its submission returns: every job in place before the workers
    // start, so that they measure ingest alone.
    embedded->coordinator().AwaitWritten();
  }
  ~IngestSweep() {
    embedded.reset();
    std::filesystem::remove_all(dir);
  }
  IngestSweep(const IngestSweep&) = delete;
  IngestSweep& operator=(const IngestSweep&) = delete;

  // Results per second over `elapsed`, once every point has its result, and
  // the process's CPU seconds a result since `before`:
  // the sweep's count, and the rows of the file itself, read on a
  // connection of its own (exactly one row a point: none lost, none twice).
  Ingest Rate(double elapsed, const Usage& before) {
    const double cpu = ProcessUsage().cpu - before.cpu;
    const int64_t done = embedded->coordinator().Get(1)->points_done;
    if (done != points) Die(absl::StrCat("only ", done, " of ", points, " results stored"));
    const int64_t rows = CountRows("SELECT count(*) FROM results");
    const int64_t joints = CountRows("SELECT count(*) FROM result_joints");
    const int64_t jobs = CountRows("SELECT count(*) FROM jobs WHERE state <> 'DONE'");
    if (rows != points || joints != 3 * int64_t{points} || jobs != 0) {
      Die(absl::StrCat("the file holds ", rows, " result rows and ", joints, " joint rows for ",
                       points, " points (want ", points, " and ", 3 * int64_t{points}, "), and ",
                       jobs, " jobs not DONE"));
    }
    return {points / elapsed, cpu / points};
  }

  int64_t CountRows(const char* sql) {
    sqlite3* db = nullptr;
    const std::string path = (dir / "ingest.db").string();
    if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
      Die(absl::StrCat("open ", path, ": ", sqlite3_errmsg(db)));
    }
    sqlite3_stmt* stmt = nullptr;
    int64_t count = -1;
    if (sqlite3_prepare_v2(db, sql, -1, &stmt, nullptr) == SQLITE_OK &&
        sqlite3_step(stmt) == SQLITE_ROW) {
      count = sqlite3_column_int64(stmt, 0);
    }
    const std::string error = sqlite3_errmsg(db);
    sqlite3_finalize(stmt);
    sqlite3_close(db);
    if (count < 0) Die(absl::StrCat(sql, ": ", error));
    return count;
  }

  static void Die(const std::string& why) {
    std::cerr << "ingest: " << why << "\n";
    std::exit(1);
  }

  static constexpr const char* kWorkerToken = "worker-token-for-the-bench";
  const int points;
  const std::filesystem::path dir;
  std::unique_ptr<server::EmbeddedCoordinator> embedded;
};

// What the bench's workers share: a stub on a connection of its own, as a
// worker process has (channels to the same address would otherwise share
// one), the canned result, and how a job's completion is built from its
// lease.
struct BenchWorkers {
  explicit BenchWorkers(const IngestSweep& sweep)
      : address(sweep.embedded->loopback_address()),
        bearer(absl::StrCat("Bearer ", IngestSweep::kWorkerToken)) {
    wire::PointResultToProto(CannedResult(), &canned);
    canned.set_engine_version(std::string(engine::EngineVersion()));
  }

  std::unique_ptr<v1::WorkerService::Stub> Stub() const {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    return v1::WorkerService::NewStub(
        grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
  }

  // The lease of at most 4 jobs (a one-thread worker's, threads x
  // jobs_per_thread) into *jobs: false once there is no job left.
  bool Lease(v1::WorkerService::Stub* stub, const std::string& worker_id,
             v1::LeaseJobsResponse* jobs) const {
    grpc::ClientContext context;
    context.AddMetadata("authorization", bearer);
    v1::LeaseJobsRequest lease;
    lease.set_worker_id(worker_id);
    lease.set_engine_version(std::string(engine::EngineVersion()));
    lease.set_max_jobs(4);
    return stub->LeaseJobs(&context, lease, jobs).ok() && jobs->jobs_size() > 0;
  }

  // A job's upload: a canned result for each of its points.
  void Complete(const v1::Job& job, const std::string& worker_id,
                v1::CompleteJobRequest* complete) const {
    complete->set_worker_id(worker_id);
    complete->set_job_id(job.job_id());
    complete->set_lease_token(job.lease_token());
    complete->set_engine_version(std::string(engine::EngineVersion()));
    for (const v1::PointJob& p : job.points()) {
      v1::PointResult* r = complete->add_results();
      *r = canned;
      r->set_key(p.key());
    }
  }

  // The first refusal of an upload, or "" when every job was stored.
  static std::string Refused(const grpc::Status& status,
                             const v1::CompleteJobsResponse& responses) {
    if (!status.ok()) return absl::StrCat("upload refused: ", status.error_message());
    for (const v1::JobOutcome& outcome : responses.outcomes()) {
      if (outcome.code() != 0) {
        return absl::StrCat("job ", outcome.job_id(), " refused: ", outcome.message());
      }
    }
    return "";
  }

  // Keeps the first refusal, said once every worker has stopped (callbacks
  // run on gRPC's threads, which must not end the process).
  void Refuse(const std::string& why) {
    if (why.empty()) return;
    absl::MutexLock lock(&mu);
    if (refusal.empty()) refusal = why;
  }
  bool AnyRefused() {
    absl::MutexLock lock(&mu);
    return !refusal.empty();
  }
  void DieIfRefused() {
    absl::MutexLock lock(&mu);
    if (!refusal.empty()) IngestSweep::Die(refusal);
  }

  const std::string address;
  const std::string bearer;
  v1::PointResult canned;
  absl::Mutex mu;
  std::string refusal ABSL_GUARDED_BY(mu);
};

// Runs `worker(stub, worker_id)` for each of `workers` bench workers, each
// on a thread and a connection of its own, and gives the sweep's rate once
// every one has returned, or ends the bench at the first refusal.
template <typename Worker>
Ingest TimeWorkers(IngestSweep& sweep, BenchWorkers& bench, int workers, Worker worker) {
  const Usage before = ProcessUsage();
  const auto start = std::chrono::steady_clock::now();
  std::vector<std::thread> threads;
  for (int w = 0; w < workers; ++w) {
    threads.emplace_back([&, w] {
      const std::unique_ptr<v1::WorkerService::Stub> stub = bench.Stub();
      worker(stub.get(), absl::StrCat("bench", w));
    });
  }
  for (std::thread& t : threads) t.join();
  bench.DieIfRefused();
  return sweep.Rate(Seconds(start), before);
}

// Workers as worker.cc runs them with one thread each, on jobs that finish
// as soon as they are leased: a lease loop that leases up to 4 jobs at a
// time, and an upload loop that sends every job finished since its last
// upload (at most 64, worker.cc's kMaxJobsPerUpload) in one CompleteJobs
// call, one call at a time. worker.cc leases on whatever waits to be
// uploaded; a bench worker stops leasing while 64 finished jobs wait, so
// that it holds no more than one upload's worth besides the one on the
// wire. A job the coordinator refuses ends the bench.
Ingest IngestAsWorkers(int points, int workers, int points_per_job) {
  IngestSweep sweep("ingest", points, points_per_job);
  BenchWorkers bench(sweep);
  constexpr int kMaxJobsPerUpload = 64;
  return TimeWorkers(
      sweep, bench, workers, [&](v1::WorkerService::Stub* stub, const std::string& worker_id) {
        absl::Mutex mu;
        absl::CondVar changed;
        std::vector<v1::Job> finished;  // guarded by mu: done, not yet uploaded
        bool leasing = true;            // guarded by mu
        std::thread uploads([&] {
          while (true) {
            std::vector<v1::Job> jobs;
            {
              absl::MutexLock lock(&mu);
              while (finished.empty() && leasing) changed.Wait(&mu);
              if (finished.empty()) return;
              const auto last =
                  finished.begin() +
                  std::min<ptrdiff_t>(kMaxJobsPerUpload, static_cast<ptrdiff_t>(finished.size()));
              jobs.assign(std::make_move_iterator(finished.begin()), std::make_move_iterator(last));
              finished.erase(finished.begin(), last);
              changed.Signal();
            }
            // The upload's messages on an arena of its own, as a worker with
            // many results to send would build them.
            google::protobuf::Arena arena;
            auto* request = google::protobuf::Arena::CreateMessage<v1::CompleteJobsRequest>(&arena);
            auto* response =
                google::protobuf::Arena::CreateMessage<v1::CompleteJobsResponse>(&arena);
            for (const v1::Job& job : jobs) bench.Complete(job, worker_id, request->add_jobs());
            grpc::ClientContext context;
            context.AddMetadata("authorization", bench.bearer);
            bench.Refuse(
                BenchWorkers::Refused(stub->CompleteJobs(&context, *request, response), *response));
          }
        });
        while (!bench.AnyRefused()) {
          {
            absl::MutexLock lock(&mu);
            while (static_cast<int>(finished.size()) >= kMaxJobsPerUpload) changed.Wait(&mu);
          }
          v1::LeaseJobsResponse jobs;
          if (!bench.Lease(stub, worker_id, &jobs)) break;
          absl::MutexLock lock(&mu);
          for (v1::Job& job : *jobs.mutable_jobs()) finished.push_back(std::move(job));
          changed.Signal();
        }
        {
          absl::MutexLock lock(&mu);
          leasing = false;
          changed.Signal();
        }
        uploads.join();
      });
}

// Workers that lease and upload in lockstep: each uploads a lease's jobs
// in one CompleteJobs call while it leases the next ones, with at most
// `in_flight` jobs outstanding, and leases no more until that many are
// acknowledged (1: lease, then complete each job in turn); with
// `one_job_uploads`, a CompleteJob call a job, as worker.cc does with a
// coordinator without CompleteJobs. Less pipelined than worker.cc, whose
// leases do not wait for its uploads: the bench's workers of earlier
// stops. A job the coordinator refuses ends the bench.
Ingest IngestInLockstep(int points, int workers, int points_per_job, int in_flight,
                        bool one_job_uploads) {
  IngestSweep sweep("ingest", points, points_per_job);
  BenchWorkers bench(sweep);

  // One upload on the wire, owned by its callback: a job's CompleteJob, or
  // the jobs' CompleteJobs.
  struct Upload {
    grpc::ClientContext context;
    v1::CompleteJobRequest request;
    v1::CompleteJobResponse response;
    v1::CompleteJobsRequest requests;
    v1::CompleteJobsResponse responses;
  };
  return TimeWorkers(
      sweep, bench, workers, [&](v1::WorkerService::Stub* stub, const std::string& worker_id) {
        absl::Mutex mu;
        absl::CondVar settled;
        int outstanding = 0;  // guarded by mu
        while (true) {
          v1::LeaseJobsResponse jobs;
          if (!bench.Lease(stub, worker_id, &jobs) || bench.AnyRefused()) break;
          // Each job's request, and the calls that carry them: one a job, or
          // one for the lease's jobs.
          const int calls = one_job_uploads ? jobs.jobs_size() : 1;
          for (int c = 0; c < calls; ++c) {
            auto* upload = new Upload;
            upload->context.AddMetadata("authorization", bench.bearer);
            const int first = one_job_uploads ? c : 0;
            const int last = one_job_uploads ? c + 1 : jobs.jobs_size();
            for (int j = first; j < last; ++j) {
              bench.Complete(jobs.jobs(j), worker_id,
                             one_job_uploads ? &upload->request : upload->requests.add_jobs());
            }
            const int n = last - first;  // jobs in this call
            {
              absl::MutexLock lock(&mu);
              while (outstanding > 0 && outstanding + n > in_flight) settled.Wait(&mu);
              outstanding += n;
            }
            auto done = [upload, n, &mu, &settled, &outstanding, &bench](grpc::Status status) {
              bench.Refuse(BenchWorkers::Refused(status, upload->responses));
              delete upload;
              absl::MutexLock lock(&mu);
              outstanding -= n;
              settled.Signal();
            };
            if (one_job_uploads) {
              stub->async()->CompleteJob(&upload->context, &upload->request, &upload->response,
                                         std::move(done));
            } else {
              stub->async()->CompleteJobs(&upload->context, &upload->requests, &upload->responses,
                                          std::move(done));
            }
          }
        }
        absl::MutexLock lock(&mu);
        while (outstanding > 0) settled.Wait(&mu);
      });
}

// The same traffic straight into the store, without gRPC: what the store
// itself sustains from `callers` threads.
Ingest StoreRate(int points, int callers, int points_per_job) {
  IngestSweep sweep("store", points, points_per_job);
  server::Store* const store = &sweep.embedded->store();
  server::Clock& clock = sweep.embedded->clock();
  const engine::PointResult canned = CannedResult();
  const Usage before = ProcessUsage();
  const auto start = std::chrono::steady_clock::now();
  std::vector<std::thread> threads;
  for (int c = 0; c < callers; ++c) {
    threads.emplace_back([&, c] {
      const std::string id = absl::StrCat("caller", c);
      while (true) {
        absl::StatusOr<std::vector<server::LeasedJob>> jobs =
            store->LeaseJobs(id, 4, 0, clock.Now(), 60);
        if (!jobs.ok() || jobs->empty()) return;
        for (const server::LeasedJob& job : *jobs) {
          std::vector<server::KeyedResult> results;
          for (const server::PointRef& p : job.points) results.push_back({p.key, canned});
          if (!store->CompleteJob(job.job_id, job.lease_token, job.worker_id, results, clock.Now())
                   .ok()) {
            std::exit(1);
          }
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  return sweep.Rate(Seconds(start), before);
}

// The plain loop: RunBatch over the sweep's points on every core.
Timing PlainRun(const std::string& spec_json) {
  v1::SweepSpec spec = *client::ParseSweepJson(spec_json);
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec);
  absl::StatusOr<std::vector<engine::SweepPoint>> points = engine::ExpandSweep(*sweep, {});
  std::vector<engine::PointSpec> specs;
  for (const engine::SweepPoint& p : *points) specs.push_back(p.spec);
  std::vector<engine::PointResult> results(specs.size());
  const Usage before = ProcessUsage();
  const auto start = std::chrono::steady_clock::now();
  engine::RunBatch(specs, absl::MakeSpan(results), 0);
  const Usage after = ProcessUsage();
  return {Seconds(start), after.cpu - before.cpu, after.faults - before.faults};
}

// `clpsweep run` on the same sweep, into a fresh directory: the spec file,
// or with `preset` set, that preset (its refinement included, its plots
// not).
Timing ClpsweepRun(const std::string& spec_json, const std::string& preset = "",
                   bool quick = false) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / absl::StrCat("clpsweep_overhead_", getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string spec_path = (dir / "spec.json").string();
  std::ofstream(spec_path) << spec_json;
  const std::string out = (dir / "out").string();
  std::vector<const char*> argv = {"clpsweep", "run", "--out", out.c_str()};
  if (preset.empty()) {
    argv.push_back(spec_path.c_str());
  } else {
    for (const char* arg : {"--preset", preset.c_str(), "--no-plots"}) argv.push_back(arg);
    if (quick) argv.push_back("--quick");
  }
  std::ostringstream sink, errors;
  const Usage before = ProcessUsage();
  const auto start = std::chrono::steady_clock::now();
  const int code = client::RunCli(static_cast<int>(argv.size()), argv.data(), sink, errors);
  const Usage after = ProcessUsage();
  const Timing timing{Seconds(start), after.cpu - before.cpu, after.faults - before.faults};
  std::filesystem::remove_all(dir);
  if (code != 0) {
    std::cerr << "run failed: " << errors.str();
    std::exit(1);
  }
  return timing;
}

}  // namespace
}  // namespace clpsweep

int main(int argc, char** argv) {
  bool quick = false;
  std::string part;  // empty: both
  std::string preset;
  int repeat = 0;
  int in_flight = 0;  // 0: workers as worker.cc; N: in lockstep, N jobs in flight
  std::vector<int> clients = {1, 4, 16};  // workers (ingest), callers (store)
  bool one_job_uploads = false;
  int points = 0;  // 0: the default size
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--quick") {
      quick = true;
    } else if (arg == "--part" && i + 1 < argc &&
               (std::string(argv[i + 1]) == "ingest" || std::string(argv[i + 1]) == "store" ||
                std::string(argv[i + 1]) == "run" || std::string(argv[i + 1]) == "settle")) {
      part = argv[++i];
    } else if (arg == "--repeat" && i + 1 < argc && std::atoi(argv[i + 1]) > 0) {
      repeat = std::atoi(argv[++i]);
    } else if (arg == "--in-flight" && i + 1 < argc && std::atoi(argv[i + 1]) > 0) {
      in_flight = std::atoi(argv[++i]);
    } else if (arg == "--one-job-uploads") {
      one_job_uploads = true;
    } else if (arg == "--workers" && i + 1 < argc && std::atoi(argv[i + 1]) > 0) {
      clients = {std::atoi(argv[++i])};
    } else if (arg == "--points" && i + 1 < argc && std::atoi(argv[i + 1]) > 0) {
      points = std::atoi(argv[++i]);
    } else if (arg == "--preset" && i + 1 < argc) {
      preset = argv[++i];
    } else {
      std::cerr << "usage: clpsweep_service_bench [--quick] [--part ingest|store|run|settle] "
                   "[--repeat N] [--in-flight N] [--workers N] [--one-job-uploads] "
                   "[--points N] [--preset NAME]\n";
      return 2;
    }
  }
  if (repeat == 0) repeat = quick ? 1 : 3;
  if (points == 0) points = quick ? 500 : 20000;
  if (one_job_uploads && in_flight == 0) in_flight = 4;  // a lockstep worker's uploads

  if (part.empty() || part == "ingest") {
    for (int workers : clients) {
      std::vector<double> rates, cpus;
      for (int i = 0; i < repeat; ++i) {
        const clpsweep::Ingest ingest =
            in_flight == 0
                ? clpsweep::IngestAsWorkers(points, workers, 8)
                : clpsweep::IngestInLockstep(points, workers, 8, in_flight, one_job_uploads);
        rates.push_back(ingest.rate);
        cpus.push_back(1e6 * ingest.cpu_per_result);
      }
      const std::string model = in_flight == 0
                                    ? "as worker.cc"
                                    : absl::StrCat("in lockstep, ", in_flight, " jobs in flight",
                                                   one_job_uploads ? ", a call each" : "");
      std::cout << absl::StrFormat(
          "ingest: %d results, %d workers %s, 8 points/job: %.0f results/s%s, cpu %.0f "
          "us/result\n",
          points, workers, model, clpsweep::Median(rates), clpsweep::Spread(rates),
          clpsweep::Median(cpus));
    }
  }
  if (part == "store") {
    for (int callers : clients) {
      std::vector<double> rates, cpus;
      for (int i = 0; i < repeat; ++i) {
        const clpsweep::Ingest ingest = clpsweep::StoreRate(points, callers, 8);
        rates.push_back(ingest.rate);
        cpus.push_back(1e6 * ingest.cpu_per_result);
      }
      std::cout << absl::StrFormat(
          "store: %d results, %d callers, 8 points/job: %.0f results/s%s, cpu %.0f us/result\n",
          points, callers, clpsweep::Median(rates), clpsweep::Spread(rates),
          clpsweep::Median(cpus));
    }
  }
  if (part.empty() || part == "run") {
    std::string spec = quick ? R"({"robots": [3, 4], "r": {"start": 0.5, "stop": 2.5, "step": 0.5},
      "rho": [0.1], "cycles": 20, "transient_cycles": 2})"
                             : R"({"robots": [3, 4], "r": {"start": 0.1, "stop": 2.8, "step": 0.1},
      "rho": [0.1], "cycles": 100, "transient_cycles": 10, "analyses": ["DIMENSIONS"]})";
    if (!preset.empty()) {
      absl::StatusOr<std::string> text = clpsweep::client::PresetSpec(preset, quick);
      if (!text.ok()) {
        std::cerr << text.status().message() << "\n";
        return 2;
      }
      spec = *text;
      std::cout << "run overhead on preset " << preset << (quick ? " (quick)" : "") << "\n";
    }
    // Untimed: the first batch of a process pays for its page faults and
    // the engine's one-time set-up, which neither side should be charged.
    clpsweep::PlainRun(spec);
    std::vector<double> plains, runs, ratios, plain_cpus, run_cpus;
    for (int i = 0; i < repeat; ++i) {
      clpsweep::Timing plain, run;
      if (i % 2 == 0) {
        plain = clpsweep::PlainRun(spec);
        run = clpsweep::ClpsweepRun(spec);
      } else {
        run = clpsweep::ClpsweepRun(spec);
        plain = clpsweep::PlainRun(spec);
      }
      plains.push_back(plain.wall);
      runs.push_back(run.wall);
      ratios.push_back(run.wall / plain.wall);
      plain_cpus.push_back(plain.cpu);
      run_cpus.push_back(run.cpu);
      if (repeat > 1) {
        std::cout << absl::StrFormat(
            "  run overhead %d: plain %.3f s (cpu %.3f s, %d faults), run %.3f s (cpu %.3f s, %d "
            "faults), ratio %.4f\n",
            i + 1, plain.wall, plain.cpu, plain.faults, run.wall, run.cpu, run.faults,
            run.wall / plain.wall);
      }
    }
    const double ratio = clpsweep::Median(ratios);
    std::cout << absl::StrFormat(
        "run overhead: plain RunBatch %.3f s (cpu %.3f s), clpsweep run %.3f s (cpu %.3f s), "
        "ratio %.4f (%+.1f%%)%s\n",
        clpsweep::Median(plains), clpsweep::Median(plain_cpus), clpsweep::Median(runs),
        clpsweep::Median(run_cpus), ratio, 100 * (ratio - 1),
        repeat > 1 ? absl::StrFormat(", medians of %d pairs", repeat) : "");
  }
  if (part == "settle") {
    // The fig4 preset as it runs now (settling transients, then r_s refined)
    // against the same sweep with the fixed 10-cycle transient it had before
    // (what the engine before the settle mode computed, at the same cost a
    // step), alternating which goes first.
    const char* name = "fig4";
    absl::StatusOr<std::string> text = clpsweep::client::PresetSpec(name, quick);
    const std::string settle_key = R"("transient": "settle",)";
    const size_t at = text.ok() ? text->find(settle_key) : std::string::npos;
    if (at == std::string::npos) {
      std::cerr << "the fig4 preset does not say \"transient\": \"settle\"\n";
      return 2;
    }
    std::string fixed = *text;
    std::string replacement = R"("transient_cycles": 10,)";
    if (quick) replacement = R"("transient_cycles": 2,)";
    fixed.replace(at, settle_key.size(), replacement);
    for (const char* option : {R"("max_transient_cycles": 400,)", R"("stall_cycles": 150,)"}) {
      if (size_t p = fixed.find(option); p != std::string::npos) fixed.erase(p, strlen(option));
    }
    std::vector<double> settles, fixeds, ratios;
    for (int i = 0; i < repeat; ++i) {
      clpsweep::Timing settle, before;
      if (i % 2 == 0) {
        settle = clpsweep::ClpsweepRun("", name, quick);
        before = clpsweep::ClpsweepRun(fixed);
      } else {
        before = clpsweep::ClpsweepRun(fixed);
        settle = clpsweep::ClpsweepRun("", name, quick);
      }
      settles.push_back(settle.wall);
      fixeds.push_back(before.wall);
      ratios.push_back(settle.wall / before.wall);
      if (repeat > 1) {
        std::cout << absl::StrFormat(
            "  settle %d: fixed %.2f s (cpu %.2f s), settle %.2f s (cpu "
            "%.2f s), ratio %.3f\n",
            i + 1, before.wall, before.cpu, settle.wall, settle.cpu, settle.wall / before.wall);
      }
    }
    std::cout << absl::StrFormat(
        "settle: preset %s%s with settling transients and r_s refined %.2f s, with a fixed "
        "transient of %s cycles %.2f s, ratio %.3f%s\n",
        name, quick ? " (quick)" : "", clpsweep::Median(settles), quick ? "2" : "10",
        clpsweep::Median(fixeds), clpsweep::Median(ratios),
        repeat > 1 ? absl::StrFormat(", medians of %d pairs", repeat) : "");
  }
  return 0;
}
