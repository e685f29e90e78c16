#include "engine/dft.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <complex>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <thread>
#include <vector>

#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

std::vector<double> RandomSignal(uint32_t seed, int n) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> x(n);
  for (double& v : x) v = normal(rng);
  return x;
}

// O(N^2) reference. The angle is reduced with (m n) mod N in integers, so it
// stays accurate for every m and n.
std::vector<std::complex<double>> NaiveDft(const std::vector<double>& x) {
  const int n = static_cast<int>(x.size());
  std::vector<std::complex<double>> out(n / 2 + 1);
  for (int m = 0; m <= n / 2; ++m) {
    std::complex<double> sum = 0;
    for (int k = 0; k < n; ++k) {
      const double angle = -2 * std::numbers::pi * static_cast<double>((int64_t{m} * k) % n) / n;
      sum += x[k] * std::complex<double>(std::cos(angle), std::sin(angle));
    }
    out[m] = sum;
  }
  return out;
}

// The full spectrum from the half: X[N - m] = conj(X[m]) for a real input.
std::vector<std::complex<double>> MirrorToFull(const std::vector<std::complex<double>>& half,
                                               int n) {
  std::vector<std::complex<double>> full(n);
  for (int m = 0; m < n; ++m) full[m] = m <= n / 2 ? half[m] : std::conj(half[n - m]);
  return full;
}

TEST(RealDftTest, MatchesNaiveDft) {
  // Even, odd, powers of two and primes (FFTW takes a different path for each).
  for (int n : {1, 2, 3, 4, 5, 7, 8, 12, 13, 16, 17, 31, 64, 97, 100, 101, 210}) {
    const std::vector<double> x = RandomSignal(static_cast<uint32_t>(n), n);
    const std::vector<std::complex<double>> fast = RealDft(x);
    const std::vector<std::complex<double>> slow = NaiveDft(x);
    ASSERT_EQ(fast.size(), static_cast<size_t>(n / 2 + 1)) << "n = " << n;
    double scale = 0;
    for (double v : x) scale += std::abs(v);
    for (int m = 0; m <= n / 2; ++m) {
      EXPECT_NEAR(fast[m].real(), slow[m].real(), 1e-13 * scale) << "n = " << n << " m = " << m;
      EXPECT_NEAR(fast[m].imag(), slow[m].imag(), 1e-13 * scale) << "n = " << n << " m = " << m;
    }
  }
}

TEST(RealDftTest, ConjugateSymmetryAtTheEnds) {
  // Bin 0 is real for every N, and so is bin N/2 for even N.
  for (int n : {6, 7, 1024, 1025}) {
    const std::vector<std::complex<double>> spectrum = RealDft(RandomSignal(9, n));
    EXPECT_EQ(spectrum[0].imag(), 0.0);
    if (n % 2 == 0) {
      EXPECT_EQ(spectrum[n / 2].imag(), 0.0);
    }
  }
}

TEST(RealDftTest, Parseval) {
  // sum |x|^2 = (1/N) sum over the full spectrum of |X|^2.
  for (int n : {1000, 1001, 1009, 4096}) {
    const std::vector<double> x = RandomSignal(static_cast<uint32_t>(n) + 17, n);
    const std::vector<std::complex<double>> full = MirrorToFull(RealDft(x), n);
    double time_energy = 0;
    for (double v : x) time_energy += v * v;
    double frequency_energy = 0;
    for (const std::complex<double>& c : full) frequency_energy += std::norm(c);
    frequency_energy /= n;
    EXPECT_NEAR(frequency_energy, time_energy, 1e-12 * time_energy) << "n = " << n;
  }
}

// The lengths below have a prime factor above 1,000 and ask for few bins, so
// RealDft takes the chirp-z transform (checked first): even and odd, one
// prime factor and two.
TEST(RealDftTest, ChirpZMatchesNaiveDft) {
  struct Case {
    int n;
    size_t max_bins;
  };
  for (const Case c : {Case{2 * 3 * 1009, 100}, Case{2 * 2 * 1427, 300}, Case{3 * 1423, 200},
                       Case{5 * 1031, 1}, Case{4099, 0}, Case{2 * 1009 * 1013, 5}}) {
    ASSERT_TRUE(dft_internal::UsesChirpZ(c.n, static_cast<int64_t>(c.max_bins) + 1))
        << "n = " << c.n;
    const std::vector<double> x = RandomSignal(static_cast<uint32_t>(c.n), c.n);
    const std::vector<std::complex<double>> fast = RealDft(x, c.max_bins);
    ASSERT_EQ(fast.size(), c.max_bins + 1) << "n = " << c.n;
    // The naive sum over the bins asked for only.
    double scale = 0;
    for (double v : x) scale += std::abs(v);
    for (size_t m = 0; m <= c.max_bins; ++m) {
      std::complex<double> sum = 0;
      for (int k = 0; k < c.n; ++k) {
        const double angle = -2 * std::numbers::pi *
                             static_cast<double>((int64_t{static_cast<int>(m)} * k) % c.n) / c.n;
        sum += x[k] * std::complex<double>(std::cos(angle), std::sin(angle));
      }
      EXPECT_NEAR(fast[m].real(), sum.real(), 1e-13 * scale) << "n = " << c.n << " m = " << m;
      EXPECT_NEAR(fast[m].imag(), sum.imag(), 1e-13 * scale) << "n = " << c.n << " m = " << m;
    }
    EXPECT_EQ(fast[0].imag(), c.n % 2 == 0 ? 0.0 : fast[0].imag());  // exact for an even n
  }
}

// The default record (500 cycles at w0 = 3 rad/s, dt = 1 ms: N = 2 * 3 *
// 174533) and the bins a spectrum keeps of it, against FFTW's own transform.
// An FFT's error per bin is of order eps log2(N) ||x||_2 (about 5e-12 here);
// the bound allows 16 times that for the chirp multiplications and the
// second transform.
TEST(RealDftTest, ChirpZAgreesWithFftwOnTheDefaultRecord) {
  constexpr int kN = 1047198;
  constexpr size_t kBins = 5002;
  ASSERT_TRUE(dft_internal::UsesChirpZ(kN, kBins + 1));
  const std::vector<double> x = RandomSignal(7, kN);
  const std::vector<std::complex<double>> chirp = RealDft(x, kBins);
  const std::vector<std::complex<double>> fftw = dft_internal::RealDftByFftw(x, kBins + 1);
  ASSERT_EQ(chirp.size(), kBins + 1);
  ASSERT_EQ(fftw.size(), kBins + 1);
  double norm = 0;
  for (double v : x) norm += v * v;
  norm = std::sqrt(norm);
  const double bound = 16 * std::numeric_limits<double>::epsilon() * std::log2(kN) * norm;
  double worst = 0;
  for (size_t m = 0; m <= kBins; ++m) worst = std::max(worst, std::abs(chirp[m] - fftw[m]));
  EXPECT_LT(worst, bound);
  EXPECT_GT(worst, 0.0);  // two methods: not the same bits
}

TEST(RealDftTest, ChirpZOnlyForLargePrimeFactorsAndFewBins) {
  EXPECT_TRUE(dft_internal::UsesChirpZ(1047198, 5003));
  EXPECT_FALSE(dft_internal::UsesChirpZ(1047198, 1047198 / 2 + 1));  // every bin
  EXPECT_FALSE(dft_internal::UsesChirpZ(1 << 20, 5003));             // smooth
  EXPECT_FALSE(dft_internal::UsesChirpZ(3141593, 15003));            // 7 13 19 23 79
  EXPECT_FALSE(dft_internal::UsesChirpZ(2 * 1009, 3));               // short
  EXPECT_TRUE(dft_internal::UsesChirpZ(6283185, 30003));             // 3 5 373 1123, odd
  // The bins may be a quarter of those of the sequence transformed.
  EXPECT_TRUE(dft_internal::UsesChirpZ(4 * 1427, 357));  // even: 2 * 357 - 1 <= 2854 / 4
  EXPECT_FALSE(dft_internal::UsesChirpZ(4 * 1427, 358));
  EXPECT_TRUE(dft_internal::UsesChirpZ(3 * 1423, 1067));  // odd: 1067 <= 4269 / 4
  EXPECT_FALSE(dft_internal::UsesChirpZ(3 * 1423, 1068));
}

// Both methods: 30,030 = 2 3 5 7 11 13 goes to FFTW, 6,054 = 2 3 1009 with
// 101 bins to the chirp-z transform.
TEST(RealDftTest, DeterministicAcrossCallsAndThreads) {
  struct Case {
    int n;
    size_t max_bins;
    bool chirp_z;
  };
  for (const Case c :
       {Case{30030, static_cast<size_t>(-1), false}, Case{2 * 3 * 1009, 100, true}}) {
    const std::vector<double> x = RandomSignal(42, c.n);
    ASSERT_EQ(dft_internal::UsesChirpZ(
                  c.n, static_cast<int64_t>(
                           std::min<size_t>(c.max_bins, static_cast<size_t>(c.n / 2)) + 1)),
              c.chirp_z);
    const std::vector<std::complex<double>> first = RealDft(x, c.max_bins);
    constexpr int kThreads = 4;
    std::vector<std::vector<std::complex<double>>> results(kThreads);
    std::vector<std::thread> threads;
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&x, &results, &c, t] { results[t] = RealDft(x, c.max_bins); });
    }
    for (std::thread& thread : threads) thread.join();
    for (const auto& result : results) {
      ASSERT_EQ(result.size(), first.size());
      for (size_t m = 0; m < first.size(); ++m) {
        ASSERT_EQ(std::bit_cast<uint64_t>(result[m].real()),
                  std::bit_cast<uint64_t>(first[m].real()));
        ASSERT_EQ(std::bit_cast<uint64_t>(result[m].imag()),
                  std::bit_cast<uint64_t>(first[m].imag()));
      }
    }
  }
}

}  // namespace
}  // namespace clpsweep::engine
