#include "engine/excitation.h"

#include <cmath>

#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

TEST(ExcitationTest, DoubletHasItsTwoPulses) {
  ExcitationOptions options;
  options.kind = ExcitationKind::kDoublet;
  options.amplitude = 0.01;
  const std::vector<double> dx = ExcitationSignal(options, 0.001, 2000);
  for (int n = 0; n < 2000; ++n) {
    const double expected = n >= 900 && n < 1000 ? 0.01 : (n >= 1000 && n < 1100 ? -0.01 : 0.0);
    ASSERT_EQ(dx[n], expected) << n;
  }
}

TEST(ExcitationTest, NoiseHasItsMomentsAndIsSeeded) {
  ExcitationOptions options;
  options.kind = ExcitationKind::kWhiteNoise;
  options.sigma = 0.002;
  const int n = 200000;
  const std::vector<double> dx = ExcitationSignal(options, 0.001, n);
  double sum = 0, sq = 0, lag = 0;
  for (int i = 0; i < n; ++i) {
    sum += dx[i];
    sq += dx[i] * dx[i];
    if (i > 0) lag += dx[i] * dx[i - 1];
  }
  // Standard errors: mean sigma/sqrt(n) = 4.5e-6, variance sigma^2 sqrt(2/n)
  // = 1.3e-8; five of them bound each check.
  EXPECT_NEAR(sum / n, 0.0, 2.3e-5);
  EXPECT_NEAR(sq / n, 4e-6, 6.5e-8);
  EXPECT_NEAR(lag / n, 0.0, 2.3e-8 * 2);  // white: no lag-1 correlation
  EXPECT_EQ(dx, ExcitationSignal(options, 0.001, n));
  options.seed = 2;
  EXPECT_NE(dx, ExcitationSignal(options, 0.001, n));
}

TEST(ExcitationTest, NoneIsZero) {
  const std::vector<double> dx = ExcitationSignal({}, 0.001, 100);
  for (double v : dx) EXPECT_EQ(v, 0.0);
}

TEST(ExcitationTest, Validation) {
  ExcitationOptions options;
  options.kind = ExcitationKind::kDoublet;
  options.amplitude = -1;
  EXPECT_FALSE(ValidateExcitation(options).ok());
  options.kind = ExcitationKind::kWhiteNoise;
  options.sigma = std::nan("");
  EXPECT_FALSE(ValidateExcitation(options).ok());
  EXPECT_EQ(*ParseExcitationKind("DOUBLET"), ExcitationKind::kDoublet);
  EXPECT_EQ(*ParseChannel("y"), Channel::kY);
  EXPECT_FALSE(ParseChannel("z").ok());
}

}  // namespace
}  // namespace clpsweep::engine
