// clpsweep_dashboard_fill: a SQLite file holding one large, finished sweep
// for the dashboard's time-to-first-plot figure (bench/dashboard_bench.py,
// docs/BENCHMARKS.md). The sweep is submitted through the coordinator (so
// its points and keys are the real ones) and its results are written
// straight into the store: synthetic, of the shape a 3R point of its spec
// has (dim_C, dim_L with its blocks, a 200-bin spectrum per joint), with
// values that vary over r and rho so that the pages have something to draw.
// Computing them with the engine would take hours on a shared machine, and
// the page's time depends on the data's size, not on its values.
// Usage: clpsweep_dashboard_fill --db FILE [--r N] [--rho N]   (N x N points)
#include <cmath>
#include <iostream>
#include <string>
#include <vector>

#include "CLI/CLI.hpp"
#include "server/clock.h"
#include "server/coordinator.h"
#include "server/store.h"

int main(int argc, char** argv) {
  std::string db;
  int nr = 100, nrho = 100;
  CLI::App app{"clpsweep_dashboard_fill: one finished sweep of synthetic results"};
  app.add_option("--db", db, "SQLite file to create")->required();
  app.add_option("--r", nr, "r values")->check(CLI::Range(2, 10000));
  app.add_option("--rho", nrho, "rho values")->check(CLI::Range(1, 10000));
  CLI11_PARSE(app, argc, argv);

  using namespace clpsweep;
  absl::StatusOr<std::unique_ptr<server::Store>> store = server::OpenSqliteStore(db, {});
  if (!store.ok()) {
    std::cerr << store.status() << "\n";
    return 1;
  }
  server::SystemClock clock;
  server::CoordinatorOptions options;
  options.limits.max_points = 100000000;
  server::Coordinator coordinator(store->get(), &clock, options);
  v1::SweepSpec spec;
  spec.set_name("dashboard bench");
  spec.add_robots()->set_joints(3);
  spec.add_resolvers()->set_kind(v1::RESOLVER_CLP);
  spec.mutable_r()->set_start(0.5);
  spec.mutable_r()->set_stop(2.5);
  spec.mutable_r()->set_count(nr);
  spec.mutable_rho()->set_start(0.01);
  spec.mutable_rho()->set_stop(0.45);
  spec.mutable_rho()->set_count(nrho);
  spec.set_cycles(20);
  spec.set_transient_cycles(2);
  spec.set_points_per_job(64);
  spec.add_analyses(v1::ANALYSIS_DIMENSIONS);
  spec.add_analyses(v1::ANALYSIS_SPECTRUM);
  absl::StatusOr<server::SweepInfo> info = coordinator.Submit(spec);
  if (!info.ok()) {
    std::cerr << info.status() << "\n";
    return 1;
  }
  coordinator.AwaitWritten();  // a large sweep's jobs are written after the submission
  int64_t stored = 0;
  for (;;) {
    absl::StatusOr<std::vector<server::LeasedJob>> jobs =
        (*store)->LeaseJobs("fill", 64, 0, clock.Now(), 3600);
    if (!jobs.ok()) {
      std::cerr << jobs.status() << "\n";
      return 1;
    }
    if (jobs->empty()) break;
    for (const server::LeasedJob& job : *jobs) {
      std::vector<server::KeyedResult> results;
      for (const server::PointRef& p : job.points) {
        engine::PointResult r;
        r.status = engine::PointStatus::kOk;
        r.q0 = {0.1, 0.2, 0.3};
        // A regime change along r that moves with rho: the pages' maps and
        // curves have an edge to show.
        const double edge = std::tanh((p.r - 1.2 - p.rho) / 0.08);
        r.regime = edge > 0 ? engine::Regime::kChaotic : engine::Regime::kPeriodic;
        r.settled = r.regime == engine::Regime::kPeriodic;
        r.transient_cycles = 2;
        r.dim_l = 1.3 + 0.4 * edge;
        r.dim_l_blocks = engine::BlockSpread{{}, *r.dim_l - 0.05, *r.dim_l + 0.05, 0.03};
        r.lambda1 = p.r;
        r.lambda2 = p.rho;
        r.joints.resize(3);
        for (int j = 0; j < 3; ++j) {
          engine::JointMetrics& m = r.joints[j];
          m.drift = 1e-3 * (1 + edge);
          m.dc = 0.1 * (j + 1) * p.r;
          m.dim_c.emplace();
          m.dim_c->dim = 1.0 + 0.3 * (edge + 1) + 0.05 * j;
          m.dim_c->r2 = 0.99;
          m.dim_c->stderr_dim = 0.02 + 0.02 * (edge + 1);
          for (int level = 2; level <= 10; ++level) {
            m.dim_c->counts.push_back({level, 1.0 / (1 << level), 100});
          }
          engine::Spectrum s;
          for (int k = 0; k < 200; ++k) {
            s.ratio.push_back(k * 0.05);
            s.magnitude.push_back(std::exp(-0.3 * k * 0.05) * (1 + 0.5 * std::sin(k * p.r)));
          }
          m.spectrum = std::move(s);
        }
        results.push_back({p.key, std::move(r)});
      }
      if (absl::Status s = (*store)->CompleteJob(job.job_id, job.lease_token, "fill", results,
                                                 clock.Now());
          !s.ok()) {
        std::cerr << s << "\n";
        return 1;
      }
      stored += static_cast<int64_t>(results.size());
    }
  }
  std::cout << "sweep " << info->id << ": " << stored << " points\n";
  return 0;
}
