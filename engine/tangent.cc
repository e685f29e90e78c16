#include "engine/tangent.h"

#include <algorithm>
#include <cmath>

#include "engine/benettin.h"
#include "engine/kinematics.h"

namespace clpsweep::engine {
namespace {

// tr(A X) for symmetric 2 x 2 A = [[a, b], [b, c]] and X = [[xa, xb], [xb, xc]].
double Trace(double a, double b, double c, double xa, double xb, double xc) {
  return a * xa + 2 * b * xb + c * xc;
}

}  // namespace

template <int K>
BasicStepTangent<K>::BasicStepTangent(const Arm& arm, const ResolverOptions& resolver)
    : k_(arm.joints()),
      kind_(resolver.kind),
      damping_(resolver.kind == ResolverKind::kDls ? resolver.dls_lambda * resolver.dls_lambda
                                                   : 0.0),
      gain_(resolver.gp_gain) {
  const size_t k = static_cast<size_t>(k_);
  if constexpr (K > 0) {
    std::copy(arm.links.begin(), arm.links.end(), l_.begin());
  } else {
    l_ = arm.links;
  }
  for (JointValues<K>* v :
       {&q_, &j0_, &j1_, &g_, &w_b_, &g0_, &g1_, &d0_, &d1_, &p0_, &p1_, &dg_}) {
    SizeTo<K, double>(*v, k);
  }
}

template <int K>
bool BasicStepTangent<K>::At(absl::Span<const double> q, const Eigen::Vector2d& x_now,
                             const Eigen::Vector2d& x_next) {
  JointValues<K>& s = p0_;  // scratch: sin, cos of the absolute angles
  JointValues<K>& c = p1_;
  double th = 0;
  for (int j = 0; j < k(); ++j) {
    th += q[j];
    s[j] = std::sin(th);
    c[j] = std::cos(th);
  }
  return At(q.data(), c.data(), s.data(), x_now, x_next);
}

template <int K>
bool BasicStepTangent<K>::At(const double* q, const double* c, const double* s,
                             const Eigen::Vector2d& x_now, const Eigen::Vector2d& x_next) {
  std::copy(q, q + k(), q_.begin());
  // Suffix sums of the link vectors: J[0][i] = -sum_(j>=i) l_j sin th_j,
  // J[1][i] = sum_(j>=i) l_j cos th_j.
  double sx = 0, sy = 0;
  for (int i = k() - 1; i >= 0; --i) {
    sx += l_[i] * c[i];
    sy += l_[i] * s[i];
    j0_[i] = -sy;
    j1_[i] = sx;
  }
  double a0 = 0, b0 = 0, c0 = 0;
  for (int i = 0; i < k(); ++i) {
    a0 += j0_[i] * j0_[i];
    b0 += j0_[i] * j1_[i];
    c0 += j1_[i] * j1_[i];
  }
  a_ = a0 + damping_;
  b_ = b0;
  c_ = c0 + damping_;
  const double det = a_ * c_ - b_ * b_;
  if (!(det > 0) || !std::isfinite(det)) return false;
  const double inverse_det = 1 / det;
  ia_ = c_ * inverse_det;
  ib_ = -b_ * inverse_det;
  ic_ = a_ * inverse_det;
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
    for (int m = 0; m < k(); ++m) {
      double da = 0, db = 0, dc = 0;
      for (int i = 0; i < k(); ++i) {
        const int si = std::max(i, m);
        const double d0 = -j1_[si], d1 = j0_[si];
        da += 2 * d0 * j0_[i];
        db += d0 * j1_[i] + j0_[i] * d1;
        dc += 2 * d1 * j1_[i];
      }
      g_[m] = 0.5 * mu_ * Trace(ia0_, ib0_, ic0_, da, db, dc);
    }
    double jg0 = 0, jg1 = 0;
    for (int i = 0; i < k(); ++i) {
      jg0 += j0_[i] * g_[i];
      jg1 += j1_[i] * g_[i];
    }
    w_ = Eigen::Vector2d(ia0_ * jg0 + ib0_ * jg1, ib0_ * jg0 + ic0_ * jg1);
  } else {
    FormMatrixFree();
  }
  return std::isfinite(u_[0]) && std::isfinite(u_[1]);
}

template <int K>
void BasicStepTangent<K>::Step(absl::Span<double> out) const {
  for (int i = 0; i < k(); ++i) {
    out[i] = q_[i] + j0_[i] * u_[0] + j1_[i] * u_[1];
    if (kind_ == ResolverKind::kGp) {
      out[i] += gain_ * (g_[i] - (j0_[i] * w_[0] + j1_[i] * w_[1]));
    }
  }
}

template <int K>
void BasicStepTangent<K>::FormMatrixFree() {
  // (dM u)_0 = a . d0 + b . d1 with a = 2 u0 J[0] + u1 J[1], b = u1 J[0], and
  // (dM u)_1 = a' . d0 + b' . d1 with a' = u0 J[1], b' = u0 J[0] + 2 u1 J[1]
  // (d0, d1: dJ's rows along v). With d0_s = -(J[1][s] V_s + T1_s) and
  // d1_s = J[0][s] V_s + T0_s, a . d0 + b . d1 = sum_m v_m phi_m, where
  //   phi_m = sum_(s >= m) (b_s J[0][s] - a_s J[1][s])
  //           + J[0][m] sum_(s < m) b_s - J[1][m] sum_(s < m) a_s.
  const double u0 = u_[0], u1 = u_[1];
  for (int m = 0; m < k(); ++m) w_b_[m] = u1 * j0_[m] - u0 * j1_[m];
  // Suffix sums first (into g0_, g1_), then the prefix sums on the way up.
  double c0 = 0, c1 = 0;
  for (int m = k() - 1; m >= 0; --m) {
    const double a = 2 * u0 * j0_[m] + u1 * j1_[m], b = u1 * j0_[m];
    const double a1 = u0 * j1_[m], b1 = u0 * j0_[m] + 2 * u1 * j1_[m];
    c0 += b * j0_[m] - a * j1_[m];
    c1 += b1 * j0_[m] - a1 * j1_[m];
    g0_[m] = c0;
    g1_[m] = c1;
  }
  const bool closed = kind_ != ResolverKind::kOlp;
  double pa = 0, pb = 0, pa1 = 0, pb1 = 0;  // sums over s < m
  for (int m = 0; m < k(); ++m) {
    const double phi0 = g0_[m] + j0_[m] * pb - j1_[m] * pa;
    const double phi1 = g1_[m] + j0_[m] * pb1 - j1_[m] * pa1;
    // r = de - dM u, de = -J v when the loop is closed; G = M^-1 r.
    const double r0 = (closed ? -j0_[m] : 0.0) - phi0;
    const double r1 = (closed ? -j1_[m] : 0.0) - phi1;
    g0_[m] = ia_ * r0 + ib_ * r1;
    g1_[m] = ib_ * r0 + ic_ * r1;
    pa += 2 * u0 * j0_[m] + u1 * j1_[m];
    pb += u1 * j0_[m];
    pa1 += u0 * j1_[m];
    pb1 += u0 * j0_[m] + 2 * u1 * j1_[m];
  }
}

template <int K>
void BasicStepTangent<K>::DirectionalJacobian(const double* v) {
  // P0_s = sum_m v_m J[0][max(s, m)] = J[0][s] V_s + T0_s, likewise P1 with
  // J[1]: a prefix sum V and suffix sums T.
  double t0 = 0, t1 = 0;
  for (int s = k() - 1; s >= 0; --s) {
    p0_[s] = t0;  // T0_s for now
    p1_[s] = t1;
    t0 += v[s] * j0_[s];
    t1 += v[s] * j1_[s];
  }
  double prefix = 0;
  for (int s = 0; s < k(); ++s) {
    prefix += v[s];
    p0_[s] += j0_[s] * prefix;
    p1_[s] += j1_[s] * prefix;
    d0_[s] = -p1_[s];  // dJ[0][s]
    d1_[s] = p0_[s];   // dJ[1][s]
  }
}

template <int K>
void BasicStepTangent<K>::Apply(const double* v, double* out) {
  if (kind_ != ResolverKind::kGp) {
    // DF v = v + B v + J^T (G v): B v = w_s V_s + sum_(m > s) w_m v_m.
    double tail = 0, z0 = 0, z1 = 0;
    for (int s = k() - 1; s >= 0; --s) {
      out[s] = tail;
      tail += w_b_[s] * v[s];
      z0 += g0_[s] * v[s];
      z1 += g1_[s] * v[s];
    }
    double prefix = 0;
    for (int s = 0; s < k(); ++s) {
      prefix += v[s];
      out[s] += v[s] + w_b_[s] * prefix + j0_[s] * z0 + j1_[s] * z1;
    }
    return;
  }
  DirectionalJacobian(v);
  double da = 0, db = 0, dc = 0, jv0 = 0, jv1 = 0;
  for (int i = 0; i < k(); ++i) {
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
  for (int i = 0; i < k(); ++i) {
    out[i] = v[i] + d0_[i] * u_[0] + d1_[i] * u_[1] + j0_[i] * z0 + j1_[i] * z1;
  }
  if (kind_ != ResolverKind::kGp) return;

  // GP: d(g - J^T M0^-1 J g) = dg - dJ^T w - J^T M0^-1 (dJ g + J dg - dM w).
  // dg = H v, with dg_m = (1/2) [dmu tau_m + mu (tr(M0^-1 d(dM0/dq_m)) -
  // tr(M0^-1 dM M0^-1 dM0/dq_m))], tau_m = tr(M0^-1 dM0/dq_m) = 2 g_m / mu,
  // dmu = g . v. Column i of d(dJ/dq_m) is (-P0_s, -P1_s), s = max(i, m).
  double dmu = 0;
  for (int i = 0; i < k(); ++i) dmu += g_[i] * v[i];
  // Z = M0^-1 dM M0^-1, symmetric.
  const double xa = ia0_ * da + ib0_ * db, xb = ia0_ * db + ib0_ * dc;
  const double xc = ib0_ * db + ic0_ * dc, xd = ib0_ * da + ic0_ * db;  // M0^-1 dM by rows
  const double za = xa * ia0_ + xb * ib0_, zb = xa * ib0_ + xb * ic0_;
  const double zc = xd * ib0_ + xc * ic0_;
  for (int m = 0; m < k(); ++m) {
    double pa = 0, pb = 0, pc = 0;  // dM0/dq_m
    double qa = 0, qb = 0, qc = 0;  // d(dM0/dq_m) along v
    for (int i = 0; i < k(); ++i) {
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
  for (int i = 0; i < k(); ++i) {
    y0 += d0_[i] * g_[i] + j0_[i] * dg_[i];
    y1 += d1_[i] * g_[i] + j1_[i] * dg_[i];
  }
  y0 -= da * w_[0] + db * w_[1];
  y1 -= db * w_[0] + dc * w_[1];
  const double s0 = ia0_ * y0 + ib0_ * y1, s1 = ib0_ * y0 + ic0_ * y1;
  for (int i = 0; i < k(); ++i) {
    out[i] += gain_ * (dg_[i] - (d0_[i] * w_[0] + d1_[i] * w_[1]) - (j0_[i] * s0 + j1_[i] * s1));
  }
}

template <int K>
BasicWindowTangents<K>::BasicWindowTangents(const Arm& arm, const ResolverOptions& resolver,
                                            const CircleReference& circle, double dt,
                                            const SimulationResult& window, int64_t start)
    : tangent_(arm, resolver), circle_(circle), dt_(dt), window_(window), start_(start) {
  for (JointValues<K>* v : {&q_, &previous_q_, &cos_, &sin_}) {
    SizeTo<K, double>(*v, static_cast<size_t>(arm.joints()));
  }
  const double turn = circle_.w0 * dt_;
  if (std::abs(turn) <= kMaxSeriesTurn) {
    TurnSeries(turn, &ref_cos_minus_1_, &ref_sin_);
  } else {
    ref_cos_minus_1_ = std::cos(turn) - 1;
    ref_sin_ = std::sin(turn);
  }
}

template <int K>
bool BasicWindowTangents<K>::Prepare(int64_t n) {
  const int k = tangent_.joints();
  for (int j = 0; j < k; ++j) q_[j] = window_.joint(j)[n];
  // The sines and cosines are carried from step to step as the simulation
  // carries its own (engine/kinematics.h): the absolute angles' turned by
  // the recorded increments, the reference's by w0 dt, and computed afresh
  // every kTrigAnchor samples of the run and after a turn too large for the
  // series, so that they stay within about 1e-14 of the library's.
  const bool in_order = n == prepared_ + 1 && prepared_ >= 0;
  bool fresh = !in_order || (start_ + n) % kTrigAnchor == 0;
  if (!fresh) {
    double turn = 0;
    for (int j = 0; j < k; ++j) {
      turn += q_[j] - previous_q_[j];
      if (!(std::abs(turn) <= kMaxSeriesTurn)) {  // also for NaN
        fresh = true;
        break;
      }
      double cm, sd;
      TurnSeries(turn, &cm, &sd);
      Turn(cm, sd, &cos_[j], &sin_[j]);
    }
  }
  if (fresh) {
    double th = 0;
    for (int j = 0; j < k; ++j) {
      th += q_[j];
      cos_[j] = std::cos(th);
      sin_[j] = std::sin(th);
    }
  }
  std::copy(q_.begin(), q_.end(), previous_q_.begin());
  // x_ref at t_(start + n) is the last step's x_next.
  if (!in_order) {
    const double phase = circle_.w0 * (static_cast<double>(start_ + n) * dt_);
    ref_c_ = std::cos(phase);
    ref_s_ = std::sin(phase);
  }
  const Eigen::Vector2d x_now(circle_.r + circle_.rho * ref_c_, circle_.rho * ref_s_);
  if ((start_ + n + 1) % kTrigAnchor == 0) {
    const double phase = circle_.w0 * (static_cast<double>(start_ + n + 1) * dt_);
    ref_c_ = std::cos(phase);
    ref_s_ = std::sin(phase);
  } else {
    Turn(ref_cos_minus_1_, ref_sin_, &ref_c_, &ref_s_);
  }
  const Eigen::Vector2d x_next(circle_.r + circle_.rho * ref_c_, circle_.rho * ref_s_);
  prepared_ = n;
  return tangent_.At(q_.data(), cos_.data(), sin_.data(), x_now, x_next);
}

template class BasicStepTangent<kAnyJoints>;
template class BasicWindowTangents<kAnyJoints>;

namespace {

template <int K>
absl::StatusOr<LyapunovSpectrum> SpectrumFor(const Arm& arm, const ResolverOptions& resolver,
                                             const CircleReference& circle, double dt,
                                             const SimulationResult& window, int64_t start,
                                             const LyapunovOptions& options) {
  BasicWindowTangents<K> tangents(arm, resolver, circle, dt, window, start);
  return benettin_internal::BenettinLoop<K>(tangents, options);
}

}  // namespace

absl::StatusOr<LyapunovSpectrum> WindowSpectrum(const Arm& arm, const ResolverOptions& resolver,
                                                const CircleReference& circle, double dt,
                                                const SimulationResult& window, int64_t start,
                                                const LyapunovOptions& options) {
  switch (arm.joints()) {
    case 2:
      return SpectrumFor<2>(arm, resolver, circle, dt, window, start, options);
    case 3:
      return SpectrumFor<3>(arm, resolver, circle, dt, window, start, options);
    case 4:
      return SpectrumFor<4>(arm, resolver, circle, dt, window, start, options);
    case 5:
      return SpectrumFor<5>(arm, resolver, circle, dt, window, start, options);
    case 6:
      return SpectrumFor<6>(arm, resolver, circle, dt, window, start, options);
    case 7:
      return SpectrumFor<7>(arm, resolver, circle, dt, window, start, options);
    case 8:
      return SpectrumFor<8>(arm, resolver, circle, dt, window, start, options);
    case 16:
      return SpectrumFor<16>(arm, resolver, circle, dt, window, start, options);
    default:
      return SpectrumFor<kAnyJoints>(arm, resolver, circle, dt, window, start, options);
  }
}

}  // namespace clpsweep::engine
