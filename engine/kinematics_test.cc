#include "engine/kinematics.h"

#include <cmath>
#include <limits>
#include <random>

#include "Eigen/Eigenvalues"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

using DynVector = JointVector<Eigen::Dynamic>;

DynVector RandomVector(int k, std::mt19937_64& rng, double lo, double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  DynVector v(k);
  for (int i = 0; i < k; ++i) v[i] = u(rng);
  return v;
}

ArmState<Eigen::Dynamic> Evaluate(const DynVector& l, const DynVector& q) {
  ArmState<Eigen::Dynamic> s;
  EvaluateArm<Eigen::Dynamic>(l, q, &s);
  return s;
}

TEST(KinematicsTest, DirectKinematicsMatchesClosedFormFor2R) {
  std::mt19937_64 rng(1);
  for (int trial = 0; trial < 100; ++trial) {
    const DynVector l = RandomVector(2, rng, 0.2, 2.0), q = RandomVector(2, rng, -4, 4);
    const ArmState<Eigen::Dynamic> s = Evaluate(l, q);
    EXPECT_NEAR(s.tip.x(), l[0] * std::cos(q[0]) + l[1] * std::cos(q[0] + q[1]), 1e-14);
    EXPECT_NEAR(s.tip.y(), l[0] * std::sin(q[0]) + l[1] * std::sin(q[0] + q[1]), 1e-14);
  }
}

TEST(KinematicsTest, DirectKinematicsMatchesClosedFormFor3R) {
  std::mt19937_64 rng(2);
  for (int trial = 0; trial < 100; ++trial) {
    const DynVector l = RandomVector(3, rng, 0.2, 2.0), q = RandomVector(3, rng, -4, 4);
    const ArmState<Eigen::Dynamic> s = Evaluate(l, q);
    const double t1 = q[0], t12 = q[0] + q[1], t123 = q[0] + q[1] + q[2];
    EXPECT_NEAR(s.tip.x(), l[0] * std::cos(t1) + l[1] * std::cos(t12) + l[2] * std::cos(t123),
                1e-14);
    EXPECT_NEAR(s.tip.y(), l[0] * std::sin(t1) + l[1] * std::sin(t12) + l[2] * std::sin(t123),
                1e-14);
    // The 3R Jacobian written out from (18).
    EXPECT_NEAR(s.jacobian(0, 2), -l[2] * std::sin(t123), 1e-14);
    EXPECT_NEAR(s.jacobian(1, 1), l[1] * std::cos(t12) + l[2] * std::cos(t123), 1e-14);
    EXPECT_NEAR(s.jacobian(0, 0),
                -(l[0] * std::sin(t1) + l[1] * std::sin(t12) + l[2] * std::sin(t123)), 1e-14);
  }
}

// Central differences have truncation error h^2 |f'''| / 6 ~ 1e-12 * l_T
// and rounding error eps l_T / h ~ 1e-10: 1e-8 leaves margin for both.
TEST(KinematicsTest, JacobianMatchesFiniteDifferences) {
  std::mt19937_64 rng(3);
  for (int k : {2, 3, 4, 7, 16, 64}) {
    const DynVector l = RandomVector(k, rng, 0.1, 1.0), q = RandomVector(k, rng, -3, 3);
    const ArmState<Eigen::Dynamic> s = Evaluate(l, q);
    const double h = 1e-6;
    for (int i = 0; i < k; ++i) {
      DynVector qp = q, qm = q;
      qp[i] += h;
      qm[i] -= h;
      const Eigen::Vector2d d = (Evaluate(l, qp).tip - Evaluate(l, qm).tip) / (2 * h);
      EXPECT_NEAR(s.jacobian(0, i), d.x(), 1e-8) << "k=" << k << " i=" << i;
      EXPECT_NEAR(s.jacobian(1, i), d.y(), 1e-8) << "k=" << k << " i=" << i;
    }
  }
}

TEST(KinematicsTest, PseudoinverseIsARightInverse) {
  std::mt19937_64 rng(4);
  for (int k : {2, 3, 5, 16}) {
    const DynVector l = RandomVector(k, rng, 0.1, 1.0), q = RandomVector(k, rng, -3, 3);
    const ArmState<Eigen::Dynamic> s = Evaluate(l, q);
    // J J# e = e for both unit vectors: J J# = I.
    for (int c = 0; c < 2; ++c) {
      DynVector dq;
      ApplyPseudoinverse<Eigen::Dynamic>(s, 0.0, Eigen::Vector2d::Unit(c), &dq);
      const Eigen::Vector2d back = s.jacobian * dq;
      EXPECT_NEAR(back[c], 1.0, 1e-12);
      EXPECT_NEAR(back[1 - c], 0.0, 1e-12);
    }
    // And J# = J^T (J J^T)^{-1} as Eigen computes it generically.
    const Eigen::MatrixXd J = s.jacobian;
    const Eigen::MatrixXd pinv = J.transpose() * (J * J.transpose()).inverse();
    DynVector dq;
    ApplyPseudoinverse<Eigen::Dynamic>(s, 0.0, Eigen::Vector2d(0.3, -0.7), &dq);
    EXPECT_LT((pinv * Eigen::Vector2d(0.3, -0.7) - dq).norm(), 1e-12);
  }
}

TEST(KinematicsTest, EigenvaluesByHandFor2R) {
  // l = (1, 1), q = (0, pi/2): J = [[-1, -1], [1, 0]], J J^T = [[2, -1], [-1, 1]],
  // whose eigenvalues are (3 -+ sqrt 5) / 2.
  DynVector l(2), q(2);
  l << 1, 1;
  q << 0, M_PI / 2;
  const ArmState<Eigen::Dynamic> s = Evaluate(l, q);
  EXPECT_NEAR(s.jjt_a, 2, 1e-15);
  EXPECT_NEAR(s.jjt_b, -1, 1e-15);
  EXPECT_NEAR(s.jjt_c, 1, 1e-15);
  const Eigenvalues2 e = SymmetricEigenvalues(s.jjt_a, s.jjt_b, s.jjt_c);
  EXPECT_NEAR(e.min, (3 - std::sqrt(5.0)) / 2, 1e-15);
  EXPECT_NEAR(e.max, (3 + std::sqrt(5.0)) / 2, 1e-15);
  // For a square J, mu = |det J| = l1 l2 |sin q2|.
  EXPECT_NEAR(Manipulability(s), 1.0, 1e-15);
}

TEST(KinematicsTest, EigenvaluesMatchEigenSolver) {
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 200; ++trial) {
    const int k = 2 + trial % 10;
    const DynVector l = RandomVector(k, rng, 0.1, 1.0), q = RandomVector(k, rng, -3, 3);
    const ArmState<Eigen::Dynamic> s = Evaluate(l, q);
    const Eigen::Matrix2d m = s.jacobian * s.jacobian.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> solver(m);
    const Eigenvalues2 e = SymmetricEigenvalues(s.jjt_a, s.jjt_b, s.jjt_c);
    EXPECT_NEAR(e.min, solver.eigenvalues()[0], 1e-12 * solver.eigenvalues()[1]);
    EXPECT_NEAR(e.max, solver.eigenvalues()[1], 1e-12 * solver.eigenvalues()[1]);
    EXPECT_NEAR(Manipulability(s), std::sqrt(m.determinant()), 1e-12);
  }
}

TEST(KinematicsTest, ManipulabilityGradientMatchesFiniteDifferences) {
  std::mt19937_64 rng(6);
  for (int k : {2, 3, 4, 9}) {
    const DynVector l = RandomVector(k, rng, 0.2, 1.0), q = RandomVector(k, rng, -2.5, 2.5);
    const ArmState<Eigen::Dynamic> s = Evaluate(l, q);
    DynVector grad;
    ManipulabilityGradient<Eigen::Dynamic>(s, &grad);
    const double h = 1e-6;
    for (int i = 0; i < k; ++i) {
      DynVector qp = q, qm = q;
      qp[i] += h;
      qm[i] -= h;
      const double d =
          (Manipulability(Evaluate(l, qp)) - Manipulability(Evaluate(l, qm))) / (2 * h);
      EXPECT_NEAR(grad[i], d, 1e-7) << "k=" << k << " i=" << i;
    }
    // mu does not depend on the base rotation q1.
    EXPECT_NEAR(grad[0], 0.0, 1e-12);
  }
}

TEST(KinematicsTest, FixedAndDynamicSizesGiveTheSameBits) {
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 50; ++trial) {
    const DynVector l = RandomVector(3, rng, 0.1, 1.0), q = RandomVector(3, rng, -3, 3);
    ArmState<3> fixed;
    EvaluateArm<3>(l, q, &fixed);
    const ArmState<Eigen::Dynamic> dynamic = Evaluate(l, q);
    EXPECT_EQ(fixed.tip, dynamic.tip);
    EXPECT_EQ(Eigen::MatrixXd(fixed.jacobian), Eigen::MatrixXd(dynamic.jacobian));
    EXPECT_EQ(fixed.jjt_a, dynamic.jjt_a);
    EXPECT_EQ(fixed.jjt_b, dynamic.jjt_b);
    EXPECT_EQ(fixed.jjt_c, dynamic.jjt_c);
    JointVector<3> g3;
    DynVector gd;
    ManipulabilityGradient<3>(fixed, &g3);
    ManipulabilityGradient<Eigen::Dynamic>(dynamic, &gd);
    EXPECT_EQ(Eigen::VectorXd(g3), gd);
  }
}

// The series of TurnSeries against the library, over the whole range it is
// used on: cos(d) - 1 against -2 sin^2(d / 2) (which keeps its relative
// accuracy where cos(d) - 1 would cancel) and sin(d), each to a few ulps of
// its own size.
TEST(TurnSeriesTest, MatchesTheLibraryToAFewUlps) {
  for (int i = -1000; i <= 1000; ++i) {
    const double d = kMaxSeriesTurn * i / 1000.0;
    double cm, sd;
    TurnSeries(d, &cm, &sd);
    const double half = std::sin(d / 2);
    const double cm_ref = -2 * half * half;
    EXPECT_NEAR(cm, cm_ref, 8e-16 * std::abs(cm_ref) + 1e-300) << d;
    EXPECT_NEAR(sd, std::sin(d), 4e-16 * std::abs(std::sin(d))) << d;
  }
}

// Carried over 64 steps of random increments (the kernel's kTrigAnchor),
// the cosines and sines stay within the worst case of 64 rotations' rounding
// (about 2 ulps of 1 each: 1.5e-14) of the library's values of the summed
// angles; observed, the largest difference is 8 ulps.
TEST(TurnAnglesTest, StaysWithinRoundingOfTheLibrary) {
  std::mt19937_64 rng(7);
  // Five joints: the absolute turns stay within 5 / 8 of the series limit.
  std::uniform_real_distribution<double> step(-kMaxSeriesTurn / 8, kMaxSeriesTurn / 8);
  constexpr int k = 5;
  for (int trial = 0; trial < 200; ++trial) {
    JointVector<k> q, ct, st, dq;
    double th = 0;
    for (int j = 0; j < k; ++j) {
      q[j] = step(rng) * 40;
      th += q[j];
      ct[j] = std::cos(th);
      st[j] = std::sin(th);
    }
    for (int n = 0; n < 64; ++n) {
      for (int j = 0; j < k; ++j) dq[j] = step(rng);
      ASSERT_TRUE(TurnAngles<k>(dq, &ct, &st));
      q += dq;
    }
    th = 0;
    for (int j = 0; j < k; ++j) {
      th += q[j];
      EXPECT_NEAR(ct[j], std::cos(th), 1.5e-14) << trial << " " << j;
      EXPECT_NEAR(st[j], std::sin(th), 1.5e-14) << trial << " " << j;
    }
  }
  // A turn the series does not cover, or one that is not finite, is
  // reported so that the caller evaluates the angles anew.
  JointVector<2> ct(1, 1), st(0, 0), dq(kMaxSeriesTurn * 0.75, kMaxSeriesTurn * 0.5);
  EXPECT_FALSE(TurnAngles<2>(dq, &ct, &st));  // the second absolute turn is 1.25 x the limit
  dq << std::numeric_limits<double>::quiet_NaN(), 0;
  EXPECT_FALSE(TurnAngles<2>(dq, &ct, &st));
}

}  // namespace
}  // namespace clpsweep::engine
