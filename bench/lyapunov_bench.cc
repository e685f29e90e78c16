// The cost of LYAPUNOV against the simulation alone, in the same process:
// the window simulated with q recorded (what the analysis needs), then
// Benettin's method on the recorded window's tangent maps (m = 1, the
// default). The goal is at most k + 1 times the simulation: k tangent
// vectors, each carried by the map's derivative at O(k) a step for CLP,
// against the step's own O(k). docs/BENCHMARKS.md reports the ratio.
#include <benchmark/benchmark.h>
#include <time.h>

#include "engine/lyapunov.h"
#include "engine/posture.h"
#include "engine/settle.h"
#include "engine/simulate.h"
#include "engine/tangent.h"

namespace clpsweep::engine {
namespace {

constexpr int kCycles = 20;  // 41,888 steps at the default w0 and dt

SimulationRequest WindowRequest(int k) {
  SimulationRequest request;
  request.arm = EqualArm(k);
  request.reference = {1.0, 0.1, 3.0};
  request.q0 = *ArcPosture(request.arm, request.reference.At(0));
  request.window_start = 0;
  request.window_samples = SamplesForCycles(kCycles, 3.0, 0.001);
  request.record_q = true;
  return request;
}

void SetStepCounter(benchmark::State& state, int64_t steps) {
  state.SetItemsProcessed(state.iterations() * steps);
  state.counters["ns_per_step"] =
      benchmark::Counter(static_cast<double>(steps), benchmark::Counter::kIsIterationInvariantRate |
                                                         benchmark::Counter::kInvert);
}

// The baseline: the window, simulated and recorded.
void BM_LyapunovBaselineSimulation(benchmark::State& state) {
  const SimulationRequest request = WindowRequest(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    auto result = Simulate(request);
    benchmark::DoNotOptimize(result);
  }
  SetStepCounter(state, request.window_samples);
}
BENCHMARK(BM_LyapunovBaselineSimulation)->Arg(3)->Arg(16)->Unit(benchmark::kMillisecond);

// LYAPUNOV alone on that window: the tangent maps every step and the QR
// every m steps (args: k, m).
void BM_LyapunovSpectrum(benchmark::State& state) {
  const SimulationRequest request = WindowRequest(static_cast<int>(state.range(0)));
  const SimulationResult window = *Simulate(request);
  LyapunovOptions options;
  options.reorthonormalize_every = static_cast<int>(state.range(1));
  for (auto _ : state) {
    auto spectrum = WindowSpectrum(request.arm, request.resolver, request.reference, request.dt,
                                   window, request.window_start, options);
    benchmark::DoNotOptimize(spectrum);
  }
  SetStepCounter(state, request.window_samples);
}
BENCHMARK(BM_LyapunovSpectrum)
    ->Args({3, 1})
    ->Args({3, 2})
    ->Args({16, 1})
    ->Args({16, 2})
    ->Args({16, 4})
    ->Unit(benchmark::kMillisecond);

// The ratio itself, robust to a machine whose load drifts: each iteration
// simulates the window and then computes its spectrum, each timed in CPU
// seconds of this thread, so both see the same conditions; the counter
// `ratio` is the spectrum's total over the simulation's, `goal` k + 1
// (args: k, m).
double ThreadSeconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

void BM_LyapunovAgainstSimulation(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  const SimulationRequest request = WindowRequest(k);
  LyapunovOptions options;
  options.reorthonormalize_every = static_cast<int>(state.range(1));
  double simulation = 0, spectrum = 0;
  for (auto _ : state) {
    const double t0 = ThreadSeconds();
    auto window = Simulate(request);
    const double t1 = ThreadSeconds();
    auto s = WindowSpectrum(request.arm, request.resolver, request.reference, request.dt, *window,
                            request.window_start, options);
    const double t2 = ThreadSeconds();
    benchmark::DoNotOptimize(s);
    simulation += t1 - t0;
    spectrum += t2 - t1;
  }
  state.counters["ratio"] = spectrum / simulation;
  state.counters["goal"] = k + 1;
}
BENCHMARK(BM_LyapunovAgainstSimulation)->Args({3, 1})->Args({16, 1})->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace clpsweep::engine
