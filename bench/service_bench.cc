// clpsweep_service_bench: the two service figures, each a ratio or a rate
// measured in this process.
//  1. Ingest: results stored per second by the coordinator (SQLite file,
//     gRPC on loopback) from several workers sending trivial results.
//  2. Overhead of `clpsweep run` (embedded coordinator, local worker, the
//     same RPCs as the service) over a plain loop of the engine's batch on
//     the same points.
// Usage: clpsweep_service_bench [--quick]
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/commands.h"
#include "client/sweep_file.h"
#include "clpsweep/v1/clpsweep.grpc.pb.h"
#include "engine/batch.h"
#include "engine/version.h"
#include "proto/convert.h"
#include "server/coordinator.h"
#include "server/service.h"
#include "server/store.h"

namespace clpsweep {
namespace {

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Workers that lease and complete jobs with canned results, as fast as the
// coordinator lets them.
double IngestRate(int points, int workers, int points_per_job) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / absl::StrCat("clpsweep_ingest_", getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  auto store = server::OpenSqliteStore((dir / "ingest.db").string(), {});
  server::SystemClock clock;
  server::Coordinator coordinator(store->get(), &clock, {});
  server::ServerOptions options;
  options.listen = "127.0.0.1:0";
  options.client_token = "client-token-for-the-bench";
  options.worker_token = "worker-token-for-the-bench";
  auto running = server::StartServer(&coordinator, options);
  if (!running.ok()) {
    std::cerr << running.status() << "\n";
    std::exit(1);
  }
  const std::string spec_json =
      absl::StrCat(R"({"robots": [3], "r": {"start": 0.5, "stop": 2.5, "count": )", points,
                   R"(}, "rho": [0.1], "cycles": 1, "transient_cycles": 0, "points_per_job": )",
                   points_per_job, "}");
  v1::SweepSpec spec = *client::ParseSweepJson(spec_json);
  if (!coordinator.Submit(spec).ok()) std::exit(1);

  // A typical scalar result: every metric, box counts, no arrays.
  engine::PointResult canned;
  canned.status = engine::PointStatus::kOk;
  canned.joints.resize(3);
  for (auto& j : canned.joints) {
    j.dim_c = engine::BoxDimension{1.5, 0.99, {}};
    for (int level = 2; level <= 10; ++level)
      j.dim_c->counts.push_back({level, 1.0 / (1 << level), 100});
  }
  canned.dim_l = 1.1;
  v1::PointResult canned_wire;
  wire::PointResultToProto(canned, &canned_wire);

  const auto start = std::chrono::steady_clock::now();
  std::vector<std::thread> threads;
  for (int w = 0; w < workers; ++w) {
    threads.emplace_back([&, w] {
      auto stub = v1::WorkerService::NewStub(grpc::CreateChannel(
          absl::StrCat("127.0.0.1:", (*running)->port()), grpc::InsecureChannelCredentials()));
      while (true) {
        grpc::ClientContext context;
        context.AddMetadata("authorization", absl::StrCat("Bearer ", options.worker_token));
        v1::LeaseJobsRequest lease;
        lease.set_worker_id(absl::StrCat("bench", w));
        lease.set_engine_version(std::string(engine::EngineVersion()));
        lease.set_max_jobs(4);
        v1::LeaseJobsResponse jobs;
        if (!stub->LeaseJobs(&context, lease, &jobs).ok() || jobs.jobs_size() == 0) return;
        for (const v1::Job& job : jobs.jobs()) {
          grpc::ClientContext done_context;
          done_context.AddMetadata("authorization", absl::StrCat("Bearer ", options.worker_token));
          v1::CompleteJobRequest complete;
          complete.set_worker_id(lease.worker_id());
          complete.set_job_id(job.job_id());
          complete.set_lease_token(job.lease_token());
          complete.set_engine_version(std::string(engine::EngineVersion()));
          for (const v1::PointJob& p : job.points()) {
            v1::PointResult* r = complete.add_results();
            *r = canned_wire;
            r->set_key(p.key());
          }
          v1::CompleteJobResponse ignored;
          stub->CompleteJob(&done_context, complete, &ignored);
        }
      }
    });
  }
  for (std::thread& t : threads) t.join();
  const double elapsed = Seconds(start);
  const int64_t done = coordinator.Get(1)->points_done;
  (*running)->Shutdown(1);
  running->reset();
  std::filesystem::remove_all(dir);
  if (done != points) {
    std::cerr << "ingest: only " << done << " of " << points << " results stored\n";
    std::exit(1);
  }
  return points / elapsed;
}

// `clpsweep run` against RunBatch on the same points; returns the ratio.
double RunOverhead(const std::string& spec_json, double* plain_s, double* run_s) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / absl::StrCat("clpsweep_overhead_", getpid());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string spec_path = (dir / "spec.json").string();
  std::ofstream(spec_path) << spec_json;

  v1::SweepSpec spec = *client::ParseSweepJson(spec_json);
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec);
  absl::StatusOr<std::vector<engine::SweepPoint>> points = engine::ExpandSweep(*sweep, {});
  std::vector<engine::PointSpec> specs;
  for (const engine::SweepPoint& p : *points) specs.push_back(p.spec);
  std::vector<engine::PointResult> results(specs.size());
  auto start = std::chrono::steady_clock::now();
  engine::RunBatch(specs, absl::MakeSpan(results), 0);
  *plain_s = Seconds(start);

  const std::string out = (dir / "out").string();
  const char* argv[] = {"clpsweep", "run", spec_path.c_str(), "--out", out.c_str()};
  std::ostringstream sink, errors;
  start = std::chrono::steady_clock::now();
  const int code = client::RunCli(5, argv, sink, errors);
  *run_s = Seconds(start);
  std::filesystem::remove_all(dir);
  if (code != 0) {
    std::cerr << "run failed: " << errors.str();
    std::exit(1);
  }
  return *run_s / *plain_s;
}

}  // namespace
}  // namespace clpsweep

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  const int points = quick ? 500 : 20000;
  for (int workers : {1, 4}) {
    const double rate = clpsweep::IngestRate(points, workers, 8);
    std::cout << absl::StrFormat("ingest: %d results, %d workers, 8 points/job: %.0f results/s\n",
                                 points, workers, rate);
  }
  const std::string spec =
      quick ? R"({"robots": [3, 4], "r": {"start": 0.5, "stop": 2.5, "step": 0.5},
      "rho": [0.1], "cycles": 20, "transient_cycles": 2})"
            : R"({"robots": [3, 4], "r": {"start": 0.1, "stop": 2.8, "step": 0.1},
      "rho": [0.1], "cycles": 100, "transient_cycles": 10, "analyses": ["DIMENSIONS"]})";
  double plain = 0, run = 0;
  const double ratio = clpsweep::RunOverhead(spec, &plain, &run);
  std::cout << absl::StrFormat(
      "run overhead: plain RunBatch %.3f s, clpsweep run %.3f s, ratio %.4f (%+.1f%%)\n", plain,
      run, ratio, 100 * (ratio - 1));
  return 0;
}
