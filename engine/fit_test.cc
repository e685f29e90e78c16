#include "engine/fit.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <vector>

#include "absl/status/status.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

// N(0, 1) from a 64-bit Mersenne Twister through Box-Muller written out here,
// because std::normal_distribution differs between standard libraries and the
// tolerances below were set against this exact sequence.
class Gaussian {
 public:
  explicit Gaussian(uint64_t seed) : engine_(seed) {}
  double operator()() {
    const double u1 = Uniform();
    const double u2 = Uniform();
    return std::sqrt(-2 * std::log(u1)) * std::cos(2 * std::numbers::pi * u2);
  }

 private:
  // In (0, 1]: never 0, so the log above is finite.
  double Uniform() { return (static_cast<double>(engine_() >> 11) + 1) * 0x1.0p-53; }
  std::mt19937_64 engine_;
};

// 200 log-spaced frequencies over the range of the paper's Bode diagrams:
// from the lowest bin of a 500-cycle record at w0 = 3 rad/s (2 pi / 1047 s =
// 0.006 rad/s, with margin) to the 100 rad/s of docs/MODEL.md section 5.
std::vector<double> PaperFrequencies() {
  constexpr int kCount = 200;
  std::vector<double> w(kCount);
  const double lo = std::log(0.0019);
  const double hi = std::log(100.0);
  for (int i = 0; i < kCount; ++i) w[i] = std::exp(lo + (hi - lo) * i / (kCount - 1));
  return w;
}

std::vector<double> Magnitudes(const FractionalModel& m, const std::vector<double>& w) {
  std::vector<double> out;
  for (double wi : w) out.push_back(FractionalMagnitude(m, wi));
  return out;
}

double RelativeError(double got, double want) { return std::abs(got - want) / std::abs(want); }

TEST(FractionalMagnitudeTest, AlphaOneIsAFirstOrderLeadLag) {
  const FractionalModel m{.k = 0.96, .a = 0.18, .b = 0.05, .alpha = 1};
  for (double w : {0.001, 0.05, 0.18, 1.0, 37.0}) {
    const double want = 0.96 * std::sqrt(w * w + 0.18 * 0.18) / std::sqrt(w * w + 0.05 * 0.05);
    // cos(pi/2) is 6e-17, not 0, so the two formulas differ by rounding.
    EXPECT_NEAR(FractionalMagnitude(m, w), want, 1e-14 * want) << w;
  }
}

TEST(FractionalMagnitudeTest, AlphaHalfByHand) {
  // (jw)^(1/2) = sqrt(w) e^{i pi/4}: |.. + a|^2 = w + sqrt(2 w) a + a^2.
  const FractionalModel m{.k = 2, .a = 3, .b = 0.5, .alpha = 0.5};
  for (double w : {0.01, 1.0, 4.0, 100.0}) {
    const double want =
        2 * std::sqrt(w + std::sqrt(2 * w) * 3 + 9) / std::sqrt(w + std::sqrt(2 * w) * 0.5 + 0.25);
    EXPECT_NEAR(FractionalMagnitude(m, w), want, 1e-14 * want) << w;
  }
}

TEST(FractionalMagnitudeTest, LimitsAreDcGainAndHighFrequencyGain) {
  const FractionalModel m{.k = 0.43, .a = 101, .b = 0.002, .alpha = 1.26};
  EXPECT_NEAR(FractionalMagnitude(m, 0), 0.43 * 101 / 0.002, 1e-9);
  EXPECT_NEAR(FractionalMagnitude(m, 1e12), 0.43, 1e-6);
}

TEST(FractionalMagnitudeTest, AlphaTwoIsAFiniteResonance) {
  // sin(pi) rounds to 1.2e-16, so the zero at w = sqrt(a) is deep but finite.
  const FractionalModel m{.k = 1, .a = 4, .b = 1, .alpha = 2};
  const double at_zero = FractionalMagnitude(m, 2);
  EXPECT_TRUE(std::isfinite(at_zero));
  EXPECT_LT(at_zero, 1e-12);
  EXPECT_NEAR(FractionalMagnitude(m, 3), std::abs(4 - 9.0) / std::abs(1 - 9.0), 1e-14);
}

// Parameter sets taken from the paper's Tables I-IV (rows named), covering the
// spans the fit must handle: a from 0.003 to 263, b from 0.001 to 0.1, alpha
// from 0.87 to 1.41, and corner frequencies from inside the data range to just
// beyond its top (a = 263.2 at alpha = 1.2 puts w_a at 104 rad/s).
class FractionalRecoveryTest : public testing::TestWithParam<FractionalModel> {};

TEST_P(FractionalRecoveryTest, RecoversNoiseFreeParameters) {
  const FractionalModel truth = GetParam();
  const std::vector<double> w = PaperFrequencies();
  const absl::StatusOr<FractionalFit> fit = FitFractional(w, Magnitudes(truth, w));
  ASSERT_TRUE(fit.ok()) << fit.status();
  // Exact data: the minimum has zero cost and Levenberg-Marquardt converges
  // quadratically onto it, stopping at relative steps of 1e-12 in the log
  // variables. 1e-6 leaves six decades for the conditioning of corners near
  // the data's edge, and is still far below the two digits the tables quote.
  constexpr double kTolerance = 1e-6;
  EXPECT_LT(RelativeError(fit->model.k, truth.k), kTolerance);
  EXPECT_LT(RelativeError(fit->model.a, truth.a), kTolerance);
  EXPECT_LT(RelativeError(fit->model.b, truth.b), kTolerance);
  EXPECT_LT(RelativeError(fit->model.alpha, truth.alpha), kTolerance);
  EXPECT_LT(fit->rms_db, 1e-6);
}

TEST_P(FractionalRecoveryTest, StaysCloseWithMultiplicativeNoise) {
  const FractionalModel truth = GetParam();
  const std::vector<double> w = PaperFrequencies();
  std::vector<double> magnitude = Magnitudes(truth, w);
  // 1% log-normal noise, 0.087 dB: the smoothness of a band-averaged estimate.
  constexpr double kSigma = 0.01;
  Gaussian noise(12345);
  for (double& m : magnitude) m *= std::exp(kSigma * noise());
  const absl::StatusOr<FractionalFit> fit = FitFractional(w, magnitude);
  ASSERT_TRUE(fit.ok()) << fit.status();
  // The fit reaches the noise floor: the residual RMS is sigma sqrt(196/200)
  // in expectation (0.88-1.08 sigma over 30 seeds); a fit stuck in a wrong
  // basin would sit well above it.
  const double noise_db = kSigma * 20 / std::numbers::ln10;
  EXPECT_LT(fit->rms_db, 1.2 * noise_db);
  EXPECT_GT(fit->rms_db, 0.8 * noise_db);
  // The parameters move by their standard errors. Over 30 seeds and these
  // seven sets the worst were 3% on k and a (the zero just past the data's
  // top), 2% on b and 0.8% on alpha; the bounds are about three times that.
  EXPECT_LT(RelativeError(fit->model.k, truth.k), 0.1);
  EXPECT_LT(RelativeError(fit->model.a, truth.a), 0.1);
  EXPECT_LT(RelativeError(fit->model.b, truth.b), 0.06);
  EXPECT_LT(RelativeError(fit->model.alpha, truth.alpha), 0.025);
}

INSTANTIATE_TEST_SUITE_P(
    PaperTables, FractionalRecoveryTest,
    testing::Values(FractionalModel{.k = 0.96, .a = 0.18, .b = 0.05, .alpha = 0.89},    // I q1 .5
                    FractionalModel{.k = 0.50, .a = 0.07, .b = 0.007, .alpha = 1.03},   // I q2 .1
                    FractionalModel{.k = 0.52, .a = 0.86, .b = 0.10, .alpha = 0.87},    // I q3 .5
                    FractionalModel{.k = 0.61, .a = 0.003, .b = 0.001, .alpha = 1.41},  // II q3
                    FractionalModel{.k = 0.04, .a = 0.61, .b = 0.005, .alpha = 1.06},   // II q2
                    FractionalModel{.k = 0.43, .a = 101, .b = 0.002, .alpha = 1.26},    // III q3
                    FractionalModel{.k = 0.07, .a = 263.2, .b = 0.03, .alpha = 1.20}    // IV q2
                    ));

TEST(FitFractionalTest, IsDeterministic) {
  const FractionalModel truth{.k = 0.5, .a = 0.07, .b = 0.007, .alpha = 1.03};
  const std::vector<double> w = PaperFrequencies();
  std::vector<double> magnitude = Magnitudes(truth, w);
  Gaussian noise(7);
  for (double& m : magnitude) m *= std::exp(0.05 * noise());
  const absl::StatusOr<FractionalFit> first = FitFractional(w, magnitude);
  const absl::StatusOr<FractionalFit> second = FitFractional(w, magnitude);
  ASSERT_TRUE(first.ok() && second.ok());
  EXPECT_EQ(first->model.k, second->model.k);
  EXPECT_EQ(first->model.a, second->model.a);
  EXPECT_EQ(first->model.b, second->model.b);
  EXPECT_EQ(first->model.alpha, second->model.alpha);
  EXPECT_EQ(first->rms_db, second->rms_db);
}

TEST(FitFractionalTest, FlatResponseGivesAnAdmissibleModel) {
  // Any a = b fits; the contract only promises a finite, admissible minimiser.
  const std::vector<double> w = PaperFrequencies();
  const std::vector<double> magnitude(w.size(), 0.3);
  const absl::StatusOr<FractionalFit> fit = FitFractional(w, magnitude);
  ASSERT_TRUE(fit.ok()) << fit.status();
  EXPECT_LT(fit->rms_db, 1e-6);
  EXPECT_GT(fit->model.k, 0);
  EXPECT_GT(fit->model.a, 0);
  EXPECT_GT(fit->model.b, 0);
  EXPECT_GT(fit->model.alpha, 0);
  EXPECT_LE(fit->model.alpha, 2);
  for (double wi : w) EXPECT_NEAR(FractionalMagnitude(fit->model, wi), 0.3, 1e-6);
}

TEST(FitFractionalTest, FourPointsAreEnough) {
  const FractionalModel truth{.k = 0.96, .a = 0.18, .b = 0.05, .alpha = 0.89};
  const std::vector<double> w = {0.01, 0.1, 1, 10};
  const absl::StatusOr<FractionalFit> fit = FitFractional(w, Magnitudes(truth, w));
  ASSERT_TRUE(fit.ok()) << fit.status();
  EXPECT_LT(fit->rms_db, 1e-6);
}

TEST(FitFractionalTest, RejectsBadInput) {
  const std::vector<double> w = {0.01, 0.1, 1, 10};
  const std::vector<double> good = {2, 1.5, 1, 0.9};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  auto code = [](absl::Span<const double> x, absl::Span<const double> y) {
    return FitFractional(x, y).status().code();
  };
  EXPECT_EQ(code(std::vector<double>{0.01, 0.1, 1}, std::vector<double>{2, 1.5, 1}),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(w, std::vector<double>{2, 1.5, 1}), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code({}, {}), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(std::vector<double>{0, 0.1, 1, 10}, good), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(std::vector<double>{-1, 0.1, 1, 10}, good), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(std::vector<double>{nan, 0.1, 1, 10}, good), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(std::vector<double>{0.01, 0.1, 1, inf}, good), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(w, std::vector<double>{2, 0, 1, 0.9}), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(w, std::vector<double>{2, -1, 1, 0.9}), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(w, std::vector<double>{2, nan, 1, 0.9}), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(w, std::vector<double>{2, inf, 1, 0.9}), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(FitFractional(w, good).ok());
}

TEST(DcLawTest, ByHand) {
  const DcLawModel m{.a = 465, .b = 0.14, .c = 4.2, .d = 2.2};
  EXPECT_NEAR(DcLaw(m, 1, 0.1), 465 * std::pow(0.1, 2.2) / 1.14, 1e-12);
  EXPECT_NEAR(DcLaw(m, 2, 0.01), 465 * std::pow(0.01, 2.2) / (0.14 + std::pow(2, 4.2)), 1e-15);
}

// The sweep grid of Table V: r over 0.5 .. 2.5 m in steps of 0.1, rho in
// {0.005, 0.01, 0.05, 0.1} m.
std::vector<DcSample> TableVGrid(const DcLawModel& m, const std::vector<double>& rhos) {
  std::vector<DcSample> samples;
  for (double rho : rhos) {
    for (int i = 0; i <= 20; ++i) {
      const double r = 0.5 + 0.1 * i;
      samples.push_back(DcSample{.r = r, .rho = rho, .dc = DcLaw(m, r, rho)});
    }
  }
  return samples;
}

const std::vector<double> kTableVRhos = {0.005, 0.01, 0.05, 0.1};

struct DcLawCase {
  DcLawModel model;
  // Relative tolerance on a, b and c under 2% noise: twice the worst error
  // over 100 seeds. It differs by case because a, b and c trade off against
  // each other wherever r^c stays near b over the whole r range (small c,
  // large b): there the data pin the curve, not the three parameters.
  double noisy_tolerance;
};

class DcLawRecoveryTest : public testing::TestWithParam<DcLawCase> {};

TEST_P(DcLawRecoveryTest, RecoversNoiseFreeParameters) {
  const DcLawModel truth = GetParam().model;
  const absl::StatusOr<DcLawFit> fit = FitDcLaw(TableVGrid(truth, kTableVRhos));
  ASSERT_TRUE(fit.ok()) << fit.status();
  // Exact data, zero-cost minimum, quadratic convergence: as for (21), 1e-6
  // is far above what the solver reaches and far below the tables' digits.
  constexpr double kTolerance = 1e-6;
  EXPECT_LT(RelativeError(fit->model.a, truth.a), kTolerance);
  EXPECT_LT(RelativeError(fit->model.b, truth.b), kTolerance);
  EXPECT_LT(RelativeError(fit->model.c, truth.c), kTolerance);
  EXPECT_LT(RelativeError(fit->model.d, truth.d), kTolerance);
  EXPECT_LT(fit->rms_ln, 1e-8);
  EXPECT_EQ(fit->points, 84);
}

TEST_P(DcLawRecoveryTest, RecoversOneRhoSliceWithDFixed) {
  const DcLawModel truth = GetParam().model;
  for (double rho : kTableVRhos) {
    const absl::StatusOr<DcLawFit> fit = FitDcLaw(TableVGrid(truth, {rho}), truth.d);
    ASSERT_TRUE(fit.ok()) << fit.status();
    EXPECT_EQ(fit->model.d, truth.d);
    EXPECT_LT(RelativeError(fit->model.a, truth.a), 1e-6) << rho;
    EXPECT_LT(RelativeError(fit->model.b, truth.b), 1e-6) << rho;
    EXPECT_LT(RelativeError(fit->model.c, truth.c), 1e-6) << rho;
    EXPECT_EQ(fit->points, 21);
  }
}

TEST_P(DcLawRecoveryTest, StaysCloseWithMultiplicativeNoise) {
  const DcLawModel truth = GetParam().model;
  std::vector<DcSample> samples = TableVGrid(truth, kTableVRhos);
  constexpr double kSigma = 0.02;
  Gaussian noise(99);
  for (DcSample& s : samples) s.dc *= std::exp(kSigma * noise());
  const absl::StatusOr<DcLawFit> fit = FitDcLaw(samples);
  ASSERT_TRUE(fit.ok()) << fit.status();
  // 84 samples, 4 parameters: the residual RMS sits near sigma (0.74-1.16
  // sigma over 100 seeds).
  EXPECT_LT(fit->rms_ln, 1.25 * kSigma);
  EXPECT_GT(fit->rms_ln, 0.65 * kSigma);
  // The fitted curve is within the noise averaged over the samples of the
  // true one: sigma sqrt(4 / 84) = 0.22 sigma RMS in expectation, at most
  // 0.41 sigma over 100 seeds.
  double squares = 0;
  for (const DcSample& s : samples) {
    const double e = std::log(DcLaw(fit->model, s.r, s.rho) / DcLaw(truth, s.r, s.rho));
    squares += e * e;
  }
  EXPECT_LT(std::sqrt(squares / samples.size()), 0.6 * kSigma);
  // d is set by the three decades of rho: at most 0.005 off over 100 seeds.
  EXPECT_LT(std::abs(fit->model.d - truth.d), 0.02);
  const double tolerance = GetParam().noisy_tolerance;
  EXPECT_LT(RelativeError(fit->model.a, truth.a), tolerance);
  EXPECT_LT(RelativeError(fit->model.b, truth.b), tolerance);
  EXPECT_LT(RelativeError(fit->model.c, truth.c), tolerance);
}

// Rows of Table V, and its extreme a = 20 with b = 2.
INSTANTIATE_TEST_SUITE_P(
    PaperTableV, DcLawRecoveryTest,
    testing::Values(DcLawCase{{.a = 465, .b = 0.14, .c = 4.2, .d = 2.2}, 0.1},   // q1, 0.1
                    DcLawCase{{.a = 315, .b = 0.96, .c = 3.2, .d = 1.9}, 0.12},  // q2, 0.005
                    DcLawCase{{.a = 385, .b = 1.93, .c = 1.2, .d = 2.3}, 0.5},   // q3, 0.1
                    DcLawCase{{.a = 235, .b = 0.16, .c = 4.8, .d = 1.9}, 0.1},   // q1, 0.05
                    DcLawCase{{.a = 20, .b = 2.0, .c = 1.6, .d = 2.1}, 0.35}));

TEST(FitDcLawTest, FixedDIsHeldEvenWhenWrong) {
  const DcLawModel truth{.a = 315, .b = 0.96, .c = 3.2, .d = 1.9};
  const absl::StatusOr<DcLawFit> fit = FitDcLaw(TableVGrid(truth, kTableVRhos), 2.5);
  ASSERT_TRUE(fit.ok()) << fit.status();
  EXPECT_EQ(fit->model.d, 2.5);
  EXPECT_GT(fit->rms_ln, 0.1);  // d off by 0.6 over 1.3 decades of rho
}

TEST(FitDcLawTest, MinimumSampleCounts) {
  const DcLawModel truth{.a = 465, .b = 0.14, .c = 4.2, .d = 2.2};
  auto sample = [&](double r, double rho) {
    return DcSample{.r = r, .rho = rho, .dc = DcLaw(truth, r, rho)};
  };
  const std::vector<DcSample> three = {sample(0.5, 0.1), sample(1.5, 0.1), sample(2.5, 0.1)};
  EXPECT_TRUE(FitDcLaw(three, 2.2).ok());
  EXPECT_EQ(FitDcLaw(three).status().code(), absl::StatusCode::kInvalidArgument);
  const std::vector<DcSample> two = {sample(0.5, 0.1), sample(1.5, 0.1)};
  EXPECT_EQ(FitDcLaw(two, 2.2).status().code(), absl::StatusCode::kInvalidArgument);
  const std::vector<DcSample> four = {sample(0.5, 0.1), sample(1.5, 0.1), sample(2.5, 0.1),
                                      sample(1.0, 0.01)};
  EXPECT_TRUE(FitDcLaw(four).ok());
}

TEST(FitDcLawTest, RejectsUnidentifiableGrids) {
  const DcLawModel truth{.a = 465, .b = 0.14, .c = 4.2, .d = 2.2};
  // One rho: d and a are confounded unless d is fixed.
  const std::vector<DcSample> one_rho = TableVGrid(truth, {0.05});
  EXPECT_EQ(FitDcLaw(one_rho).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(FitDcLaw(one_rho, 2.2).ok());
  // Two r: b and c are not both determined.
  std::vector<DcSample> two_r;
  for (double rho : kTableVRhos) {
    for (double r : {1.0, 2.0}) two_r.push_back({.r = r, .rho = rho, .dc = DcLaw(truth, r, rho)});
  }
  EXPECT_EQ(FitDcLaw(two_r).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FitDcLaw(two_r, 2.2).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(FitDcLawTest, RejectsBadValues) {
  const DcLawModel truth{.a = 465, .b = 0.14, .c = 4.2, .d = 2.2};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<DcSample> good = TableVGrid(truth, kTableVRhos);
  for (double bad : {0.0, -1.0, nan, inf}) {
    for (int field = 0; field < 3; ++field) {
      std::vector<DcSample> samples = good;
      (field == 0 ? samples[5].r : field == 1 ? samples[5].rho : samples[5].dc) = bad;
      EXPECT_EQ(FitDcLaw(samples).status().code(), absl::StatusCode::kInvalidArgument)
          << field << " " << bad;
    }
    EXPECT_EQ(FitDcLaw(good, bad).status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
  EXPECT_EQ(FitDcLaw({}).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace clpsweep::engine
