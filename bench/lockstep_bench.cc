// Points in lockstep (engine/lockstep.h) against the one-point kernel, side
// by side in one process, and a whole default point against a naive loop.
//
//   BM_Steps/<kernel>/<k>          ns per step of one run (items: steps of
//                                  every lane), 100,000 steps from the arc
//                                  posture, no sinks (the transient's steps)
//     one_point                    Trajectory::Advance
//     lockstep                     LockstepTrajectories::Advance, every lane
//                                  busy, the widest path, 1 or 2 vectors a
//                                  quantity (LockstepOptions::groups)
//   BM_SettledPoints/<kernel>/<k>  whole settled fig4-like points (CLP, rho
//                                  0.1 m, w0 3 rad/s, 500 cycles, the
//                                  settling transient, box counting only) at
//                                  16 radii above r_s (8 for 16R), through
//                                  RunBatch on one thread; items: points
//     one_point                    each point alone (RunPoint)
//     lockstep                     the batch in lockstep, as the worker runs it
//     lockstep_simulation_only     the same without box counting: the rest
//                                  is the analyses' share
//   BM_DefaultPoint3R/<kernel>     eight default 3R points (r = 1.0 m down to
//                                  0.965 m, everything else at its default),
//                                  items: points
//     one_point, lockstep          through RunBatch on one thread
//     naive                        NaiveClpLoop (bench/naive_loop.h, -O3,
//                                  libm) for the steps each point simulated
//
// Every case's results are the same bits whichever kernel ran them
// (engine/lockstep_test.cc); the settled cases count the points whose
// transient ended PERIODIC (counter `periodic`), so a reader sees that the
// points did settle. For figures to quote: pinned to one core,
//   taskset -c 1 build/bench/clpsweep_lockstep_bench --benchmark_repetitions=3
#include <benchmark/benchmark.h>

#include <cstdint>
#include <vector>

#include "absl/strings/str_cat.h"
#include "bench/naive_loop.h"
#include "engine/batch.h"
#include "engine/lockstep.h"
#include "engine/point.h"
#include "engine/posture.h"
#include "engine/settle.h"
#include "engine/simulate.h"

namespace clpsweep::engine {
namespace {

constexpr int64_t kSteps = 100000;

TrajectoryRequest StepRequest(int k, double r) {
  TrajectoryRequest request;
  request.arm = EqualArm(k);
  request.reference = {r, 0.1, 3.0};
  request.q0 = *ArcPosture(request.arm, request.reference.At(0));
  return request;
}

void BM_StepsOnePoint(benchmark::State& state) {
  const TrajectoryRequest request = StepRequest(static_cast<int>(state.range(0)), 1.5);
  for (auto _ : state) {
    absl::StatusOr<Trajectory> run = Trajectory::Start(request);
    run->Advance(kSteps);
    benchmark::DoNotOptimize(run->q()[0]);
  }
  state.SetItemsProcessed(state.iterations() * kSteps);
}
BENCHMARK(BM_StepsOnePoint)->Name("BM_Steps/one_point")->Arg(3)->Arg(4)->Arg(16);

void BM_StepsLockstep(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  LockstepOptions options;
  options.groups = static_cast<int>(state.range(1));
  absl::StatusOr<LockstepTrajectories> batch = LockstepTrajectories::Create(k, options);
  const int lanes = batch->lanes();
  std::vector<TrajectoryRequest> requests;
  for (int l = 0; l < lanes; ++l) requests.push_back(StepRequest(k, 1.5 + 0.02 * l));
  const std::vector<TrajectorySink> sinks(lanes);
  for (auto _ : state) {
    for (int l = 0; l < lanes; ++l) {
      if (batch->busy(l)) batch->Release(l);
      (void)batch->Start(l, requests[l]);
    }
    batch->Advance(kSteps, sinks);
    benchmark::DoNotOptimize(batch->q(0, 0));
  }
  state.SetItemsProcessed(state.iterations() * kSteps * lanes);
  state.SetLabel(absl::StrCat(VectorIsaName(batch->isa()), " x", lanes));
}
BENCHMARK(BM_StepsLockstep)
    ->Name("BM_Steps/lockstep")
    ->ArgsProduct({{3, 4, 16}, {1, 2}})
    ->ArgNames({"k", "groups"});

// Radii above r_s, where the fig4 points settle.
std::vector<PointSpec> SettledSpecs(int k, bool analyses = true) {
  const int count = k == 16 ? 8 : 16;
  std::vector<PointSpec> specs;
  for (int i = 0; i < count; ++i) {
    PointSpec spec;
    spec.arm = EqualArm(k);
    spec.r = 1.5 + 1.2 * i / count;
    spec.rho = 0.1;
    spec.analyses.dimensions = analyses;
    spec.analyses.spectrum = false;
    spec.analyses.phase_plane = false;
    specs.push_back(spec);
  }
  return specs;
}

void RunPoints(benchmark::State& state, const std::vector<PointSpec>& specs, bool lockstep) {
  BatchOptions options;
  options.threads = 1;
  options.lockstep = lockstep;
  std::vector<PointResult> results(specs.size());
  // One untimed point first: the sample blocks mapped, the plans made
  // (engine_bench.cc's WarmUp says why).
  RunBatch(absl::MakeConstSpan(specs).subspan(0, 1), absl::MakeSpan(results).subspan(0, 1),
           options);
  for (auto _ : state) {
    RunBatch(specs, absl::MakeSpan(results), options);
    benchmark::DoNotOptimize(results);
  }
  int periodic = 0;
  for (const PointResult& r : results) periodic += r.regime == Regime::kPeriodic;
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(specs.size()));
  state.counters["periodic"] = periodic;
}

void BM_SettledPoints(benchmark::State& state, bool lockstep, bool analyses) {
  RunPoints(state, SettledSpecs(static_cast<int>(state.range(0)), analyses), lockstep);
}
BENCHMARK_CAPTURE(BM_SettledPoints, one_point, false, true)
    ->Arg(3)->Arg(4)->Arg(16)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
BENCHMARK_CAPTURE(BM_SettledPoints, lockstep, true, true)
    ->Arg(3)->Arg(4)->Arg(16)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
// The same points without box counting: what is left is the simulation
// (with the window statistics, dim_L and the drift, which the run yields),
// so the difference from `lockstep` is the analyses' share.
BENCHMARK_CAPTURE(BM_SettledPoints, lockstep_simulation_only, true, false)
    ->Arg(3)->Arg(4)->Arg(16)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

std::vector<PointSpec> DefaultSpecs() {
  std::vector<PointSpec> specs;
  for (int i = 0; i < 8; ++i) {
    PointSpec spec;
    spec.r = 1.0 - 0.005 * i;
    specs.push_back(spec);
  }
  return specs;
}

void BM_DefaultPoint3R(benchmark::State& state, int how) {
  const std::vector<PointSpec> specs = DefaultSpecs();
  if (how < 2) {
    RunPoints(state, specs, how == 1);
    return;
  }
  // The naive loop runs the steps each point simulated: its transient and
  // its window.
  std::vector<int64_t> steps;
  std::vector<std::vector<double>> q0;
  for (const PointSpec& spec : specs) {
    const PointResult result = RunPoint(spec);
    steps.push_back(SamplesForCycles(result.transient_cycles + spec.cycles, spec.w0, spec.dt));
    q0.push_back(result.q0);
  }
  int64_t total = 0;
  for (auto _ : state) {
    for (size_t i = 0; i < specs.size(); ++i) {
      std::vector<double> q = q0[i];
      total += bench::NaiveClpLoop(specs[i].arm.links, q, specs[i].r, specs[i].rho, specs[i].w0,
                                   specs[i].dt, steps[i]);
      benchmark::DoNotOptimize(q.data());
    }
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(specs.size()));
  state.counters["steps"] = static_cast<double>(total) / state.iterations();
}
BENCHMARK_CAPTURE(BM_DefaultPoint3R, one_point, 0)
    ->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
BENCHMARK_CAPTURE(BM_DefaultPoint3R, lockstep, 1)
    ->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
BENCHMARK_CAPTURE(BM_DefaultPoint3R, naive, 2)
    ->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

}  // namespace
}  // namespace clpsweep::engine
