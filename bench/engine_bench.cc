// Cost of the simulation step and of a whole default point.
#include <benchmark/benchmark.h>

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
void BM_DefaultPoint(benchmark::State& state) {
  PointSpec spec;
  spec.arm = EqualArm(static_cast<int>(state.range(0)));
  spec.r = 1.0;
  spec.rho = 0.1;
  for (auto _ : state) {
    PointResult result = RunPoint(spec);
    benchmark::DoNotOptimize(result);
  }
}
BENCHMARK(BM_DefaultPoint)->Arg(3)->Arg(16)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace clpsweep::engine
