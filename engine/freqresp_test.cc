#include "engine/freqresp.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include "absl/status/status.h"
#include "engine/dft.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

using Complex = std::complex<double>;

constexpr double kDt = 0.001;
constexpr double kTwoPi = 2 * std::numbers::pi;

// N(0, 1) from a 64-bit Mersenne Twister through Box-Muller written out here,
// so the sequence (and what the tolerances were checked against) is the same
// with every standard library.
class Gaussian {
 public:
  explicit Gaussian(uint64_t seed) : engine_(seed) {}
  double operator()() {
    const double u1 = Uniform();
    const double u2 = Uniform();
    return std::sqrt(-2 * std::log(u1)) * std::cos(kTwoPi * u2);
  }

 private:
  double Uniform() { return (static_cast<double>(engine_() >> 11) + 1) * 0x1.0p-53; }
  std::mt19937_64 engine_;
};

// y[n] = c y[n-1] + (1 - c) x[n], a discrete first-order lag with time
// constant tau (s), y[-1] = initial.
struct Lag {
  double c;
  std::vector<double> Run(const std::vector<double>& x, double initial = 0) const {
    std::vector<double> y(x.size());
    double state = initial;
    for (size_t n = 0; n < x.size(); ++n) y[n] = state = c * state + (1 - c) * x[n];
    return y;
  }
  Complex H(double w) const { return (1 - c) / (1.0 - c * std::polar(1.0, -w * kDt)); }
};

Lag LagWithTau(double tau) { return Lag{.c = std::exp(-kDt / tau)}; }

// The doublet of docs/MODEL.md section 5: +amplitude on [0.9, 1.0) s, -amplitude on
// [1.0, 1.1) s.
std::vector<double> Doublet(int64_t n, double amplitude) {
  std::vector<double> x(n, 0.0);
  for (int i = 900; i < 1000; ++i) x[i] = amplitude;
  for (int i = 1000; i < 1100; ++i) x[i] = -amplitude;
  return x;
}

std::vector<double> WhiteNoise(int64_t n, double sigma, uint64_t seed) {
  Gaussian noise(seed);
  std::vector<double> x(n);
  for (double& v : x) v = sigma * noise();
  return x;
}

// The header's band rule, written out again: for each band that holds bins,
// its bin indices.
std::vector<std::vector<int64_t>> ExpectedBands(int64_t n, double dt,
                                                const ResponseOptions& options) {
  const double lo = kTwoPi / (static_cast<double>(n) * dt);
  const double log_ratio = std::log(options.w_max / lo);
  std::vector<std::vector<int64_t>> bands(options.bands);
  for (int64_t m = 1; m <= n / 2 && lo * static_cast<double>(m) <= options.w_max; ++m) {
    const double position = options.bands * (std::log(static_cast<double>(m)) / log_ratio);
    bands[std::min(options.bands - 1, static_cast<int>(std::floor(position)))].push_back(m);
  }
  std::erase_if(bands, [](const std::vector<int64_t>& b) { return b.empty(); });
  return bands;
}

// sum |X_m|^2 H(w_m) / sum |X_m|^2 over the bins: what the H1 estimate of an
// exactly linear response must give.
Complex WeightedResponse(const Lag& lag, const std::vector<Complex>& spectrum_x,
                         const std::vector<int64_t>& bins, double lo) {
  Complex numerator = 0;
  double power = 0;
  for (int64_t m : bins) {
    const double weight = std::norm(spectrum_x[m]);
    numerator += weight * lag.H(lo * static_cast<double>(m));
    power += weight;
  }
  return numerator / power;
}

// The shape every estimate must have: one band per group of ExpectedBands,
// with its bin count and mean frequency, in increasing w inside [lo, w_max].
void ExpectBandLayout(const std::vector<ResponseBand>& got, int64_t n, double dt,
                      const ResponseOptions& options) {
  const std::vector<std::vector<int64_t>> expected = ExpectedBands(n, dt, options);
  const double lo = kTwoPi / (static_cast<double>(n) * dt);
  ASSERT_EQ(got.size(), expected.size());
  for (size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].bins, static_cast<int>(expected[i].size())) << i;
    double mean = 0;
    for (int64_t m : expected[i]) mean += static_cast<double>(m);
    mean /= static_cast<double>(expected[i].size());
    EXPECT_NEAR(got[i].w, lo * mean, 1e-12 * got[i].w) << i;
    EXPECT_GE(got[i].w, lo);
    EXPECT_LE(got[i].w, options.w_max);
    if (i > 0) {
      EXPECT_GT(got[i].w, got[i - 1].w);
    }
  }
}

TEST(ValidateResponseOptionsTest, Defaults) {
  EXPECT_TRUE(ValidateResponseOptions({}).ok());
  EXPECT_EQ(ResponseOptions{}.bands, 200);
  EXPECT_EQ(ResponseOptions{}.w_max, 100.0);
}

TEST(ValidateResponseOptionsTest, RejectsBadValues) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (int bands : {0, -3}) {
    EXPECT_EQ(ValidateResponseOptions({.bands = bands}).code(), absl::StatusCode::kInvalidArgument);
  }
  for (double w_max : {0.0, -1.0, nan, inf}) {
    EXPECT_EQ(ValidateResponseOptions({.w_max = w_max}).code(), absl::StatusCode::kInvalidArgument);
  }
}

// A 20 s record after a doublet: the lag (tau = 0.05 s) has decayed to
// e^-380 by the end, so the DFT of y is exactly H times the DFT of x, bin by
// bin, and G must be the H1-weighted mean of H over each band's bins.
TEST(EstimateResponseTest, DoubletThroughALagMatchesTheExactResponse) {
  constexpr int64_t kN = 20000;
  const Lag lag = LagWithTau(0.05);
  const std::vector<double> x = Doublet(kN, 0.01);
  const std::vector<double> y = lag.Run(x);
  const ResponseOptions options;
  const absl::StatusOr<std::vector<ResponseBand>> bands = EstimateResponse(x, y, kDt, options);
  ASSERT_TRUE(bands.ok()) << bands.status();
  ExpectBandLayout(*bands, kN, kDt, options);
  // The lowest bands are narrower than the bin spacing: some are empty and
  // skipped.
  EXPECT_LT(bands->size(), 200u);

  const double lo = kTwoPi / (kN * kDt);
  const std::vector<Complex> spectrum_x = RealDft(x);
  const std::vector<std::vector<int64_t>> groups = ExpectedBands(kN, kDt, options);
  // A band spans a factor q = (w_max / lo)^(1/200) = 1.029 in frequency. For a
  // first-order lag |d ln|H| / d ln w| <= 1 and |d arg H / d ln w| <= 1/2, so
  // every bin of a band is within ln q in ln|H| and ln q / 2 in phase of H at
  // the band's w, and so is their weighted mean G (plus 1e-3 for the
  // second-order shrinking of a mean of complex numbers of spread phase).
  const double log_q = std::log(100 / lo) / 200;
  for (size_t i = 0; i < bands->size(); ++i) {
    const ResponseBand& band = (*bands)[i];
    // Rounding only: the FFT's relative error is ~1e-15 log N.
    const Complex exact = WeightedResponse(lag, spectrum_x, groups[i], lo);
    EXPECT_LT(std::abs(band.g - exact), 1e-9 * std::abs(exact)) << band.w;
    const Complex h = lag.H(band.w);
    EXPECT_LT(std::abs(std::log(std::abs(band.g) / std::abs(h))), log_q + 1e-3) << band.w;
    EXPECT_LT(std::abs(std::arg(band.g / h)), log_q / 2 + 1e-3) << band.w;
    if (band.bins == 1) {
      EXPECT_LT(std::abs(band.g - h), 1e-9 * std::abs(h)) << band.w;
    }
  }
}

// White noise through the same lag, driven periodically (the filter starts in
// the state it ends in) so the DFT relation is again exact: the estimate is
// the weighted mean of H, and within the band-width bound of H at w.
TEST(EstimateResponseTest, PeriodicWhiteNoiseThroughALagMatchesTheExactResponse) {
  constexpr int64_t kN = 1 << 16;
  const Lag lag = LagWithTau(0.05);
  const std::vector<double> x = WhiteNoise(kN, 0.001, 42);
  // One pass to reach the periodic steady state (c^N = e^-1300).
  const std::vector<double> y = lag.Run(x, lag.Run(x).back());
  const ResponseOptions options;
  const absl::StatusOr<std::vector<ResponseBand>> bands = EstimateResponse(x, y, kDt, options);
  ASSERT_TRUE(bands.ok()) << bands.status();
  ExpectBandLayout(*bands, kN, kDt, options);

  const double lo = kTwoPi / (kN * kDt);
  const std::vector<Complex> spectrum_x = RealDft(x);
  const std::vector<std::vector<int64_t>> groups = ExpectedBands(kN, kDt, options);
  const double log_q = std::log(100 / lo) / 200;
  for (size_t i = 0; i < bands->size(); ++i) {
    const ResponseBand& band = (*bands)[i];
    const Complex exact = WeightedResponse(lag, spectrum_x, groups[i], lo);
    EXPECT_LT(std::abs(band.g - exact), 1e-9 * std::abs(exact)) << band.w;
    const Complex h = lag.H(band.w);
    EXPECT_LT(std::abs(std::log(std::abs(band.g) / std::abs(h))), log_q + 1e-3) << band.w;
    EXPECT_LT(std::abs(std::arg(band.g / h)), log_q / 2 + 1e-3) << band.w;
  }
}

// In the periodic steady state DY_m = H_m DX_m exactly, so the power ratio
// is the |DX|^2-weighted RMS of |H| over the band's bins, never below |H1|
// (Cauchy-Schwarz), and both are |H| at the band's frequency to within the
// band's width.
TEST(EstimateResponseTest, PowerRatioOfALinearFilterIsTheWeightedRmsOfItsGain) {
  constexpr int64_t kN = 1 << 16;
  const Lag lag = LagWithTau(0.05);
  const std::vector<double> x = WhiteNoise(kN, 0.001, 7);
  const std::vector<double> y = lag.Run(x, lag.Run(x).back());
  ResponseOptions options;
  options.estimator = ResponseEstimatorKind::kPowerRatio;
  const absl::StatusOr<std::vector<ResponseBand>> ratio = EstimateResponse(x, y, kDt, options);
  options.estimator = ResponseEstimatorKind::kH1;
  const absl::StatusOr<std::vector<ResponseBand>> h1 = EstimateResponse(x, y, kDt, options);
  ASSERT_TRUE(ratio.ok() && h1.ok());
  ExpectBandLayout(*ratio, kN, kDt, options);
  ASSERT_EQ(ratio->size(), h1->size());

  const double lo = kTwoPi / (kN * kDt);
  const std::vector<Complex> spectrum_x = RealDft(x);
  const std::vector<std::vector<int64_t>> groups = ExpectedBands(kN, kDt, options);
  const double log_q = std::log(100 / lo) / 200;
  for (size_t i = 0; i < ratio->size(); ++i) {
    const ResponseBand& band = (*ratio)[i];
    EXPECT_EQ(band.g.imag(), 0.0);
    double weighted = 0, power = 0;
    for (int64_t m : groups[i]) {
      const double weight = std::norm(spectrum_x[m]);
      weighted += weight * std::norm(lag.H(lo * static_cast<double>(m)));
      power += weight;
    }
    const double rms = std::sqrt(weighted / power);
    EXPECT_NEAR(band.g.real(), rms, 1e-9 * rms) << band.w;
    EXPECT_GE(band.g.real() * (1 + 1e-12), std::abs((*h1)[i].g)) << band.w;
    EXPECT_LT(std::abs(std::log(band.g.real() / std::abs(lag.H(band.w)))), log_q + 1e-3);
  }
}

// y = lag(x) + beta (x^2 - sigma^2): for Gaussian white x the quadratic part
// is white, of variance 2 beta^2 sigma^4, and uncorrelated with x. H1 keeps
// the lag alone (the quadratic part averages out, as sqrt(S_nn / S_xx /
// bins)); the power ratio counts it: |G|^2 = |H|^2 + 2 beta^2 sigma^2, here
// |H|^2 + 0.5, to within the chi-square spread of a band's noise power,
// 1 / sqrt(bins). Of 10 bands over the range, the three widest hold 445,
// 1,025 and 2,360 bins.
TEST(EstimateResponseTest, PowerRatioCountsWhatIsUncorrelatedWithTheInputAndH1DoesNot) {
  constexpr int64_t kN = 1 << 18;
  constexpr double kSigma = 0.001, kBeta = 500;
  const Lag lag = LagWithTau(0.05);
  const std::vector<double> x = WhiteNoise(kN, kSigma, 11);
  std::vector<double> y = lag.Run(x, lag.Run(x).back());
  for (int64_t n = 0; n < kN; ++n) y[n] += kBeta * (x[n] * x[n] - kSigma * kSigma);
  ResponseOptions options;
  options.bands = 10;
  options.estimator = ResponseEstimatorKind::kPowerRatio;
  const absl::StatusOr<std::vector<ResponseBand>> ratio = EstimateResponse(x, y, kDt, options);
  options.estimator = ResponseEstimatorKind::kH1;
  const absl::StatusOr<std::vector<ResponseBand>> h1 = EstimateResponse(x, y, kDt, options);
  ASSERT_TRUE(ratio.ok() && h1.ok());
  ASSERT_EQ(ratio->size(), h1->size());
  const double lo = kTwoPi / (kN * kDt);
  const std::vector<Complex> spectrum_x = RealDft(x);
  const std::vector<std::vector<int64_t>> groups = ExpectedBands(kN, kDt, options);
  const double excess = 2 * kBeta * kBeta * kSigma * kSigma;
  int checked = 0;
  for (size_t i = 0; i < ratio->size(); ++i) {
    const int bins = (*ratio)[i].bins;
    if (bins < 250) continue;
    ++checked;
    const Complex h = WeightedResponse(lag, spectrum_x, groups[i], lo);
    double h2 = 0, power = 0;
    for (int64_t m : groups[i]) {
      const double weight = std::norm(spectrum_x[m]);
      h2 += weight * std::norm(lag.H(lo * static_cast<double>(m)));
      power += weight;
    }
    h2 /= power;
    const double spread = 1 / std::sqrt(static_cast<double>(bins));
    // Four standard deviations of each estimate's noise.
    EXPECT_NEAR(std::norm((*ratio)[i].g) - h2, excess, 4 * spread * excess) << bins;
    EXPECT_LT(std::abs((*h1)[i].g - h), 4 * std::sqrt(excess * spread * spread)) << bins;
    EXPECT_GT(std::norm((*ratio)[i].g), std::norm((*h1)[i].g) + 0.5 * excess);
  }
  EXPECT_EQ(checked, 3);
}

// With w_min the bands run from w_min to w_max: bins below it are not used,
// and the band rule is the header's with e_0 = w_min.
TEST(EstimateResponseTest, LowerEdgeStartsTheBands) {
  constexpr int64_t kN = 1 << 15;
  const std::vector<double> x = WhiteNoise(kN, 0.001, 3);
  const std::vector<double> y = LagWithTau(0.1).Run(x);
  ResponseOptions options;
  options.bands = 50;
  options.w_min = 1.0;
  const absl::StatusOr<std::vector<ResponseBand>> bands = EstimateResponse(x, y, kDt, options);
  ASSERT_TRUE(bands.ok());
  const double lo = kTwoPi / (kN * kDt);
  std::vector<std::vector<int64_t>> expected(options.bands);
  for (int64_t m = 1; m <= kN / 2 && lo * static_cast<double>(m) <= options.w_max; ++m) {
    const double w = lo * static_cast<double>(m);
    if (w < options.w_min) continue;
    const double position =
        options.bands * std::log(w / options.w_min) / std::log(options.w_max / options.w_min);
    expected[std::clamp(static_cast<int>(std::floor(position)), 0, options.bands - 1)].push_back(m);
  }
  std::erase_if(expected, [](const std::vector<int64_t>& b) { return b.empty(); });
  ASSERT_EQ(bands->size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ((*bands)[i].bins, static_cast<int>(expected[i].size())) << i;
    EXPECT_GE((*bands)[i].w, options.w_min);
  }
  options.w_min = 200;
  EXPECT_EQ(EstimateResponse(x, y, kDt, options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options.w_min = -1;
  EXPECT_FALSE(ValidateResponseOptions(options).ok());
  EXPECT_EQ(*ParseResponseEstimator("power_ratio"), ResponseEstimatorKind::kPowerRatio);
  EXPECT_EQ(*ParseResponseEstimator("H1"), ResponseEstimatorKind::kH1);
  EXPECT_FALSE(ParseResponseEstimator("welch").ok());
}

// The experiment as it runs: noise over the whole record, filter from rest.
// The record's ends then add a leakage term to each bin,
// DY_m = H_m DX_m - c y[N-1] / (1 - c e^{-i w_m dt}), which relative to H_m DX_m
// is c y[N-1] / ((1 - c) DX_m): about 2% / sqrt(bins) of a band here
// (y[N-1] ~ 0.1 sigma, 1 - c = 0.02, |DX| ~ sigma sqrt(N) = 256 sigma). Bands of
// 10 or more bins must be within 5% of the exact weighted mean of H (over 20
// seeds the worst was 1.8%), and so within 5% plus the band-width bound of H
// at w; single bins may be off by more (up to 30% over those seeds) where
// |DX_m| happens to be small.
TEST(EstimateResponseTest, WhiteNoiseFromRestIsCloseToTheExactResponse) {
  constexpr int64_t kN = 1 << 16;
  const Lag lag = LagWithTau(0.05);
  const std::vector<double> x = WhiteNoise(kN, 0.001, 7);
  const std::vector<double> y = lag.Run(x);
  const ResponseOptions options;
  const absl::StatusOr<std::vector<ResponseBand>> bands = EstimateResponse(x, y, kDt, options);
  ASSERT_TRUE(bands.ok()) << bands.status();
  ExpectBandLayout(*bands, kN, kDt, options);

  const double lo = kTwoPi / (kN * kDt);
  const std::vector<Complex> spectrum_x = RealDft(x);
  const std::vector<std::vector<int64_t>> groups = ExpectedBands(kN, kDt, options);
  const double log_q = std::log(100 / lo) / 200;
  int checked = 0;
  for (size_t i = 0; i < bands->size(); ++i) {
    const ResponseBand& band = (*bands)[i];
    if (band.bins < 10) continue;
    ++checked;
    const Complex exact = WeightedResponse(lag, spectrum_x, groups[i], lo);
    EXPECT_LT(std::abs(std::abs(band.g) / std::abs(exact) - 1), 0.05) << band.w;
    EXPECT_LT(std::abs(std::arg(band.g / exact)), 0.05) << band.w;
    const Complex h = lag.H(band.w);
    EXPECT_LT(std::abs(std::log(std::abs(band.g) / std::abs(h))), log_q + 0.05) << band.w;
  }
  EXPECT_GT(checked, 30);  // the bands above ~28 rad/s
}

TEST(EstimateResponseTest, PureGainIsExact) {
  constexpr int64_t kN = 20000;
  const std::vector<double> x = WhiteNoise(kN, 0.001, 3);
  std::vector<double> y(x.size());
  for (size_t i = 0; i < x.size(); ++i) y[i] = 2 * x[i];
  const absl::StatusOr<std::vector<ResponseBand>> bands = EstimateResponse(x, y, kDt, {});
  ASSERT_TRUE(bands.ok()) << bands.status();
  ASSERT_FALSE(bands->empty());
  for (const ResponseBand& band : *bands) {
    // Scaling by 2 is exact in every rounding of the FFT and of the sums.
    EXPECT_EQ(band.g.real(), 2.0) << band.w;
    EXPECT_EQ(band.g.imag(), 0.0) << band.w;
  }
}

TEST(EstimateResponseTest, LowestBandsHoldSingleBins) {
  constexpr int64_t kN = 20000;
  const std::vector<double> x = WhiteNoise(kN, 1, 5);
  const absl::StatusOr<std::vector<ResponseBand>> bands = EstimateResponse(x, x, kDt, {});
  ASSERT_TRUE(bands.ok()) << bands.status();
  const double lo = kTwoPi / (kN * kDt);
  // A band spans 2.9%, so bins 1 .. 34 each fill a band of their own.
  for (int m = 1; m <= 30; ++m) {
    ASSERT_GT(bands->size(), static_cast<size_t>(m));
    EXPECT_EQ((*bands)[m - 1].bins, 1);
    EXPECT_EQ((*bands)[m - 1].w, lo * m);
    EXPECT_NEAR((*bands)[m - 1].g.real(), 1.0, 1e-15);
  }
}

TEST(EstimateResponseTest, BandsBeyondNyquistAreSkipped) {
  // dt = 0.1 s: the Nyquist frequency is 31.4 rad/s, below w_max.
  constexpr int64_t kN = 1000;
  const std::vector<double> x = WhiteNoise(kN, 1, 11);
  const ResponseOptions options{.bands = 50, .w_max = 100};
  const absl::StatusOr<std::vector<ResponseBand>> bands = EstimateResponse(x, x, 0.1, options);
  ASSERT_TRUE(bands.ok()) << bands.status();
  ExpectBandLayout(*bands, kN, 0.1, options);
  ASSERT_FALSE(bands->empty());
  EXPECT_LE(bands->back().w, std::numbers::pi / 0.1);
  int bins = 0;
  for (const ResponseBand& band : *bands) bins += band.bins;
  EXPECT_EQ(bins, kN / 2);  // every nonzero bin up to Nyquist, once
}

TEST(EstimateResponseTest, OneBandTakesEveryBin) {
  constexpr int64_t kN = 64;
  const std::vector<double> x = WhiteNoise(kN, 1, 13);
  const ResponseOptions options{.bands = 1, .w_max = 1e9};
  const absl::StatusOr<std::vector<ResponseBand>> bands = EstimateResponse(x, x, 1, options);
  ASSERT_TRUE(bands.ok()) << bands.status();
  ASSERT_EQ(bands->size(), 1u);
  EXPECT_EQ((*bands)[0].bins, kN / 2);
  EXPECT_NEAR((*bands)[0].w, kTwoPi / kN * (kN / 2 + 1) / 2.0, 1e-12);
}

TEST(EstimateResponseTest, NoExcitationGivesNoBands) {
  const std::vector<double> x(1000, 0.0);
  const std::vector<double> y = WhiteNoise(1000, 1, 17);
  const absl::StatusOr<std::vector<ResponseBand>> bands = EstimateResponse(x, y, kDt, {});
  ASSERT_TRUE(bands.ok()) << bands.status();
  EXPECT_TRUE(bands->empty());
}

TEST(EstimateResponseTest, IsDeterministic) {
  constexpr int64_t kN = 5000;
  const std::vector<double> x = WhiteNoise(kN, 1, 19);
  const std::vector<double> y = LagWithTau(0.02).Run(x);
  const absl::StatusOr<std::vector<ResponseBand>> first = EstimateResponse(x, y, kDt, {});
  const absl::StatusOr<std::vector<ResponseBand>> second = EstimateResponse(x, y, kDt, {});
  ASSERT_TRUE(first.ok() && second.ok());
  ASSERT_EQ(first->size(), second->size());
  for (size_t i = 0; i < first->size(); ++i) {
    EXPECT_EQ((*first)[i].w, (*second)[i].w);
    EXPECT_EQ((*first)[i].g, (*second)[i].g);
    EXPECT_EQ((*first)[i].bins, (*second)[i].bins);
  }
}

TEST(ResponseEstimatorTest, OneExcitationManyResponsesGivesEstimateResponsesBits) {
  constexpr int64_t kN = 5000;
  const std::vector<double> x = WhiteNoise(kN, 1, 29);
  const absl::StatusOr<ResponseEstimator> estimator = ResponseEstimator::Create(x, kDt, {});
  ASSERT_TRUE(estimator.ok()) << estimator.status();
  for (double tau : {0.005, 0.02, 0.1}) {
    const std::vector<double> y = LagWithTau(tau).Run(x);
    const absl::StatusOr<std::vector<ResponseBand>> alone = EstimateResponse(x, y, kDt, {});
    const absl::StatusOr<std::vector<ResponseBand>> shared = estimator->Estimate(y);
    ASSERT_TRUE(alone.ok() && shared.ok());
    ASSERT_FALSE(alone->empty());
    ASSERT_EQ(alone->size(), shared->size());
    for (size_t i = 0; i < alone->size(); ++i) {
      EXPECT_EQ((*alone)[i].w, (*shared)[i].w);
      EXPECT_EQ((*alone)[i].g, (*shared)[i].g) << tau << " band " << i;
      EXPECT_EQ((*alone)[i].bins, (*shared)[i].bins);
    }
  }
  std::vector<double> broken(kN, 0.0);
  broken[7] = std::numeric_limits<double>::infinity();
  EXPECT_EQ(estimator->Estimate(broken).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(estimator->Estimate(std::vector<double>(kN - 1, 0.0)).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ResponseEstimator::Create(std::vector<double>(3, 1.0), kDt, {}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(EstimateResponseTest, RejectsBadInput) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<double> x = WhiteNoise(100, 1, 23);
  const std::vector<double> y = x;
  auto code = [](absl::Span<const double> dx, absl::Span<const double> dq, double dt,
                 const ResponseOptions& options) {
    return EstimateResponse(dx, dq, dt, options).status().code();
  };
  constexpr auto kInvalid = absl::StatusCode::kInvalidArgument;
  EXPECT_EQ(code(x, std::vector<double>(99, 0.0), kDt, {}), kInvalid);
  EXPECT_EQ(code(std::vector<double>(3, 1.0), std::vector<double>(3, 1.0), kDt, {}), kInvalid);
  EXPECT_EQ(code({}, {}, kDt, {}), kInvalid);
  for (double dt : {0.0, -kDt, nan, inf}) EXPECT_EQ(code(x, y, dt, {}), kInvalid) << dt;
  for (double bad : {nan, inf}) {
    std::vector<double> broken = x;
    broken[50] = bad;
    EXPECT_EQ(code(broken, y, kDt, {}), kInvalid);
    EXPECT_EQ(code(x, broken, kDt, {}), kInvalid);
  }
  EXPECT_EQ(code(x, y, kDt, {.bands = 0}), kInvalid);
  EXPECT_EQ(code(x, y, kDt, {.w_max = nan}), kInvalid);
  // 100 samples of 1 ms: the lowest bin is at 62.8 rad/s.
  EXPECT_EQ(code(x, y, kDt, {.w_max = 60}), kInvalid);
  EXPECT_EQ(code(x, y, kDt, {.w_max = kTwoPi / (100 * kDt)}), kInvalid);
  EXPECT_TRUE(EstimateResponse(x, y, kDt, {.w_max = 70}).ok());
  EXPECT_TRUE(
      EstimateResponse(std::vector<double>(4, 1.0), std::vector<double>(4, 1.0), 1, {}).ok());
}

}  // namespace
}  // namespace clpsweep::engine
