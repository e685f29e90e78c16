// Cost of the per-joint analyses on a default-sized window (about 10^6
// samples: 500 cycles at w0 = 3 rad/s and dt = 1 ms is 1,047,198).
#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/boxdim.h"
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

}  // namespace
}  // namespace clpsweep::engine
