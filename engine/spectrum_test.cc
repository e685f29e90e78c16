#include "engine/spectrum.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <complex>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "engine/dft.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

constexpr double kDt = 0.001;
constexpr double kW0 = 3.0;

SpectrumOptions Options(double f_max, int decimation) {
  SpectrumOptions options;
  options.f_max = f_max;
  options.decimation = decimation;
  return options;
}

// Large enough to keep every bin up to N/2 for the sizes used here.
constexpr double kAllBins = 1e9;

std::vector<double> RandomSignal(uint32_t seed, int n) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.3, 1.0);
  std::vector<double> x(n);
  for (double& v : x) v = normal(rng);
  return x;
}

TEST(SpectrumOptionsTest, DefaultsAreValid) {
  EXPECT_TRUE(ValidateSpectrumOptions(SpectrumOptions{}).ok());
  EXPECT_EQ(SpectrumOptions{}.f_max, 10.0);
  EXPECT_EQ(SpectrumOptions{}.decimation, 1);
}

TEST(SpectrumOptionsTest, RejectsBadOptions) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (double f_max : {0.0, -1.0, nan, inf}) {
    const absl::Status s = ValidateSpectrumOptions(Options(f_max, 1));
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << f_max;
    EXPECT_TRUE(absl::StrContains(s.message(), "f_max")) << s;
  }
  for (int decimation : {0, -3}) {
    const absl::Status s = ValidateSpectrumOptions(Options(10, decimation));
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << decimation;
    EXPECT_TRUE(absl::StrContains(s.message(), "decimation")) << s;
  }
}

TEST(VelocitySpectrumTest, SineAtABinFrequencyLandsInItsBin) {
  constexpr double kAmplitude = 2.5;
  for (int n : {4096, 4095}) {
    for (int bin : {1, 37, 1000}) {
      const double w = 2 * std::numbers::pi * bin / (n * kDt);
      std::vector<double> qd(n);
      for (int k = 0; k < n; ++k) qd[k] = kAmplitude * std::sin(w * (k * kDt));
      absl::StatusOr<Spectrum> s = VelocitySpectrum(qd, kDt, kW0, Options(kAllBins, 1));
      ASSERT_TRUE(s.ok()) << s.status();
      ASSERT_EQ(s->magnitude.size(), static_cast<size_t>(n / 2 + 1));
      ASSERT_EQ(s->ratio.size(), s->magnitude.size());
      EXPECT_NEAR(s->magnitude[bin], kAmplitude / 2, 1e-12 * kAmplitude / 2)
          << "n = " << n << " bin = " << bin;
      EXPECT_NEAR(s->ratio[bin], w / kW0, 1e-12 * w / kW0);
      for (size_t m = 0; m < s->magnitude.size(); ++m) {
        if (m != static_cast<size_t>(bin)) {
          EXPECT_LT(s->magnitude[m], 1e-12) << "m = " << m;
        }
      }
      EXPECT_LT(s->dc, 1e-12);
    }
  }
}

TEST(VelocitySpectrumTest, ConstantIsAllDc) {
  for (double c : {0.75, -1.25}) {
    const std::vector<double> qd(1000, c);
    absl::StatusOr<Spectrum> s = VelocitySpectrum(qd, kDt, kW0, Options(kAllBins, 1));
    ASSERT_TRUE(s.ok()) << s.status();
    EXPECT_NEAR(s->dc, std::abs(c), 1e-15);
    EXPECT_EQ(s->magnitude[0], s->dc);
    EXPECT_EQ(s->ratio[0], 0.0);
    for (size_t m = 1; m < s->magnitude.size(); ++m) EXPECT_LT(s->magnitude[m], 1e-13);
  }
}

TEST(VelocitySpectrumTest, KeepsTheBinsUpToFMax) {
  // 10,000 samples at 1 ms: bins 2 pi / 10 rad/s apart, w/w0 = 0.2094 m, so
  // f_max = 10 keeps m = 0 .. 47.
  const std::vector<double> qd = RandomSignal(1, 10000);
  absl::StatusOr<Spectrum> s = VelocitySpectrum(qd, kDt, kW0, SpectrumOptions{});
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_EQ(s->ratio.size(), 48u);
  ASSERT_EQ(s->magnitude.size(), 48u);
  const std::vector<std::complex<double>> half = RealDft(qd);
  for (size_t m = 0; m < s->ratio.size(); ++m) {
    EXPECT_NEAR(s->ratio[m], 2 * std::numbers::pi * m / (10000 * kDt) / kW0, 1e-13);
    EXPECT_LE(s->ratio[m], 10.0);
    EXPECT_EQ(s->magnitude[m], std::abs(half[m]) / 10000);
  }
  double mean = 0;
  for (double v : qd) mean += v;
  mean /= static_cast<double>(qd.size());
  EXPECT_NEAR(s->dc, std::abs(mean), 1e-13);
  EXPECT_EQ(s->dc, s->magnitude[0]);
}

TEST(VelocitySpectrumTest, DecimationKeepsTheGroupMaxima) {
  const std::vector<double> qd = RandomSignal(2, 5001);
  absl::StatusOr<Spectrum> full = VelocitySpectrum(qd, kDt, kW0, Options(50, 1));
  ASSERT_TRUE(full.ok()) << full.status();
  for (int g : {2, 3, 7, 1000}) {
    absl::StatusOr<Spectrum> s = VelocitySpectrum(qd, kDt, kW0, Options(50, g));
    ASSERT_TRUE(s.ok()) << s.status();
    const size_t groups = (full->magnitude.size() + g - 1) / g;
    ASSERT_EQ(s->magnitude.size(), groups) << "g = " << g;
    ASSERT_EQ(s->ratio.size(), groups);
    for (size_t k = 0; k < groups; ++k) {
      const auto first = full->magnitude.begin() + k * g;
      const auto last = full->magnitude.begin() + std::min((k + 1) * g, full->magnitude.size());
      // max_element returns the first maximum, the documented tie rule.
      const auto best = std::max_element(first, last);
      EXPECT_EQ(s->magnitude[k], *best) << "g = " << g << " group " << k;
      EXPECT_EQ(s->ratio[k], full->ratio[best - full->magnitude.begin()]);
    }
    // DC comes from bin 0 whatever the grouping.
    EXPECT_EQ(s->dc, full->dc);
  }
}

TEST(VelocitySpectrumTest, DecimationReportsTheFrequencyOfTheLine) {
  // A line at bin 10 with groups of 4: the group of bins 8..11 reports bin
  // 10's height and frequency.
  constexpr int kN = 2000;
  std::vector<double> qd(kN);
  for (int k = 0; k < kN; ++k) qd[k] = std::cos(2 * std::numbers::pi * 10 * k / kN);
  absl::StatusOr<Spectrum> full = VelocitySpectrum(qd, kDt, kW0, Options(kAllBins, 1));
  absl::StatusOr<Spectrum> s = VelocitySpectrum(qd, kDt, kW0, Options(kAllBins, 4));
  ASSERT_TRUE(full.ok() && s.ok());
  EXPECT_NEAR(s->magnitude[2], 0.5, 1e-12);
  EXPECT_EQ(s->ratio[2], full->ratio[10]);
}

TEST(VelocitySpectrumTest, SingleSample) {
  const std::vector<double> qd = {-4.0};
  absl::StatusOr<Spectrum> s = VelocitySpectrum(qd, kDt, kW0, SpectrumOptions{});
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->magnitude, std::vector<double>{4.0});
  EXPECT_EQ(s->ratio, std::vector<double>{0.0});
  EXPECT_EQ(s->dc, 4.0);
}

TEST(VelocitySpectrumTest, DeterministicBitForBit) {
  const std::vector<double> qd = RandomSignal(3, 100000);
  absl::StatusOr<Spectrum> a = VelocitySpectrum(qd, kDt, kW0, Options(200, 3));
  absl::StatusOr<Spectrum> b = VelocitySpectrum(qd, kDt, kW0, Options(200, 3));
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->magnitude.size(), b->magnitude.size());
  for (size_t m = 0; m < a->magnitude.size(); ++m) {
    ASSERT_EQ(std::bit_cast<uint64_t>(a->magnitude[m]), std::bit_cast<uint64_t>(b->magnitude[m]));
    ASSERT_EQ(std::bit_cast<uint64_t>(a->ratio[m]), std::bit_cast<uint64_t>(b->ratio[m]));
  }
  EXPECT_EQ(std::bit_cast<uint64_t>(a->dc), std::bit_cast<uint64_t>(b->dc));
}

TEST(VelocitySpectrumTest, RejectsBadInput) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<double> good = {1, 2, 3};
  const std::vector<double> empty;
  const std::vector<double> with_nan = {1, nan, 3};
  const std::vector<double> with_inf = {1, 2, -inf};
  struct Case {
    absl::Span<const double> qd;
    double dt;
    double w0;
    SpectrumOptions options;
    const char* message;
  };
  const Case cases[] = {
      {empty, kDt, kW0, {}, "no samples"},
      {with_nan, kDt, kW0, {}, "qd[1]"},
      {with_inf, kDt, kW0, {}, "qd[2]"},
      {good, 0, kW0, {}, "dt"},
      {good, -kDt, kW0, {}, "dt"},
      {good, nan, kW0, {}, "dt"},
      {good, inf, kW0, {}, "dt"},
      {good, kDt, 0, {}, "w0"},
      {good, kDt, -1, {}, "w0"},
      {good, kDt, nan, {}, "w0"},
      {good, kDt, kW0, Options(0, 1), "f_max"},
      {good, kDt, kW0, Options(10, 0), "decimation"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<Spectrum> s = VelocitySpectrum(c.qd, c.dt, c.w0, c.options);
    ASSERT_FALSE(s.ok()) << c.message;
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument) << c.message;
    EXPECT_TRUE(absl::StrContains(s.status().message(), c.message)) << s.status();
  }
}

}  // namespace
}  // namespace clpsweep::engine
