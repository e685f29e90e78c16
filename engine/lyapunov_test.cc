#include "engine/lyapunov.h"

#include <cmath>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Dense"
#include "absl/strings/str_cat.h"
#include "engine/point.h"
#include "engine/posture.h"
#include "engine/tangent.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

// The Henon map (x, y) -> (1 - a x^2 + y, b x), its orbit advanced as the
// steps are prepared.
class Henon : public TangentSequence {
 public:
  Henon(double a, double b, int64_t steps) : a_(a), b_(b), steps_(steps) {
    for (int i = 0; i < 1000; ++i) Advance();  // onto the attractor
  }
  int dimension() const override { return 2; }
  int64_t steps() const override { return steps_; }
  bool Prepare(int64_t) override {
    x_at_ = x_;
    Advance();
    return true;
  }
  void Apply(absl::Span<const double> v, absl::Span<double> out) override {
    out[0] = -2 * a_ * x_at_ * v[0] + v[1];
    out[1] = b_ * v[0];
  }

 private:
  void Advance() {
    const double x = 1 - a_ * x_ * x_ + y_;
    y_ = b_ * x_;
    x_ = x;
  }
  double a_, b_;
  int64_t steps_;
  double x_ = 0.1, y_ = 0.1, x_at_ = 0;
};

class Logistic : public TangentSequence {
 public:
  explicit Logistic(int64_t steps) : steps_(steps) {}
  int dimension() const override { return 1; }
  int64_t steps() const override { return steps_; }
  bool Prepare(int64_t) override {
    derivative_ = 4 * (1 - 2 * x_);
    x_ = 4 * x_ * (1 - x_);
    return true;
  }
  void Apply(absl::Span<const double> v, absl::Span<double> out) override {
    out[0] = derivative_ * v[0];
  }

 private:
  int64_t steps_;
  double x_ = 0.2137, derivative_ = 0;
};

// x -> A x for a fixed matrix.
class Linear : public TangentSequence {
 public:
  Linear(Eigen::MatrixXd a, int64_t steps) : a_(std::move(a)), steps_(steps) {}
  int dimension() const override { return static_cast<int>(a_.rows()); }
  int64_t steps() const override { return steps_; }
  bool Prepare(int64_t) override { return true; }
  void Apply(absl::Span<const double> v, absl::Span<double> out) override {
    Eigen::Map<Eigen::VectorXd>(out.data(), out.size()) =
        a_ * Eigen::Map<const Eigen::VectorXd>(v.data(), v.size());
  }

 private:
  Eigen::MatrixXd a_;
  int64_t steps_;
};

// The Henon map at a = 1.4, b = 0.3 has exponents 0.4192 and -1.6232 a step
// (the literature's values, to 4 decimals); det DF = -b, so their sum is
// ln 0.3 at every step, to rounding. Over 10^6 steps the estimate of the
// largest one scatters by about 1e-3.
TEST(BenettinTest, HenonMap) {
  Henon henon(1.4, 0.3, 1000000);
  absl::StatusOr<LyapunovSpectrum> s = Benettin(henon, {});
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_NEAR(s->exponents[0], 0.4192, 3e-3);
  EXPECT_NEAR(s->exponents[1], -1.6232, 3e-3);
  // ln |R_11| + ln |R_22| = ln |det| = ln 0.3 at every step, to a few ulps;
  // what is left is the rounding of the two running sums, which reach
  // 1.6e6 (a double's spacing there is 2.3e-10): over 10^6 additions it
  // wanders by about 1e-7, 1e-13 a step (7.4e-14 measured), so 1e-12. The
  // running estimates obey the same identity at every point kept.
  EXPECT_NEAR(s->exponents[0] + s->exponents[1], std::log(0.3), 1e-12);
  for (size_t t = 0; t < s->convergence_steps.size(); ++t) {
    EXPECT_NEAR(s->convergence[2 * t] + s->convergence[2 * t + 1], std::log(0.3), 1e-12) << t;
  }
  // D_KY = 1 + 0.4192 / 1.6232 = 1.258.
  EXPECT_NEAR(s->kaplan_yorke, 1 + s->exponents[0] / -s->exponents[1], 1e-12);
  EXPECT_NEAR(s->kaplan_yorke, 1.258, 3e-3);
  // The running estimate ends at the result, and blocks scatter.
  ASSERT_EQ(s->convergence_steps.size(), 100u);
  EXPECT_EQ(s->convergence_steps.back(), 1000000);
  EXPECT_EQ(s->convergence[2 * 99], s->exponents[0]);
  EXPECT_GT(s->block_std[0], 0);
  EXPECT_LT(s->block_std[0], 0.01);
}

// The logistic map at r = 4: ln 2 a step.
TEST(BenettinTest, LogisticMap) {
  Logistic logistic(1000000);
  absl::StatusOr<LyapunovSpectrum> s = Benettin(logistic, {});
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_NEAR(s->exponents[0], std::numbers::ln2, 3e-3);
  EXPECT_EQ(s->kaplan_yorke, 1);
}

// An upper-triangular map keeps Y upper triangular, so every R is the map
// itself and the exponents are the logarithms of its diagonal, to rounding,
// in its order; a general matrix with eigenvalues 2, -0.5, 0.1 gives the
// same exponents in the limit.
TEST(BenettinTest, LinearMapsGiveTheirEigenvalues) {
  Eigen::MatrixXd triangular(3, 3);
  triangular << 2, 0.7, -1.3, 0, -0.5, 0.25, 0, 0, 0.1;
  for (int m : {1, 3}) {
    Linear map(triangular, 300);
    LyapunovOptions options;
    options.reorthonormalize_every = m;
    absl::StatusOr<LyapunovSpectrum> s = Benettin(map, options);
    ASSERT_TRUE(s.ok()) << s.status();
    EXPECT_NEAR(s->exponents[0], std::log(2.0), 1e-14) << m;
    EXPECT_NEAR(s->exponents[1], std::log(0.5), 1e-14) << m;
    EXPECT_NEAR(s->exponents[2], std::log(0.1), 1e-14) << m;
    EXPECT_NEAR(s->block_std[0], 0, 1e-14);
  }
  Eigen::MatrixXd p(3, 3);
  p << 1, 0.3, -0.2, 0.5, 1, 0.4, -0.3, 0.2, 1;
  const Eigen::MatrixXd general = p * Eigen::Vector3d(2, -0.5, 0.1).asDiagonal() * p.inverse();
  Linear map(general, 100000);
  absl::StatusOr<LyapunovSpectrum> s = Benettin(map, {});
  ASSERT_TRUE(s.ok());
  // The first steps' transient decays as 1/steps: within 1e-4 after 1e5.
  EXPECT_NEAR(s->exponents[0], std::log(2.0), 1e-4);
  EXPECT_NEAR(s->exponents[1], std::log(0.5), 1e-4);
  EXPECT_NEAR(s->exponents[2], std::log(0.1), 1e-4);
  // The sum is the log-determinant a step, to the rounding of 10^5
  // re-orthonormalisations (about 1e-16 relative each).
  EXPECT_NEAR(s->exponents[0] + s->exponents[1] + s->exponents[2], std::log(0.1), 1e-10);
}

TEST(BenettinTest, KaplanYorke) {
  EXPECT_EQ(KaplanYorke({-0.1, -2}), 0);
  EXPECT_EQ(KaplanYorke({0.5, 0.1}), 2);
  EXPECT_NEAR(KaplanYorke({-1.0, 0.5, -0.25}), 2 + 0.25 / 1.0, 1e-15);  // sorted: 0.5, -0.25, -1
}

TEST(BenettinTest, RefusesBadOptions) {
  Logistic logistic(100);
  LyapunovOptions o;
  o.reorthonormalize_every = 0;
  EXPECT_EQ(Benettin(logistic, o).status().code(), absl::StatusCode::kInvalidArgument);
  o = {};
  o.reorthonormalize_every = 20;  // 100 steps hold 5 re-orthonormalisations, not 10 blocks of one
  const absl::StatusOr<LyapunovSpectrum> s = Benettin(logistic, o);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("too short"), absl::string_view::npos);
  o = {};
  o.blocks = 1;
  EXPECT_FALSE(ValidateLyapunovOptions(o, 1000).ok());
}

// The arm along a recorded window.
struct ArmWindow {
  PointSpec spec;
  SimulationResult sim;
  int64_t start = 0;
};

ArmWindow RecordWindow(int k, double r, ResolverKind kind, int transient, int cycles) {
  ArmWindow w;
  w.spec.arm = EqualArm(k);
  w.spec.r = r;
  w.spec.rho = 0.1;
  w.spec.resolver.kind = kind;
  SimulationRequest request;
  request.arm = w.spec.arm;
  request.reference = {r, 0.1, 3.0};
  request.resolver = w.spec.resolver;
  request.q0 = *ArcPosture(request.arm, request.reference.At(0));
  request.window_start = w.start = SamplesForCycles(transient, 3.0, 0.001);
  request.window_samples = SamplesForCycles(cycles, 3.0, 0.001);
  w.sim = *Simulate(request);
  return w;
}

// The sum of the exponents is the mean of ln |det DF_n| over the window, to
// rounding (the product of the R diagonals is |det| of the product of the
// DF_n): DF_n built column by column from unit vectors, its determinant by
// LU.
TEST(ArmLyapunovTest, SumOfExponentsIsTheMeanLogDeterminant) {
  for (ResolverKind kind : {ResolverKind::kClp, ResolverKind::kGp}) {
    const ArmWindow w = RecordWindow(3, 1.0, kind, 10, 2);
    WindowTangents tangents(w.spec.arm, w.spec.resolver, {1.0, 0.1, 3.0}, 0.001, w.sim, w.start);
    absl::StatusOr<LyapunovSpectrum> s = Benettin(tangents, {});
    ASSERT_TRUE(s.ok()) << s.status();
    WindowTangents again(w.spec.arm, w.spec.resolver, {1.0, 0.1, 3.0}, 0.001, w.sim, w.start);
    double log_det = 0;
    for (int64_t n = 0; n < again.steps(); ++n) {
      ASSERT_TRUE(again.Prepare(n));
      Eigen::Matrix3d df;
      for (int j = 0; j < 3; ++j) {
        Eigen::Vector3d e = Eigen::Vector3d::Zero(), col;
        e[j] = 1;
        again.Apply(absl::MakeConstSpan(e.data(), 3), absl::MakeSpan(col.data(), 3));
        df.col(j) = col;
      }
      log_det += std::log(std::abs(df.determinant()));
    }
    log_det /= static_cast<double>(again.steps());
    const double sum = s->exponents[0] + s->exponents[1] + s->exponents[2];
    EXPECT_NEAR(sum, log_det, 1e-9 * std::abs(log_det)) << ResolverName(kind);
    // The loop tracks the tip: two directions contract almost wholly every
    // step (the task space). The third, the self-motion, is near neutral
    // under CLP, and contracts under GP, which steers the self-motion to a
    // maximum of the manipulability.
    EXPECT_LT(s->exponents[1], -3) << ResolverName(kind);
    EXPECT_LT(s->exponents[2], -3) << ResolverName(kind);
    if (kind == ResolverKind::kClp) {
      EXPECT_GT(s->exponents[0], -0.01);
    } else {
      EXPECT_LT(s->exponents[0], -0.01);
    }
  }
}

// The non-redundant 2R arm has no null space: its motion repeats, and both
// exponents are negative (it settles back onto its orbit).
TEST(ArmLyapunovTest, TwoLinkArmHasNoPositiveExponent) {
  const ArmWindow w = RecordWindow(2, 1.0, ResolverKind::kClp, 10, 20);
  WindowTangents tangents(w.spec.arm, w.spec.resolver, {1.0, 0.1, 3.0}, 0.001, w.sim, w.start);
  absl::StatusOr<LyapunovSpectrum> s = Benettin(tangents, {});
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_LT(s->exponents[0], 0);
  EXPECT_LT(s->exponents[1], 0);
  EXPECT_EQ(s->kaplan_yorke, 0);
}

// m = 2 gives the spectrum of m = 1 (a QR every step, the default) for 3R
// and 16R: in exact arithmetic the R diagonals' products do not depend on m
// at all, so any difference is rounding. Between two QRs the most
// contracted direction shrinks by e^(m lambda_k) (lambda_k about -9.5 a
// step here), while the vector carrying it keeps the rounding of the unit
// vectors it was orthogonalised against (eps = 1.1e-16): its ln R_kk is off
// by up to eps e^(m |lambda_k|), 2e-8 at m = 2, and the mean over the window
// by no more. Hence 1e-8 |lambda_j| (plus 1e-15 for exponents near 0; the
// self-motion exponents are untouched, measured 1e-19). The same bound is
// 3e-4 at m = 3 and above 1 at m = 4, which loses the task-space exponents'
// digits: m = 4 must miss the tolerance, or the check would have no teeth.
TEST(ArmLyapunovTest, SpectrumDoesNotDependOnTheReorthonormalisationInterval) {
  for (const auto& [k, r] : {std::pair{3, 1.5}, std::pair{16, 1.0}}) {
    const ArmWindow w = RecordWindow(k, r, ResolverKind::kClp, 10, 5);
    std::vector<double> every_step;
    for (int m : {1, 2, 4}) {
      WindowTangents tangents(w.spec.arm, w.spec.resolver, {r, 0.1, 3.0}, 0.001, w.sim, w.start);
      LyapunovOptions options;
      options.reorthonormalize_every = m;
      absl::StatusOr<LyapunovSpectrum> s = Benettin(tangents, options);
      ASSERT_TRUE(s.ok()) << s.status() << " k " << k << " m " << m;
      if (m == 1) {
        every_step = s->exponents;
        continue;
      }
      double worst = 0;  // the largest difference over its tolerance
      for (int j = 0; j < k; ++j) {
        const double tolerance = 1e-8 * std::abs(every_step[j]) + 1e-15;
        worst = std::max(worst, std::abs(s->exponents[j] - every_step[j]) / tolerance);
      }
      if (m == 2) {
        EXPECT_LT(worst, 1) << "k " << k;
      } else {
        EXPECT_GT(worst, 1) << "k " << k;
      }
    }
  }
}

// WindowSpectrum, the path a point takes (compiled for the joint count), is
// Benettin on WindowTangents (the general path, k known at run time) bit for
// bit: every exponent, spread, Kaplan-Yorke dimension and running estimate,
// for each joint count it has a path for, one it has not (9: the general
// path again, through the other entry point), every resolver, and m = 1, 2
// and 3 (3 does not divide the window's blocks evenly).
TEST(ArmLyapunovTest, CompiledPathsGiveTheGeneralPathsBits) {
  for (int k : {2, 3, 4, 5, 6, 7, 8, 9, 16}) {
    for (ResolverKind kind :
         {ResolverKind::kClp, ResolverKind::kDls, ResolverKind::kOlp, ResolverKind::kGp}) {
      const ArmWindow w = RecordWindow(k, 1.0, kind, 2, 1);
      ASSERT_EQ(w.sim.status, RunStatus::kOk) << "k " << k;
      for (int m : {1, 2, 3}) {
        LyapunovOptions options;
        options.reorthonormalize_every = m;
        options.convergence_points = 7;
        const CircleReference circle{1.0, 0.1, 3.0};
        WindowTangents tangents(w.spec.arm, w.spec.resolver, circle, 0.001, w.sim, w.start);
        const absl::StatusOr<LyapunovSpectrum> general = Benettin(tangents, options);
        const absl::StatusOr<LyapunovSpectrum> compiled =
            WindowSpectrum(w.spec.arm, w.spec.resolver, circle, 0.001, w.sim, w.start, options);
        const std::string where = absl::StrCat("k ", k, " ", ResolverName(kind), " m ", m);
        ASSERT_TRUE(general.ok()) << general.status() << " " << where;
        ASSERT_TRUE(compiled.ok()) << compiled.status() << " " << where;
        // Vectors of doubles compare equal element by element; the NaN-free
        // values here make == the bitwise comparison (no -0 arises from logs).
        EXPECT_EQ(compiled->exponents, general->exponents) << where;
        EXPECT_EQ(compiled->block_std, general->block_std) << where;
        EXPECT_EQ(compiled->kaplan_yorke, general->kaplan_yorke) << where;
        EXPECT_EQ(compiled->convergence, general->convergence) << where;
        EXPECT_EQ(compiled->convergence_steps, general->convergence_steps) << where;
      }
    }
  }
}

}  // namespace
}  // namespace clpsweep::engine
