// Kinematics of the planar kR arm (docs/MODEL.md section 1, the paper's (17)-(18)).
//
// Every function is a template on the number of joints K: a fixed K (the
// fast path for small arms, all on the stack) or Eigen::Dynamic (any k up to
// kMaxJoints). Both instantiations run the same scalar loops in the same
// order, never Eigen reductions whose order depends on the vector size, so
// they give the same bits.
//
// The per-step functions are always inlined, and their loops fully unrolled
// for a fixed K (ForEachJoint), so that a simulation step keeps the
// Jacobian in registers instead of passing it through memory between calls.
// Neither changes an operation or its order: with -ffp-contract=off and
// without -ffast-math the compiler may not reassociate or fuse, so the bits
// are those of the plain loops.
//
// Frames and units: the base frame has its origin at joint 1, x along the
// zero of q1, y to its left. Angles are radians, lengths metres; q holds the
// relative joint angles, th_j = q_1 + ... + q_j the absolute ones.
#ifndef CLPSWEEP_ENGINE_KINEMATICS_H_
#define CLPSWEEP_ENGINE_KINEMATICS_H_

#include <cmath>
#include <cstdint>

#include "Eigen/Core"

// Forces inlining where GCC's size heuristics would keep a call.
#define CLPSWEEP_ENGINE_INLINE [[gnu::always_inline]] inline

namespace clpsweep::engine {

// Calls body(i) for i = 0 .. k - 1 in that order: a plain loop for
// K = Eigen::Dynamic, fully unrolled for a fixed K (up to 16, the largest
// fixed kernel; a larger K is unrolled by 16). The pragma needs a literal,
// hence the two branches.
template <int K, typename Body>
CLPSWEEP_ENGINE_INLINE void ForEachJoint(int k, Body&& body) {
  if constexpr (K == Eigen::Dynamic) {
    for (int i = 0; i < k; ++i) body(i);
  } else {
#pragma GCC unroll 16
    for (int i = 0; i < K; ++i) body(i);
  }
}

// The same for i = k - 1 down to 0.
template <int K, typename Body>
CLPSWEEP_ENGINE_INLINE void ForEachJointReversed(int k, Body&& body) {
  if constexpr (K == Eigen::Dynamic) {
    for (int i = k - 1; i >= 0; --i) body(i);
  } else {
#pragma GCC unroll 16
    for (int i = K - 1; i >= 0; --i) body(i);
  }
}

template <int K>
using JointVector = Eigen::Matrix<double, K, 1>;  // k x 1

template <int K>
using TaskJacobian = Eigen::Matrix<double, 2, K>;  // 2 x k, m/rad

// The arm at one configuration: tip position, Jacobian and the 2 x 2
// symmetric J J^T = [[a, b], [b, c]] (m^2).
template <int K>
struct ArmState {
  Eigen::Vector2d tip;       // f(q) in the base frame, m
  TaskJacobian<K> jacobian;  // (18)
  double jjt_a = 0, jjt_b = 0, jjt_c = 0;

  double det() const { return jjt_a * jjt_c - jjt_b * jjt_b; }  // det(J J^T), m^4
};

// The cosines and sines of the absolute angles th_j = q_0 + ... + q_j, from
// the library.
template <int K>
CLPSWEEP_ENGINE_INLINE void AbsoluteAngleTrig(const JointVector<K>& q, JointVector<K>* ct,
                                              JointVector<K>* st) {
  double th = 0;
  ForEachJoint<K>(static_cast<int>(q.size()), [&](int j) {
    th += q[j];
    (*ct)[j] = std::cos(th);
    (*st)[j] = std::sin(th);
  });
}

// Fills `state` for links l and the absolute angles' cosines and sines
// (ct[j], st[j] of th_j = q_0 + ... + q_j): EvaluateArm below takes them from
// the library, the simulation carries them from step to step (TurnAngles).
// REQUIRES: l, ct and st of one size >= 1; `state` sized alike (for
// K = Dynamic the jacobian is resized here when needed).
template <int K>
CLPSWEEP_ENGINE_INLINE void EvaluateArmFromTrig(const JointVector<K>& l, const JointVector<K>& ct,
                                                const JointVector<K>& st, ArmState<K>* state) {
  const int k = static_cast<int>(l.size());
  if (state->jacobian.cols() != k) state->jacobian.resize(2, k);
  TaskJacobian<K>& J = state->jacobian;
  // Suffix sums of the link vectors l_j (cos th_j, sin th_j) give (18):
  // column i is the tip seen from joint i, turned by 90 degrees:
  // J[0][i] = -sum_{j>=i} l_j sin th_j, J[1][i] = sum_{j>=i} l_j cos th_j.
  double sx = 0, sy = 0;
  ForEachJointReversed<K>(k, [&](int i) {
    sx += l[i] * ct[i];
    sy += l[i] * st[i];
    J(0, i) = -sy;
    J(1, i) = sx;
  });
  state->tip = Eigen::Vector2d(sx, sy);  // (17): the suffix sum from joint 1
  double a = 0, b = 0, c = 0;
  ForEachJoint<K>(k, [&](int i) {
    a += J(0, i) * J(0, i);
    b += J(0, i) * J(1, i);
    c += J(1, i) * J(1, i);
  });
  state->jjt_a = a;
  state->jjt_b = b;
  state->jjt_c = c;
}

// Fills `state` for links l and joint angles q.
// REQUIRES: l.size() == q.size() >= 1; `state` sized alike (for K = Dynamic
// the jacobian is resized here when needed).
template <int K>
CLPSWEEP_ENGINE_INLINE void EvaluateArm(const JointVector<K>& l, const JointVector<K>& q,
                                        ArmState<K>* state) {
  JointVector<K> ct(q.size()), st(q.size());
  AbsoluteAngleTrig<K>(q, &ct, &st);
  EvaluateArmFromTrig<K>(l, ct, st, state);
}

// Turns below this (rad) are rotated by the series below; larger ones, and
// non-finite ones, are not (TurnAngles returns false).
inline constexpr double kMaxSeriesTurn = 1.0 / 32;

// A run's carried cos and sin are computed afresh at every sample that is a
// multiple of this, and after any turn too large for the series.
inline constexpr int64_t kTrigAnchor = 64;

// cos(d) - 1 and sin(d) for |d| <= kMaxSeriesTurn by their Taylor series:
// the first omitted terms, d^10 / 10! and d^9 / 9!, are below 2^-60 of the
// result there. cos(d) - 1 rather than cos(d), so that a rotation adds a
// small correction to what it turns instead of rounding it anew.
CLPSWEEP_ENGINE_INLINE void TurnSeries(double d, double* cos_minus_1, double* sin_d) {
  const double d2 = d * d;
  *cos_minus_1 = d2 * (-0.5 + d2 * (1.0 / 24 + d2 * (-1.0 / 720 + d2 * (1.0 / 40320))));
  *sin_d = d + d * d2 * (-1.0 / 6 + d2 * (1.0 / 120 + d2 * (-1.0 / 5040)));
}

// Turns (c, s) = (cos a, sin a) to (cos(a + d), sin(a + d)), given
// cos(d) - 1 and sin(d) (TurnSeries).
CLPSWEEP_ENGINE_INLINE void Turn(double cos_minus_1, double sin_d, double* c, double* s) {
  const double c0 = *c, s0 = *s;
  *c = c0 + (c0 * cos_minus_1 - s0 * sin_d);
  *s = s0 + (s0 * cos_minus_1 + c0 * sin_d);
}

// Turns the absolute angles' (ct, st) by the step's joint increments dq:
// th_j grows by dq_0 + ... + dq_j. False when a turn is too large for the
// series (or not finite); ct and st are then to be computed anew.
template <int K>
CLPSWEEP_ENGINE_INLINE bool TurnAngles(const JointVector<K>& dq, JointVector<K>* ct,
                                       JointVector<K>* st) {
  const int k = static_cast<int>(dq.size());
  bool small = true;
  double turn = 0;
  ForEachJoint<K>(k, [&](int j) {
    turn += dq[j];
    small &= std::abs(turn) <= kMaxSeriesTurn;  // false for NaN
    double cm, sd;
    TurnSeries(turn, &cm, &sd);
    Turn(cm, sd, &(*ct)[j], &(*st)[j]);
  });
  return small;
}

// Eigenvalues lambda_min <= lambda_max of the symmetric [[a, b], [b, c]] in
// closed form; lambda_min is taken as det / lambda_max, which keeps its
// relative accuracy near singular postures where m - d would cancel.
struct Eigenvalues2 {
  double min = 0, max = 0;
};
CLPSWEEP_ENGINE_INLINE Eigenvalues2 SymmetricEigenvalues(double a, double b, double c) {
  const double mean = 0.5 * (a + c);
  const double half_diff = 0.5 * (a - c);
  const double radius = std::sqrt(half_diff * half_diff + b * b);
  Eigenvalues2 e;
  e.max = mean + radius;
  e.min = e.max > 0 ? (a * c - b * b) / e.max : mean - radius;
  return e;
}

// Manipulability mu = sqrt(det(J J^T)), m^2.
template <int K>
double Manipulability(const ArmState<K>& state) {
  const double det = state.det();
  return det > 0 ? std::sqrt(det) : 0.0;
}

// dq = J^T (J J^T + damping I)^{-1} e: the pseudoinverse (8) applied to a
// task-space vector e (m) for damping = 0, damped least squares for
// damping = lambda^2 > 0. Returns rad.
// REQUIRES: det(J J^T + damping I) != 0.
template <int K>
CLPSWEEP_ENGINE_INLINE void ApplyPseudoinverse(const ArmState<K>& state, double damping,
                                               const Eigen::Vector2d& e, JointVector<K>* dq) {
  const double a = state.jjt_a + damping, b = state.jjt_b, c = state.jjt_c + damping;
  const double inv_det = 1.0 / (a * c - b * b);
  const double v0 = (c * e[0] - b * e[1]) * inv_det;
  const double v1 = (a * e[1] - b * e[0]) * inv_det;
  const int k = static_cast<int>(state.jacobian.cols());
  if (dq->size() != k) dq->resize(k);
  ForEachJoint<K>(k, [&](int i) {
    (*dq)[i] = state.jacobian(0, i) * v0 + state.jacobian(1, i) * v1;
  });
}

// The gradient of mu with respect to q (m^2/rad), in closed form: with
// M = J J^T, d mu / d q_m = (mu / 2) tr(M^{-1} dM/dq_m), and column i of
// dJ/dq_m is (-J[1][max(i,m)], J[0][max(i,m)]) because th_j depends on q_m
// exactly when j >= m. O(k^2).
// REQUIRES: det(J J^T) > 0.
template <int K>
CLPSWEEP_ENGINE_INLINE void ManipulabilityGradient(const ArmState<K>& state,
                                                   JointVector<K>* grad) {
  const TaskJacobian<K>& J = state.jacobian;
  const int k = static_cast<int>(J.cols());
  if (grad->size() != k) grad->resize(k);
  const double det = state.det();
  const double mu = std::sqrt(det);
  // M^{-1} = [[c, -b], [-b, a]] / det.
  const double ia = state.jjt_c / det, ib = -state.jjt_b / det, ic = state.jjt_a / det;
  ForEachJoint<K>(k, [&](int m) {
    // dM = dJ J^T + J dJ^T; accumulate its three distinct entries.
    double da = 0, db = 0, dc = 0;
    ForEachJoint<K>(k, [&](int i) {
      const int s = i > m ? i : m;
      const double d0 = -J(1, s), d1 = J(0, s);
      da += 2 * d0 * J(0, i);
      db += d0 * J(1, i) + J(0, i) * d1;
      dc += 2 * d1 * J(1, i);
    });
    (*grad)[m] = 0.5 * mu * (ia * da + 2 * ib * db + ic * dc);
  });
}

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_KINEMATICS_H_
