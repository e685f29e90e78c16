// Cost of the per-joint analyses on a default-sized window (about 10^6
// samples: 500 cycles at w0 = 3 rad/s and dt = 1 ms is 1,047,198).
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdint>
#include <map>
#include <numbers>
#include <random>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/arm.h"
#include "engine/boxdim.h"
#include "engine/dft.h"
#include "engine/point.h"
#include "engine/posture.h"
#include "engine/simulate.h"
#include "engine/spectrum.h"

namespace clpsweep::engine {
namespace {

constexpr int kSamples = 1000000;

// A Lissajous figure with incommensurate frequencies: smooth, but it fills
// its box densely, like a chaotic joint's phase plane.
void Lissajous(std::vector<double>& x, std::vector<double>& y) {
  x.resize(kSamples);
  y.resize(kSamples);
  for (int n = 0; n < kSamples; ++n) {
    const double t = n * 1e-3;
    x[n] = std::sin(3.0 * t) + 0.3 * std::sin(3.0 * std::sqrt(2.0) * t);
    y[n] = std::cos(3.0 * std::sqrt(5.0) * t) + 0.2 * std::sin(3.0 * std::numbers::pi * t);
  }
}

// One joint's dim_C at the default levels; items are samples.
void BM_BoxCount1M(benchmark::State& state) {
  std::vector<double> x;
  std::vector<double> y;
  Lissajous(x, y);
  BoxCounter counter;
  const BoxCountOptions options;  // j = 2 .. 10
  for (auto _ : state) {
    absl::StatusOr<BoxDimension> dim = counter.Count(x, y, BoxGeometry::kPolyline, options);
    benchmark::DoNotOptimize(dim);
  }
  state.SetItemsProcessed(state.iterations() * kSamples);
}
BENCHMARK(BM_BoxCount1M)->Unit(benchmark::kMillisecond);

// A fig4-like window of a k-R arm (r = 2.1 m, rho = 0.1 m, w0 = 3 rad/s,
// the default 500 cycles, 1,047,198 samples) after 300,000 samples (143
// cycles) of transient: each joint's phase plane (q, qd), qd as the point's
// analyses make it.
struct Window {
  std::vector<std::vector<double>> q;
  std::vector<std::vector<double>> qd;
};

// Null when the run stops before the window's end.
const Window* FigWindow(int k) {
  static std::map<int, Window> windows;
  auto [it, inserted] = windows.try_emplace(k);
  if (!inserted) return it->second.q.empty() ? nullptr : &it->second;
  SimulationRequest request;
  request.arm = EqualArm(k);
  request.reference = {2.1, 0.1, 3.0};
  request.q0 = *ArcPosture(request.arm, request.reference.At(0));
  request.window_start = 300000;
  request.window_samples = SamplesForCycles(500, 3.0, request.dt);
  absl::StatusOr<SimulationResult> sim = Simulate(request);
  if (!sim.ok() || sim->status != RunStatus::kOk) return nullptr;
  const int64_t n = request.window_samples;
  for (int j = 0; j < k; ++j) {
    const absl::Span<const double> q = sim->joint(j);
    it->second.q.emplace_back(q.begin(), q.begin() + n);
    std::vector<double>& qd = it->second.qd.emplace_back(n);
    for (int64_t s = 0; s < n; ++s) qd[s] = (q[s + 1] - q[s]) / request.dt;
  }
  return &it->second;
}

// Every joint's dim_C of FigWindow(arg 0) at the default levels, by the
// counter (arg 1 = 0) or by boxdim_internal::CountWithScalarBoxes (arg 1 =
// 1), the counter as it found each sample's box before it found a block's at
// once: the same bits, side by side. Items are samples (joints times
// window).
void BM_BoxCountWindow(benchmark::State& state) {
  const Window* window = FigWindow(static_cast<int>(state.range(0)));
  if (window == nullptr) {
    state.SkipWithError("the window's run stopped");
    return;
  }
  const bool scalar_boxes = state.range(1) == 1;
  BoxCounter counter;
  const BoxCountOptions options;
  int64_t samples = 0;
  for (auto _ : state) {
    for (size_t j = 0; j < window->q.size(); ++j) {
      absl::StatusOr<BoxDimension> dim =
          scalar_boxes
              ? boxdim_internal::CountWithScalarBoxes(window->q[j], window->qd[j],
                                                      BoxGeometry::kPolyline, options)
              : counter.Count(window->q[j], window->qd[j], BoxGeometry::kPolyline, options);
      benchmark::DoNotOptimize(dim);
      samples += static_cast<int64_t>(window->q[j].size());
    }
  }
  state.SetLabel(scalar_boxes ? "scalar_boxes" : "counter");
  state.SetItemsProcessed(samples);
}
BENCHMARK(BM_BoxCountWindow)->ArgsProduct({{3, 4, 16}, {0, 1}})->Unit(benchmark::kMillisecond);

// One joint's spectrum at the default f_max; items are samples.
void BM_Spectrum1M(benchmark::State& state) {
  std::vector<double> x;
  std::vector<double> y;
  Lissajous(x, y);
  const SpectrumOptions options;
  for (auto _ : state) {
    absl::StatusOr<Spectrum> spectrum = VelocitySpectrum(y, 0.001, 3.0, options);
    benchmark::DoNotOptimize(spectrum);
  }
  state.SetItemsProcessed(state.iterations() * kSamples);
}
BENCHMARK(BM_Spectrum1M)->Unit(benchmark::kMillisecond);

// The bins one joint's spectrum keeps (w/w0 <= 10) of a record of arg 0
// cycles at w0 = 3 rad/s and dt = 1 ms, by RealDft (arg 1 = 0: the chirp-z
// transform where its length has a prime factor above 1,000) or by FFTW's
// real transform of the whole record (arg 1 = 1), side by side. The record
// lengths: 500 cycles 2 3 174533, 1000 5 373 1123, 1500 7 13 19 23 79,
// 2000 2 5 373 1123, 2500 2^2 47 27851, 3000 3 5 373 1123.
void BM_KeptBins(benchmark::State& state) {
  const int cycles = static_cast<int>(state.range(0));
  const bool fftw_only = state.range(1) == 1;
  const int64_t n = SamplesForCycles(cycles, 3.0, 0.001);
  std::mt19937 rng(1);
  std::normal_distribution<double> normal;
  std::vector<double> x(static_cast<size_t>(n));
  for (double& v : x) v = normal(rng);
  const size_t max_bins = static_cast<size_t>(10 * cycles) + 2;  // as VelocitySpectrum asks
  // Untimed: the first call makes the plans and the chirp tables that every
  // later point of a sweep reuses.
  auto first = fftw_only ? dft_internal::RealDftByFftw(x, max_bins + 1) : RealDft(x, max_bins);
  benchmark::DoNotOptimize(first);
  for (auto _ : state) {
    auto bins = fftw_only ? dft_internal::RealDftByFftw(x, max_bins + 1) : RealDft(x, max_bins);
    benchmark::DoNotOptimize(bins);
  }
  state.SetLabel(fftw_only ? "fftw"
                           : (dft_internal::UsesChirpZ(n, static_cast<int64_t>(max_bins) + 1)
                                  ? "chirp-z"
                                  : "fftw (no chirp-z)"));
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_KeptBins)
    ->ArgsProduct({{500, 1000, 1500, 2000, 2500, 3000}, {0, 1}})
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace clpsweep::engine
