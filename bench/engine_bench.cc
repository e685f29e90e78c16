// Cost of the simulation step, of a whole default point and its parts, and
// of a batch of points on one and two threads.
#include <benchmark/benchmark.h>

#include <set>
#include <tuple>
#include <vector>

#include "engine/batch.h"
#include "engine/point.h"
#include "engine/posture.h"
#include "engine/simulate.h"

namespace clpsweep::engine {
namespace {

SimulationRequest StepRequest(int k, ResolverKind kind, Kernel kernel, int64_t samples) {
  SimulationRequest request;
  request.arm = EqualArm(k);
  request.reference = {1.0, 0.1, 3.0};
  request.resolver.kind = kind;
  request.kernel = kernel;
  request.q0 = *ArcPosture(request.arm, request.reference.At(0));
  request.window_samples = samples;
  request.record_q = false;
  return request;
}

// ns per step: the items are steps.
void BM_Step(benchmark::State& state, ResolverKind kind, Kernel kernel) {
  const int64_t samples = 100000;
  const SimulationRequest request =
      StepRequest(static_cast<int>(state.range(0)), kind, kernel, samples);
  for (auto _ : state) {
    auto result = Simulate(request);
    benchmark::DoNotOptimize(result);
  }
  state.SetItemsProcessed(state.iterations() * samples);
  state.counters["ns_per_step"] = benchmark::Counter(
      static_cast<double>(samples),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK_CAPTURE(BM_Step, clp, ResolverKind::kClp, Kernel::kAuto)
    ->Arg(3)
    ->Arg(4)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Step, clp_dynamic, ResolverKind::kClp, Kernel::kDynamic)
    ->Arg(3)
    ->Arg(4)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Step, gp, ResolverKind::kGp, Kernel::kAuto)
    ->Arg(3)
    ->Arg(16)
    ->Unit(benchmark::kMillisecond);

// A whole default point: 10 transient and 500 analysed cycles, every
// analysis on.
// A robot's first point in the process maps its sample blocks afresh (page
// faults worth 2.5 times a 16R simulation here), and its first spectrum
// plans the transform: costs the points after them do not pay. One untimed
// point of each kind comes first, so that a case timed by a single
// iteration (16R at the default --benchmark_min_time) is not that point.
void WarmUp(const PointSpec& spec) {
  static std::set<std::tuple<int, bool, bool, bool>> warmed;
  const AnalysisOptions& a = spec.analyses;
  if (warmed.emplace(spec.arm.joints(), a.dimensions, a.spectrum, a.phase_plane).second) {
    benchmark::DoNotOptimize(RunPoint(spec));
  }
}

void BM_DefaultPoint(benchmark::State& state) {
  PointSpec spec;
  spec.arm = EqualArm(static_cast<int>(state.range(0)));
  spec.r = 1.0;
  spec.rho = 0.1;
  WarmUp(spec);
  for (auto _ : state) {
    PointResult result = RunPoint(spec);
    benchmark::DoNotOptimize(result);
  }
}
BENCHMARK(BM_DefaultPoint)->Arg(3)->Arg(16)->Unit(benchmark::kMillisecond);

// A default point split into its simulation and its analyses: the
// simulation alone (with the window statistics, dim_L and the drift, which
// come from the run itself), then with each analysis of the samples on.
// The analyses' cost is the difference from simulation_only.
enum class Analyses { kNone, kDimensions, kSpectrum, kAll };

void BM_DefaultPointParts(benchmark::State& state, Analyses analyses) {
  PointSpec spec;
  spec.arm = EqualArm(static_cast<int>(state.range(0)));
  spec.r = 1.0;
  spec.rho = 0.1;
  spec.analyses.dimensions = analyses == Analyses::kDimensions || analyses == Analyses::kAll;
  spec.analyses.spectrum = analyses == Analyses::kSpectrum || analyses == Analyses::kAll;
  spec.analyses.phase_plane = analyses == Analyses::kAll;
  WarmUp(spec);
  for (auto _ : state) {
    PointResult result = RunPoint(spec);
    benchmark::DoNotOptimize(result);
  }
}
BENCHMARK_CAPTURE(BM_DefaultPointParts, simulation_only, Analyses::kNone)
    ->Arg(3)->Arg(16)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_DefaultPointParts, with_dimensions, Analyses::kDimensions)
    ->Arg(3)->Arg(16)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_DefaultPointParts, with_spectrum, Analyses::kSpectrum)
    ->Arg(3)->Arg(16)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_DefaultPointParts, with_all, Analyses::kAll)
    ->Arg(3)->Arg(16)->Unit(benchmark::kMillisecond);

// A batch of points on 1 and 2 OpenMP threads: the speed-up is the ratio
// of the two real times (the machine's other load permitting).
void BM_Batch(benchmark::State& state) {
  const int threads = static_cast<int>(state.range(0));
  std::vector<PointSpec> specs;
  for (int i = 0; i < 8; ++i) {
    PointSpec spec;
    spec.arm = EqualArm(3);
    spec.r = 0.5 + 0.25 * i;
    spec.cycles = 100;
    specs.push_back(spec);
  }
  std::vector<PointResult> results(specs.size());
  for (auto _ : state) {
    RunBatch(specs, absl::MakeSpan(results), threads);
    benchmark::DoNotOptimize(results);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(specs.size()));
}
BENCHMARK(BM_Batch)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace clpsweep::engine
