#include "engine/tangent.h"

#include <cmath>
#include <random>
#include <vector>

#include "engine/posture.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

constexpr ResolverKind kAllResolvers[] = {ResolverKind::kClp, ResolverKind::kOlp,
                                          ResolverKind::kDls, ResolverKind::kGp};

// F(q) of the step at q, by StepTangent::Step.
std::vector<double> StepAt(StepTangent& t, const std::vector<double>& q,
                           const Eigen::Vector2d& x_now, const Eigen::Vector2d& x_next) {
  EXPECT_TRUE(t.At(q, x_now, x_next));
  std::vector<double> out(q.size());
  t.Step(absl::MakeSpan(out));
  return out;
}

// DF v against central differences (F(q + h v) - F(q - h v)) / 2h, whose
// error is h^2 |F'''| / 6 plus the rounding of F (about 3 m x 1e-16 / h):
// with h = 1e-5 both are below 1e-9 of |v|. The reference x_next is put 5 cm
// off the tip, so that the terms of the derivative that carry the error e
// weigh about 0.05 of the rest instead of 3e-4, and are checked too.
TEST(StepTangentTest, MatchesFiniteDifferencesForEveryResolver) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> unit(-1, 1);
  for (int k : {2, 3, 4, 7, 16}) {
    for (ResolverKind kind : kAllResolvers) {
      SCOPED_TRACE(testing::Message() << "k=" << k << " " << ResolverName(kind));
      const Arm arm = EqualArm(k);
      ResolverOptions resolver;
      resolver.kind = kind;
      const CircleReference circle{1.2, 0.2, 3.0};
      std::vector<double> q = *ArcPosture(arm, circle.At(0));
      for (double& v : q) v += 0.2 * unit(rng);  // off the arc, generic
      StepTangent t(arm, resolver);
      const Eigen::Vector2d x_now = circle.At(0);
      const Eigen::Vector2d x_next = circle.At(0.001) + Eigen::Vector2d(0.03, -0.04);
      for (int trial = 0; trial < 3; ++trial) {
        std::vector<double> v(k);
        for (double& x : v) x = unit(rng);
        ASSERT_TRUE(t.At(q, x_now, x_next));
        std::vector<double> dfv(k);
        t.Apply(v, absl::MakeSpan(dfv));
        const double h = 1e-5;
        std::vector<double> plus = q, minus = q;
        for (int i = 0; i < k; ++i) {
          plus[i] += h * v[i];
          minus[i] -= h * v[i];
        }
        const std::vector<double> fp = StepAt(t, plus, x_now, x_next);
        const std::vector<double> fm = StepAt(t, minus, x_now, x_next);
        double norm = 0, worst = 0, part = 0;
        for (int i = 0; i < k; ++i) {
          const double fd = (fp[i] - fm[i]) / (2 * h);
          norm += v[i] * v[i];
          worst = std::max(worst, std::abs(dfv[i] - fd));
          part = std::max(part, std::abs(dfv[i] - v[i]));
        }
        EXPECT_LT(worst, 1e-8 * std::sqrt(norm)) << "trial " << trial;
        EXPECT_GT(part, 1e-3);  // DF is not the identity: the check has teeth
      }
    }
  }
}

// The step at the arc posture on the circle, where the loop tracks: F(q) is
// what the simulation computes, to the carried trigonometry's rounding.
TEST(StepTangentTest, StepIsTheSimulationsStep) {
  for (ResolverKind kind : kAllResolvers) {
    const Arm arm = EqualArm(3);
    ResolverOptions resolver;
    resolver.kind = kind;
    SimulationRequest request;
    request.arm = arm;
    request.reference = {1.0, 0.1, 3.0};
    request.resolver = resolver;
    request.q0 = *ArcPosture(arm, request.reference.At(0));
    request.window_samples = 1;
    const auto sim = Simulate(request);
    ASSERT_TRUE(sim.ok());
    StepTangent t(arm, resolver);
    ASSERT_TRUE(t.At(request.q0, request.reference.At(0), request.reference.At(0.001)));
    std::vector<double> f(3);
    t.Step(absl::MakeSpan(f));
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(f[j], sim->joint(j)[1], 1e-14) << ResolverName(kind);
  }
}

TEST(StepTangentTest, SingularPostureHasNoDerivative) {
  StepTangent t(EqualArm(3), ResolverOptions{});
  const std::vector<double> straight = {0, 0, 0};
  EXPECT_FALSE(t.At(straight, {3, 0}, {3, 0}));
}

}  // namespace
}  // namespace clpsweep::engine
