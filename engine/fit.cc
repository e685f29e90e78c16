#include "engine/fit.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "Eigen/Core"
#include "absl/status/status.h"
#include "unsupported/Eigen/LevenbergMarquardt"

namespace clpsweep::engine {
namespace {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;

constexpr double kHalfPi = std::numbers::pi / 2;
// d(20 log10 x) / d(ln x).
constexpr double kDbPerNeper = 20 / std::numbers::ln10;

// Evaluations allowed per Levenberg-Marquardt run. Noise-free data converge
// in a few tens; the cap only bounds the time spent on degenerate data, where
// the solver wanders along a valley of equal cost.
constexpr int kMaxEvaluations = 600;
// Relative step and relative cost reduction at which a run stops. Far below
// the accuracy any of the paper's tables quote, and cheap to reach, since
// near a minimum the steps are Gauss-Newton's.
constexpr double kXtol = 1e-12;
constexpr double kFtol = 1e-14;

bool IsPositiveFinite(double v) { return std::isfinite(v) && v > 0; }

double SumOfSquares(const Vector& r) { return r.squaredNorm(); }

template <typename Functor>
void RunLevenbergMarquardt(Functor& functor, Vector& x) {
  Eigen::LevenbergMarquardt<Functor> lm(functor);
  lm.setMaxfev(kMaxEvaluations);
  lm.setXtol(kXtol);
  lm.setFtol(kFtol);
  lm.minimize(x);
}

// ---------------------------------------------------------------------------
// The fractional law (21).

// Solver variables: (ln k, ln a, ln b, s), alpha = 2 logistic(s).
double AlphaOf(double s) { return 2 / (1 + std::exp(-s)); }
double SOfAlpha(double alpha) { return std::log(alpha / (2 - alpha)); }

// |(jw)^alpha + c|^2 written as a sum of squares, with (jw)^alpha = u e^{i t}.
double PolyNorm2(double u, double cos_t, double sin_t, double c) {
  const double re = u * cos_t + c;
  const double im = u * sin_t;
  return re * re + im * im;
}

// The residuals 20 log10 model(w_i) - 20 log10 magnitude_i and, optionally,
// their Jacobian with respect to the solver variables.
class FractionalResiduals : public Eigen::DenseFunctor<double> {
 public:
  // log_w, log_magnitude: ln w_i and ln |G_i|, borrowed for the functor's life.
  FractionalResiduals(const std::vector<double>& log_w, const std::vector<double>& log_magnitude)
      : Eigen::DenseFunctor<double>(4, static_cast<int>(log_w.size())),
        log_w_(log_w),
        log_magnitude_(log_magnitude) {}

  int operator()(const InputType& x, ValueType& residuals) const {
    Evaluate(x, residuals, nullptr);
    return 0;
  }

  int df(const InputType& x, JacobianType& jacobian) const {
    Vector unused(values());
    Evaluate(x, unused, &jacobian);
    return 0;
  }

  void Evaluate(const InputType& x, ValueType& residuals, JacobianType* jacobian) const {
    const double log_k = x[0];
    const double a = std::exp(x[1]);
    const double b = std::exp(x[2]);
    const double alpha = AlphaOf(x[3]);
    const double dalpha_ds = alpha * (1 - alpha / 2);
    const double t = alpha * kHalfPi;
    const double cos_t = std::cos(t);
    const double sin_t = std::sin(t);
    // A zero of the model (possible only at alpha = 2) would give -inf; the
    // floor keeps the cost finite and very large instead, which the solver
    // then steps away from.
    constexpr double kFloor = std::numeric_limits<double>::min();
    for (int i = 0; i < values(); ++i) {
      const double log_w = log_w_[i];
      const double u = std::exp(alpha * log_w);
      const double qa = std::max(kFloor, PolyNorm2(u, cos_t, sin_t, a));
      const double qb = std::max(kFloor, PolyNorm2(u, cos_t, sin_t, b));
      residuals[i] =
          kDbPerNeper * (log_k + 0.5 * (std::log(qa) - std::log(qb)) - log_magnitude_[i]);
      if (jacobian == nullptr) continue;
      // d/dalpha of (jw)^alpha = u e^{it}: u (ln w + i pi/2) e^{it}.
      const double du_re = u * (log_w * cos_t - kHalfPi * sin_t);
      const double du_im = u * (log_w * sin_t + kHalfPi * cos_t);
      const double im = u * sin_t;
      const double re_a = u * cos_t + a;
      const double re_b = u * cos_t + b;
      // (1/2) d ln q / d alpha for q = |(jw)^alpha + c|^2.
      const double dlog_a = (re_a * du_re + im * du_im) / qa;
      const double dlog_b = (re_b * du_re + im * du_im) / qb;
      (*jacobian)(i, 0) = kDbPerNeper;
      (*jacobian)(i, 1) = kDbPerNeper * (re_a * a / qa);
      (*jacobian)(i, 2) = -kDbPerNeper * (re_b * b / qb);
      (*jacobian)(i, 3) = kDbPerNeper * (dlog_a - dlog_b) * dalpha_ds;
    }
  }

 private:
  const std::vector<double>& log_w_;
  const std::vector<double>& log_magnitude_;
};

bool AdmissibleFractional(const FractionalModel& m) {
  return IsPositiveFinite(m.k) && IsPositiveFinite(m.a) && IsPositiveFinite(m.b) &&
         std::isfinite(m.alpha) && m.alpha > 0 && m.alpha <= 2;
}

FractionalModel FractionalFromVariables(const Vector& x) {
  return FractionalModel{
      .k = std::exp(x[0]), .a = std::exp(x[1]), .b = std::exp(x[2]), .alpha = AlphaOf(x[3])};
}

// A candidate start of the fractional fit, after screening.
struct Start {
  Vector x;
  double cost = 0;
};

// ---------------------------------------------------------------------------
// The DC law (22).

// Solver variables: (ln a, ln b, ln c) and, when d is free, ln d.
class DcLawResiduals : public Eigen::DenseFunctor<double> {
 public:
  // The vectors hold ln r_i, ln rho_i and ln dc_i, borrowed for the functor's
  // life. fixed_d: the value of d, or nullopt when d is the fourth variable.
  DcLawResiduals(const std::vector<double>& log_r, const std::vector<double>& log_rho,
                 const std::vector<double>& log_dc, std::optional<double> fixed_d)
      : Eigen::DenseFunctor<double>(fixed_d ? 3 : 4, static_cast<int>(log_r.size())),
        log_r_(log_r),
        log_rho_(log_rho),
        log_dc_(log_dc),
        fixed_d_(fixed_d) {}

  int operator()(const InputType& x, ValueType& residuals) const {
    Evaluate(x, residuals, nullptr);
    return 0;
  }

  int df(const InputType& x, JacobianType& jacobian) const {
    Vector unused(values());
    Evaluate(x, unused, &jacobian);
    return 0;
  }

  void Evaluate(const InputType& x, ValueType& residuals, JacobianType* jacobian) const {
    const double log_a = x[0];
    const double b = std::exp(x[1]);
    const double c = std::exp(x[2]);
    const double d = fixed_d_ ? *fixed_d_ : std::exp(x[3]);
    for (int i = 0; i < values(); ++i) {
      const double r_c = std::exp(c * log_r_[i]);
      const double denominator = b + r_c;
      residuals[i] = log_a + d * log_rho_[i] - std::log(denominator) - log_dc_[i];
      if (jacobian == nullptr) continue;
      (*jacobian)(i, 0) = 1;
      (*jacobian)(i, 1) = -b / denominator;
      (*jacobian)(i, 2) = -(r_c * log_r_[i] * c) / denominator;
      if (!fixed_d_) (*jacobian)(i, 3) = d * log_rho_[i];
    }
  }

 private:
  const std::vector<double>& log_r_;
  const std::vector<double>& log_rho_;
  const std::vector<double>& log_dc_;
  std::optional<double> fixed_d_;
};

bool AdmissibleDcLaw(const DcLawModel& m) {
  return IsPositiveFinite(m.a) && IsPositiveFinite(m.b) && IsPositiveFinite(m.c) &&
         IsPositiveFinite(m.d);
}

int CountDistinct(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  return static_cast<int>(std::unique(values.begin(), values.end()) - values.begin());
}

}  // namespace

double FractionalMagnitude(const FractionalModel& m, double w) {
  const double u = std::pow(w, m.alpha);
  const double t = m.alpha * kHalfPi;
  const double cos_t = std::cos(t);
  const double sin_t = std::sin(t);
  return m.k * std::sqrt(PolyNorm2(u, cos_t, sin_t, m.a)) /
         std::sqrt(PolyNorm2(u, cos_t, sin_t, m.b));
}

absl::StatusOr<FractionalFit> FitFractional(absl::Span<const double> w,
                                            absl::Span<const double> magnitude) {
  if (w.size() != magnitude.size()) {
    return absl::InvalidArgumentError("frequencies and magnitudes differ in length");
  }
  if (w.size() < 4) {
    return absl::InvalidArgumentError("the fractional fit needs at least 4 points");
  }
  if (w.size() > static_cast<size_t>(std::numeric_limits<int>::max())) {
    return absl::InvalidArgumentError("too many points for the fractional fit");
  }
  for (size_t i = 0; i < w.size(); ++i) {
    if (!IsPositiveFinite(w[i]) || !IsPositiveFinite(magnitude[i])) {
      return absl::InvalidArgumentError(
          "every frequency and magnitude of the fractional fit must be finite and > 0");
    }
  }
  const int n = static_cast<int>(w.size());
  std::vector<double> log_w(n), log_magnitude(n);
  for (int i = 0; i < n; ++i) {
    log_w[i] = std::log(w[i]);
    log_magnitude[i] = std::log(magnitude[i]);
  }
  const double log_w_lo = *std::min_element(log_w.begin(), log_w.end()) - std::log(4.0);
  const double log_w_hi = *std::max_element(log_w.begin(), log_w.end()) + std::log(4.0);

  FractionalResiduals functor(log_w, log_magnitude);
  Vector residuals(n);

  // Screening: ln k enters every residual as the same offset, so for given
  // (a, b, alpha) its optimum is minus the mean residual at ln k = 0, and the
  // cost there is the residuals' variance times n.
  auto screen = [&](Vector& x) {
    x[0] = 0;
    functor(x, residuals);
    const double mean = residuals.mean();
    x[0] = -mean / kDbPerNeper;
    return (residuals.array() - mean).square().sum();
  };

  constexpr std::array<double, 6> kStartAlphas = {0.5, 0.8, 1.0, 1.2, 1.5, 1.8};
  // Corner frequencies one grid step (about 0.85 decade on the paper's
  // 0.0019-100 rad/s range) apart: fine enough that one of the pairs lies in
  // the basin of the paper's fits, coarse enough to keep screening cheap.
  constexpr int kCorners = 8;
  constexpr int kRunsPerAlpha = 2;
  std::vector<Start> runs;
  for (double alpha0 : kStartAlphas) {
    std::vector<Start> screened;
    for (int ia = 0; ia < kCorners; ++ia) {
      for (int ib = 0; ib < kCorners; ++ib) {
        if (ia == ib) continue;
        const double log_wa = log_w_lo + (log_w_hi - log_w_lo) * ia / (kCorners - 1);
        const double log_wb = log_w_lo + (log_w_hi - log_w_lo) * ib / (kCorners - 1);
        Vector x(4);
        // a = w_a^alpha, so ln a = alpha ln w_a.
        x << 0, alpha0 * log_wa, alpha0 * log_wb, SOfAlpha(alpha0);
        const double cost = screen(x);
        if (std::isfinite(cost)) screened.push_back(Start{.x = x, .cost = cost});
      }
    }
    // stable_sort: equal costs keep grid order, so the choice is reproducible.
    std::stable_sort(screened.begin(), screened.end(),
                     [](const Start& p, const Start& q) { return p.cost < q.cost; });
    for (int j = 0; j < kRunsPerAlpha && j < static_cast<int>(screened.size()); ++j) {
      runs.push_back(screened[j]);
    }
  }

  bool found = false;
  FractionalModel best_model;
  double best_cost = std::numeric_limits<double>::infinity();
  auto consider = [&](const Vector& x) {
    if (!x.allFinite()) return;
    const FractionalModel model = FractionalFromVariables(x);
    if (!AdmissibleFractional(model)) return;
    functor(x, residuals);
    const double cost = SumOfSquares(residuals);
    if (!std::isfinite(cost) || (found && !(cost < best_cost))) return;
    found = true;
    best_cost = cost;
    best_model = model;
  };
  for (Start& start : runs) {
    // The screened start itself competes too, so a run that ends somewhere
    // worse (or non-finite) can only be ignored, never make things worse.
    consider(start.x);
    Vector x = start.x;
    RunLevenbergMarquardt(functor, x);
    consider(x);
  }
  if (!found) {
    return absl::InternalError("the fractional fit found no finite admissible model");
  }
  return FractionalFit{.model = best_model, .rms_db = std::sqrt(best_cost / n)};
}

double DcLaw(const DcLawModel& m, double r, double rho) {
  return m.a * std::pow(rho, m.d) / (m.b + std::pow(r, m.c));
}

absl::StatusOr<DcLawFit> FitDcLaw(absl::Span<const DcSample> samples,
                                  std::optional<double> fixed_d) {
  if (fixed_d && !IsPositiveFinite(*fixed_d)) {
    return absl::InvalidArgumentError("the fixed d of the DC law must be finite and > 0");
  }
  const size_t min_samples = fixed_d ? 3 : 4;
  if (samples.size() < min_samples) {
    return absl::InvalidArgumentError(fixed_d ? "the DC law with d fixed needs at least 3 samples"
                                              : "the DC law needs at least 4 samples");
  }
  if (samples.size() > static_cast<size_t>(std::numeric_limits<int>::max())) {
    return absl::InvalidArgumentError("too many samples for the DC law");
  }
  for (const DcSample& s : samples) {
    if (!IsPositiveFinite(s.r) || !IsPositiveFinite(s.rho) || !IsPositiveFinite(s.dc)) {
      return absl::InvalidArgumentError("every r, rho and dc of the DC law must be finite and > 0");
    }
  }
  const int n = static_cast<int>(samples.size());
  std::vector<double> log_r(n), log_rho(n), log_dc(n);
  for (int i = 0; i < n; ++i) {
    log_r[i] = std::log(samples[i].r);
    log_rho[i] = std::log(samples[i].rho);
    log_dc[i] = std::log(samples[i].dc);
  }
  if (CountDistinct(log_r) < 3) {
    return absl::InvalidArgumentError("the DC law needs at least 3 distinct r");
  }
  if (!fixed_d && CountDistinct(log_rho) < 2) {
    return absl::InvalidArgumentError(
        "the DC law needs at least 2 distinct rho to fit d; fix d instead");
  }

  DcLawResiduals functor(log_r, log_rho, log_dc, fixed_d);
  const int variables = fixed_d ? 3 : 4;
  Vector residuals(n);

  // Given b and c the model is linear in ln a and d: y_i = ln a + d ln rho_i
  // with y_i = ln dc_i + ln(b + r_i^c). The start takes that optimum.
  auto make_start = [&](double b0, double c0) {
    std::vector<double> y(n);
    double mean_y = 0, mean_l = 0;
    for (int i = 0; i < n; ++i) {
      y[i] = log_dc[i] + std::log(b0 + std::exp(c0 * log_r[i]));
      mean_y += y[i];
      mean_l += log_rho[i];
    }
    mean_y /= n;
    mean_l /= n;
    double d0 = fixed_d.value_or(2.0);
    if (!fixed_d) {
      double cov = 0, var = 0;
      for (int i = 0; i < n; ++i) {
        cov += (log_rho[i] - mean_l) * (y[i] - mean_y);
        var += (log_rho[i] - mean_l) * (log_rho[i] - mean_l);
      }
      // var > 0: there are at least two distinct rho. A non-positive slope
      // (data falling with rho) has no admissible d; start near 0 instead.
      d0 = std::max(cov / var, 0.05);
    }
    Vector x(variables);
    x[0] = mean_y - d0 * mean_l;
    x[1] = std::log(b0);
    x[2] = std::log(c0);
    if (!fixed_d) x[3] = std::log(d0);
    return x;
  };

  auto model_of = [&](const Vector& x) {
    return DcLawModel{.a = std::exp(x[0]),
                      .b = std::exp(x[1]),
                      .c = std::exp(x[2]),
                      .d = fixed_d ? *fixed_d : std::exp(x[3])};
  };

  bool found = false;
  DcLawModel best_model;
  double best_cost = std::numeric_limits<double>::infinity();
  auto consider = [&](const Vector& x) {
    if (!x.allFinite()) return;
    const DcLawModel model = model_of(x);
    if (!AdmissibleDcLaw(model)) return;
    functor(x, residuals);
    const double cost = SumOfSquares(residuals);
    if (!std::isfinite(cost) || (found && !(cost < best_cost))) return;
    found = true;
    best_cost = cost;
    best_model = model;
  };

  constexpr std::array<double, 4> kStartC = {1.0, 2.0, 3.5, 5.0};
  constexpr std::array<double, 3> kStartB = {0.05, 0.3, 2.0};
  for (double c0 : kStartC) {
    for (double b0 : kStartB) {
      Vector x = make_start(b0, c0);
      if (!x.allFinite()) continue;
      functor(x, residuals);
      if (!residuals.allFinite()) continue;
      consider(x);
      RunLevenbergMarquardt(functor, x);
      consider(x);
    }
  }
  if (!found) {
    return absl::InternalError("the DC law fit found no finite admissible model");
  }
  return DcLawFit{.model = best_model, .rms_ln = std::sqrt(best_cost / n), .points = n};
}

}  // namespace clpsweep::engine
