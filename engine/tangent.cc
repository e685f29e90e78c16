#include "engine/tangent.h"

#include <algorithm>
#include <cmath>

namespace clpsweep::engine {
namespace {

// tr(A X) for symmetric 2 x 2 A = [[a, b], [b, c]] and X = [[xa, xb], [xb, xc]].
double Trace(double a, double b, double c, double xa, double xb, double xc) {
  return a * xa + 2 * b * xb + c * xc;
}

}  // namespace

StepTangent::StepTangent(const Arm& arm, const ResolverOptions& resolver)
    : k_(arm.joints()),
      l_(arm.links),
      kind_(resolver.kind),
      damping_(resolver.kind == ResolverKind::kDls ? resolver.dls_lambda * resolver.dls_lambda
                                                   : 0.0),
      gain_(resolver.gp_gain),
      q_(k_),
      j0_(k_),
      j1_(k_),
      g_(k_),
      d0_(k_),
      d1_(k_),
      p0_(k_),
      p1_(k_),
      dg_(k_) {}

bool StepTangent::At(absl::Span<const double> q, const Eigen::Vector2d& x_now,
                     const Eigen::Vector2d& x_next) {
  std::copy(q.begin(), q.end(), q_.begin());
  // Suffix sums of the link vectors: J[0][i] = -sum_(j>=i) l_j sin th_j,
  // J[1][i] = sum_(j>=i) l_j cos th_j.
  std::vector<double>& s = p0_;  // scratch: sin, cos of the absolute angles
  std::vector<double>& c = p1_;
  double th = 0;
  for (int j = 0; j < k_; ++j) {
    th += q_[j];
    s[j] = std::sin(th);
    c[j] = std::cos(th);
  }
  double sx = 0, sy = 0;
  for (int i = k_ - 1; i >= 0; --i) {
    sx += l_[i] * c[i];
    sy += l_[i] * s[i];
    j0_[i] = -sy;
    j1_[i] = sx;
  }
  double a0 = 0, b0 = 0, c0 = 0;
  for (int i = 0; i < k_; ++i) {
    a0 += j0_[i] * j0_[i];
    b0 += j0_[i] * j1_[i];
    c0 += j1_[i] * j1_[i];
  }
  a_ = a0 + damping_;
  b_ = b0;
  c_ = c0 + damping_;
  const double det = a_ * c_ - b_ * b_;
  if (!(det > 0) || !std::isfinite(det)) return false;
  ia_ = c_ / det;
  ib_ = -b_ / det;
  ic_ = a_ / det;
  const Eigen::Vector2d tip(sx, sy);
  e_ =
      kind_ == ResolverKind::kOlp ? Eigen::Vector2d(x_next - x_now) : Eigen::Vector2d(x_next - tip);
  u_ = Eigen::Vector2d(ia_ * e_[0] + ib_ * e_[1], ib_ * e_[0] + ic_ * e_[1]);
  if (kind_ == ResolverKind::kGp) {
    const double det0 = a0 * c0 - b0 * b0;
    if (!(det0 > 0)) return false;
    ia0_ = c0 / det0;
    ib0_ = -b0 / det0;
    ic0_ = a0 / det0;
    mu_ = std::sqrt(det0);
    // g_m = (mu / 2) tr(M0^-1 dM0/dq_m), dJ/dq_m column i = (-J[1][s], J[0][s]).
    for (int m = 0; m < k_; ++m) {
      double da = 0, db = 0, dc = 0;
      for (int i = 0; i < k_; ++i) {
        const int si = std::max(i, m);
        const double d0 = -j1_[si], d1 = j0_[si];
        da += 2 * d0 * j0_[i];
        db += d0 * j1_[i] + j0_[i] * d1;
        dc += 2 * d1 * j1_[i];
      }
      g_[m] = 0.5 * mu_ * Trace(ia0_, ib0_, ic0_, da, db, dc);
    }
    double jg0 = 0, jg1 = 0;
    for (int i = 0; i < k_; ++i) {
      jg0 += j0_[i] * g_[i];
      jg1 += j1_[i] * g_[i];
    }
    w_ = Eigen::Vector2d(ia0_ * jg0 + ib0_ * jg1, ib0_ * jg0 + ic0_ * jg1);
  }
  return std::isfinite(u_[0]) && std::isfinite(u_[1]);
}

void StepTangent::Step(absl::Span<double> out) const {
  for (int i = 0; i < k_; ++i) {
    out[i] = q_[i] + j0_[i] * u_[0] + j1_[i] * u_[1];
    if (kind_ == ResolverKind::kGp) {
      out[i] += gain_ * (g_[i] - (j0_[i] * w_[0] + j1_[i] * w_[1]));
    }
  }
}

void StepTangent::DirectionalJacobian(absl::Span<const double> v) {
  // P0_s = sum_m v_m J[0][max(s, m)] = J[0][s] V_s + T0_s, likewise P1 with
  // J[1]: a prefix sum V and suffix sums T.
  double t0 = 0, t1 = 0;
  for (int s = k_ - 1; s >= 0; --s) {
    p0_[s] = t0;  // T0_s for now
    p1_[s] = t1;
    t0 += v[s] * j0_[s];
    t1 += v[s] * j1_[s];
  }
  double prefix = 0;
  for (int s = 0; s < k_; ++s) {
    prefix += v[s];
    p0_[s] += j0_[s] * prefix;
    p1_[s] += j1_[s] * prefix;
    d0_[s] = -p1_[s];  // dJ[0][s]
    d1_[s] = p0_[s];   // dJ[1][s]
  }
}

void StepTangent::Apply(absl::Span<const double> v, absl::Span<double> out) {
  DirectionalJacobian(v);
  double da = 0, db = 0, dc = 0, jv0 = 0, jv1 = 0;
  for (int i = 0; i < k_; ++i) {
    da += 2 * d0_[i] * j0_[i];
    db += d0_[i] * j1_[i] + j0_[i] * d1_[i];
    dc += 2 * d1_[i] * j1_[i];
    jv0 += j0_[i] * v[i];
    jv1 += j1_[i] * v[i];
  }
  // r = de - dM u, de = -J v when the loop is closed on the tip.
  const bool closed = kind_ != ResolverKind::kOlp;
  const double r0 = (closed ? -jv0 : 0.0) - (da * u_[0] + db * u_[1]);
  const double r1 = (closed ? -jv1 : 0.0) - (db * u_[0] + dc * u_[1]);
  const double z0 = ia_ * r0 + ib_ * r1, z1 = ib_ * r0 + ic_ * r1;  // M^-1 r
  for (int i = 0; i < k_; ++i) {
    out[i] = v[i] + d0_[i] * u_[0] + d1_[i] * u_[1] + j0_[i] * z0 + j1_[i] * z1;
  }
  if (kind_ != ResolverKind::kGp) return;

  // GP: d(g - J^T M0^-1 J g) = dg - dJ^T w - J^T M0^-1 (dJ g + J dg - dM w).
  // dg = H v, with dg_m = (1/2) [dmu tau_m + mu (tr(M0^-1 d(dM0/dq_m)) -
  // tr(M0^-1 dM M0^-1 dM0/dq_m))], tau_m = tr(M0^-1 dM0/dq_m) = 2 g_m / mu,
  // dmu = g . v. Column i of d(dJ/dq_m) is (-P0_s, -P1_s), s = max(i, m).
  double dmu = 0;
  for (int i = 0; i < k_; ++i) dmu += g_[i] * v[i];
  // Z = M0^-1 dM M0^-1, symmetric.
  const double xa = ia0_ * da + ib0_ * db, xb = ia0_ * db + ib0_ * dc;
  const double xc = ib0_ * db + ic0_ * dc, xd = ib0_ * da + ic0_ * db;  // M0^-1 dM by rows
  const double za = xa * ia0_ + xb * ib0_, zb = xa * ib0_ + xb * ic0_;
  const double zc = xd * ib0_ + xc * ic0_;
  for (int m = 0; m < k_; ++m) {
    double pa = 0, pb = 0, pc = 0;  // dM0/dq_m
    double qa = 0, qb = 0, qc = 0;  // d(dM0/dq_m) along v
    for (int i = 0; i < k_; ++i) {
      const int si = std::max(i, m);
      const double dm0 = -j1_[si], dm1 = j0_[si];   // dJ/dq_m, column i
      const double em0 = -p0_[si], em1 = -p1_[si];  // its derivative along v
      pa += 2 * dm0 * j0_[i];
      pb += dm0 * j1_[i] + j0_[i] * dm1;
      pc += 2 * dm1 * j1_[i];
      qa += 2 * (em0 * j0_[i] + dm0 * d0_[i]);
      qb += em0 * j1_[i] + dm0 * d1_[i] + d0_[i] * dm1 + j0_[i] * em1;
      qc += 2 * (em1 * j1_[i] + dm1 * d1_[i]);
    }
    const double tau = Trace(ia0_, ib0_, ic0_, pa, pb, pc);
    dg_[m] = 0.5 * (dmu * tau +
                    mu_ * (Trace(ia0_, ib0_, ic0_, qa, qb, qc) - Trace(za, zb, zc, pa, pb, pc)));
  }
  double y0 = 0, y1 = 0;  // dJ g + J dg - dM w
  for (int i = 0; i < k_; ++i) {
    y0 += d0_[i] * g_[i] + j0_[i] * dg_[i];
    y1 += d1_[i] * g_[i] + j1_[i] * dg_[i];
  }
  y0 -= da * w_[0] + db * w_[1];
  y1 -= db * w_[0] + dc * w_[1];
  const double s0 = ia0_ * y0 + ib0_ * y1, s1 = ib0_ * y0 + ic0_ * y1;
  for (int i = 0; i < k_; ++i) {
    out[i] += gain_ * (dg_[i] - (d0_[i] * w_[0] + d1_[i] * w_[1]) - (j0_[i] * s0 + j1_[i] * s1));
  }
}

WindowTangents::WindowTangents(const Arm& arm, const ResolverOptions& resolver,
                               const CircleReference& circle, double dt,
                               const SimulationResult& window, int64_t start)
    : tangent_(arm, resolver),
      circle_(circle),
      dt_(dt),
      window_(window),
      start_(start),
      q_(arm.joints()) {}

bool WindowTangents::Prepare(int64_t n) {
  for (int j = 0; j < static_cast<int>(q_.size()); ++j) q_[j] = window_.joint(j)[n];
  const double t = static_cast<double>(start_ + n) * dt_;
  return tangent_.At(q_, circle_.At(t), circle_.At(static_cast<double>(start_ + n + 1) * dt_));
}

}  // namespace clpsweep::engine
