// Cost of the per-joint analyses on a default-sized window (about 10^6
// samples: 500 cycles at w0 = 3 rad/s and dt = 1 ms is 1,047,198).
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>
#include <vector>

#include "absl/status/statusor.h"
#include "engine/boxdim.h"
#include "engine/dft.h"
#include "engine/point.h"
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
