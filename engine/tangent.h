// The tangent map of one resolver step (docs/MODEL.md section 3): the
// derivative DF(q_n) of q_(n+1) = F(q_n) with respect to q_n, applied to
// vectors, derived by hand for the planar kR arm.
//
// For CLP, DLS and OLP the step is q' = q + J^T u with u = M^-1 e,
// M = J J^T + lambda^2 I (lambda = 0 but for DLS) and e = x_next - f(q)
// (CLP, DLS) or x_next - x_now (OLP). Along a direction v,
//   DF v = v + dJ^T u + J^T M^-1 (de - dM u),
// with dJ = sum_m v_m dJ/dq_m, dM = dJ J^T + J dJ^T and de = -J v (closed
// loop) or 0 (OLP). Column i of dJ/dq_m is (-J[1][s], J[0][s]), s = max(i, m),
// since th_j depends on q_m exactly when j >= m; so with V_s = v_0 + ... + v_s
// and T_s = sum_(m > s) v_m J[.][m], column i of dJ is (-(J[1][i] V_i + T1_i),
// J[0][i] V_i + T0_i): O(k) for each direction, O(k^2) for k of them.
//
// Summed over the directions, DF = I + B + J^T G for CLP, DLS and OLP:
// dJ^T u = B v with B_sm = w_max(s,m), w = u1 J[0] - u0 J[1], and the 2 x k
// G = M^-1 (-J (closed loop) - D), D v = dM u, whose rows are prefix and
// suffix sums of J weighted by u. At() forms w and G in O(k), so that
// Apply() costs O(k) a direction with no dJ in between: a prefix sum for B,
// two dot products for G.
//
// GP adds k0 (g - J^T M0^-1 J g), g = grad mu, M0 = J J^T; its derivative
// needs the Hessian of mu along v, which takes the second derivatives of J
// (column i of d2J/dq_m dq_n is (-J[0][s], -J[1][s]), s = max(i, m, n)):
// O(k^2) a direction. engine/tangent.cc writes each term out.
//
// Thread safety: a StepTangent holds its point's quantities and must not be
// shared between threads; the functions keep no state. Nothing here throws
// but std::bad_alloc.
#ifndef CLPSWEEP_ENGINE_TANGENT_H_
#define CLPSWEEP_ENGINE_TANGENT_H_

#include <cstdint>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "engine/arm.h"
#include "engine/joint_values.h"
#include "engine/lyapunov.h"
#include "engine/simulate.h"

namespace clpsweep::engine {

// The derivative of one step. K is the arm's joint count when compiled (the
// loops then have known bounds) or kAnyJoints; both perform the same
// floating-point operations in the same order, so they give the same bits.
template <int K>
class BasicStepTangent {
 public:
  // REQUIRES: ValidateArm(arm) and ValidateResolver(resolver) are OK, and
  // arm.joints() == K unless K is kAnyJoints.
  BasicStepTangent(const Arm& arm, const ResolverOptions& resolver);

  // The point of the derivative: q_n (k angles, rad) and the step's
  // reference, x_ref(t_n) and x_ref(t_(n+1)) (m). False, and nothing to
  // apply, when the step itself is undefined there (det M not > 0, or a
  // value not finite).
  bool At(absl::Span<const double> q, const Eigen::Vector2d& x_now, const Eigen::Vector2d& x_next);
  // The same, given cos and sin of the absolute angles q_0 + ... + q_j (k
  // each), as a caller that carries them has them.
  bool At(const double* q, const double* c, const double* s, const Eigen::Vector2d& x_now,
          const Eigen::Vector2d& x_next);

  // out = DF v. REQUIRES: At() returned true; v and out of size k, apart.
  void Apply(const double* v, double* out);
  void Apply(absl::Span<const double> v, absl::Span<double> out) { Apply(v.data(), out.data()); }
  // Apply to each of the k k-vectors y holds end to end, into out alike.
  void ApplyColumns(const double* y, double* out) {
    for (int at = 0; at < k(); ++at) Apply(y + at * k(), out + at * k());
  }

  // The step itself, F(q), with the library's sines and cosines (the
  // simulation carries them between steps instead: the two agree to about
  // 1e-14 rad). For tests of the derivative by finite differences.
  // REQUIRES: At() returned true; out of size k.
  void Step(absl::Span<double> out) const;

  int joints() const { return k(); }

 private:
  int k() const {
    if constexpr (K > 0) {
      return K;
    } else {
      return k_;
    }
  }
  // w_b_, g0_, g1_ at the point (CLP, DLS, OLP).
  void FormMatrixFree();
  // dJ along v into d0_, d1_ (and the running sums into p0_, p1_).
  void DirectionalJacobian(const double* v);

  int k_;
  JointValues<K> l_;
  ResolverKind kind_;
  double damping_;  // lambda^2, m^2
  double gain_;     // k0 of GP
  // At the point: q, J's rows, M (damped) and its inverse, e, u = M^-1 e.
  JointValues<K> q_, j0_, j1_;
  double a_ = 0, b_ = 0, c_ = 0;     // M = [[a, b], [b, c]]
  double ia_ = 0, ib_ = 0, ic_ = 0;  // M^-1
  Eigen::Vector2d e_, u_;
  // GP: the undamped M0^-1, mu, g = grad mu, w = M0^-1 J g, the projection.
  double ia0_ = 0, ib0_ = 0, ic0_ = 0, mu_ = 0;
  JointValues<K> g_;
  Eigen::Vector2d w_;
  // CLP, DLS, OLP: DF = I + B + J^T G (above): B's w and G's rows.
  JointValues<K> w_b_, g0_, g1_;
  // Scratch for one direction.
  JointValues<K> d0_, d1_, p0_, p1_, dg_;
};

using StepTangent = BasicStepTangent<kAnyJoints>;

// The tangent maps of the steps along a recorded window: step s takes the
// window's sample s to s + 1, against x_ref at t_(start + s) and
// t_(start + s + 1) (the reference alone: a window has no excitation).
// REQUIRES: `window` recorded q (stride > 1) and outlives this; arm and
// resolver valid (arm.joints() == K unless K is kAnyJoints); the window
// starts at sample `start` of a run at step dt.
template <int K>
class BasicWindowTangents {
 public:
  BasicWindowTangents(const Arm& arm, const ResolverOptions& resolver,
                      const CircleReference& circle, double dt, const SimulationResult& window,
                      int64_t start);

  int dimension() const { return tangent_.joints(); }
  int64_t steps() const { return window_.stride - 1; }
  // Moves to step n (TangentSequence::Prepare).
  bool Prepare(int64_t n);
  void Apply(const double* v, double* out) { tangent_.Apply(v, out); }
  void ApplyColumns(const double* y, double* out) { tangent_.ApplyColumns(y, out); }

 private:
  BasicStepTangent<K> tangent_;
  const CircleReference circle_;
  const double dt_;
  const SimulationResult& window_;
  const int64_t start_;
  // q of the step prepared and the one before, cos and sin of its absolute
  // angles, carried (Prepare).
  JointValues<K> q_, previous_q_, cos_, sin_;
  int64_t prepared_ = -1;  // the last step prepared
  // cos and sin of w0 t at the last step's t_(start + n + 1), and of w0 dt
  // (as cos - 1 and sin).
  double ref_c_ = 1, ref_s_ = 0, ref_cos_minus_1_ = 0, ref_sin_ = 0;
};

// The window's tangent maps as a TangentSequence, for Benettin() and tests.
class WindowTangents : public TangentSequence {
 public:
  WindowTangents(const Arm& arm, const ResolverOptions& resolver, const CircleReference& circle,
                 double dt, const SimulationResult& window, int64_t start)
      : tangents_(arm, resolver, circle, dt, window, start) {}

  int dimension() const override { return tangents_.dimension(); }
  int64_t steps() const override { return tangents_.steps(); }
  bool Prepare(int64_t n) override { return tangents_.Prepare(n); }
  void Apply(absl::Span<const double> v, absl::Span<double> out) override {
    tangents_.Apply(v.data(), out.data());
  }
  void ApplyColumns(absl::Span<const double> y, absl::Span<double> out) override {
    tangents_.ApplyColumns(y.data(), out.data());
  }

 private:
  BasicWindowTangents<kAnyJoints> tangents_;
};

// The spectrum of the window's tangent maps: Benettin(WindowTangents(...),
// options), bit for bit, with the step, its derivative and the QR compiled
// together for the arm's joint count (2 to 8, and 16) so that the loops have
// known bounds and the steps overlap; any other count takes the general path.
absl::StatusOr<LyapunovSpectrum> WindowSpectrum(const Arm& arm, const ResolverOptions& resolver,
                                                const CircleReference& circle, double dt,
                                                const SimulationResult& window, int64_t start,
                                                const LyapunovOptions& options);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_TANGENT_H_
