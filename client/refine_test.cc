#include "client/refine.h"

#include <cmath>
#include <random>

#include "gtest/gtest.h"

namespace clpsweep::client {
namespace {

// A regime boundary planted at r_s: the metric is about 1.6 below and 1.1
// above, with seeded noise of +-0.05 (like dim_C's scatter along r).
struct Planted {
  double r_s;
  std::mt19937_64 rng{7};
  double operator()(double r) {
    std::uniform_real_distribution<double> noise(-0.05, 0.05);
    return (r < r_s ? 1.6 : 1.1) + noise(rng);
  }
};

std::vector<Sample> Grid(Planted& f, double lo, double hi, int n) {
  std::vector<Sample> samples;
  for (int i = 0; i < n; ++i) {
    const double r = lo + (hi - lo) * i / (n - 1);
    samples.push_back({r, f(r)});
  }
  return samples;
}

TEST(RefineTest, BracketsAPlantedBoundary) {
  for (double r_s : {0.97, 1.234, 1.5, 2.31}) {
    Planted f{r_s};
    std::vector<Sample> samples = Grid(f, 0.1, 2.8, 10);
    int evaluations = 0;
    auto evaluate = [&](const std::vector<double>& rs) -> absl::StatusOr<std::vector<Sample>> {
      for (double r : rs) samples.push_back({r, f(r)});
      ++evaluations;
      return samples;
    };
    absl::StatusOr<Bracket> bracket = RefineBoundary(samples, 0.01, 30, evaluate);
    ASSERT_TRUE(bracket.ok()) << bracket.status();
    EXPECT_LE(bracket->lo, r_s);
    EXPECT_GE(bracket->hi, r_s);
    EXPECT_LE(bracket->hi - bracket->lo, 0.01);
    EXPECT_NEAR(bracket->left_mean, 1.6, 0.06);
    EXPECT_NEAR(bracket->right_mean, 1.1, 0.06);
    // Bisection: the initial gap of 0.3 m halves each round, 5 rounds.
    EXPECT_LE(evaluations, 6);
  }
}

TEST(RefineTest, HolesAreSkippedAndOneOutlierDoesNotWin) {
  Planted f{1.5};
  std::vector<Sample> samples = Grid(f, 0.1, 2.8, 28);
  samples[3].value.reset();  // a failed point
  samples[20].value = 1.9;   // one wild sample in the upper regime
  absl::StatusOr<Bracket> bracket = BestSplit(samples);
  ASSERT_TRUE(bracket.ok());
  EXPECT_LE(bracket->lo, 1.5);
  EXPECT_GE(bracket->hi, 1.5);
}

TEST(RefineTest, RefusesTooFewPointsAndBadTolerance) {
  EXPECT_FALSE(BestSplit({{1, 1.0}, {2, 2.0}, {3, std::nullopt}}).ok());
  Planted f{1.0};
  auto evaluate = [](const std::vector<double>&) -> absl::StatusOr<std::vector<Sample>> {
    return std::vector<Sample>{};
  };
  EXPECT_FALSE(RefineBoundary(Grid(f, 0.1, 2.8, 10), 0.0, 10, evaluate).ok());
  EXPECT_EQ(RefineBoundary(Grid(f, 0.1, 2.8, 10), 0.01, 0, evaluate).status().code(),
            absl::StatusCode::kDeadlineExceeded);
  // An evaluator that adds nothing cannot refine.
  EXPECT_EQ(RefineBoundary(Grid(f, 0.1, 2.8, 10), 0.01, 10, evaluate).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace clpsweep::client
