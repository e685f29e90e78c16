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

TEST(RefineTest, NoBoundaryWhereThereIsOneRegime) {
  // Noise alone, and a smooth trend: no second regime to find.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> noise(-0.05, 0.05);
  std::vector<Sample> flat, trend;
  for (int i = 0; i < 20; ++i) {
    flat.push_back({0.1 + 0.1 * i, 1.04 + noise(rng)});
    trend.push_back({0.1 + 0.1 * i, 5.0 / (0.5 + 0.1 * i)});
  }
  auto never = [](const std::vector<double>&) -> absl::StatusOr<std::vector<Sample>> {
    ADD_FAILURE() << "no point should be added";
    return std::vector<Sample>{};
  };
  EXPECT_EQ(RefineBoundary(flat, 0.01, 10, never).status().code(), absl::StatusCode::kNotFound);
  // Steady to 1e-4 with a step of 1e-3: significant, but no change of regime.
  std::vector<Sample> steady;
  for (int i = 0; i < 20; ++i)
    steady.push_back({0.1 + 0.1 * i, (i < 10 ? 1.041 : 1.040) + 1e-5 * (i % 3)});
  EXPECT_GT(BestSplit(steady)->significance, kMinSignificance);
  EXPECT_EQ(RefineBoundary(steady, 0.01, 10, never).status().code(), absl::StatusCode::kNotFound);
  Planted f{1.2};
  EXPECT_GT(BestSplit(Grid(f, 0.1, 2.8, 10))->significance, 10);
  EXPECT_LT(BestSplit(flat)->significance, kMinSignificance);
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
