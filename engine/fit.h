// The model fits of docs/MODEL.md sections 5 and 6: the fractional-order magnitude law
// (21) of the Bode diagrams (Tables I-IV) and the DC law (22) of the joint
// velocity drift (Table V).
//
// Both are nonlinear least squares solved with Eigen's (MINPACK-derived)
// Levenberg-Marquardt from several starting points, keeping the best. The
// positivity and range constraints are met by reparametrisation rather than by
// a constrained solver: the solver works on unbounded variables (logarithms of
// the positive parameters, a logistic for alpha) and every point it can reach
// is feasible (an exp that overflows or underflows is caught and the point
// discarded). Working in logarithms also makes the fits indifferent to the
// scale of each parameter, which spans five decades across the paper's tables.
//
// Thread safety: the functions here keep no state and may run concurrently,
// inside OpenMP regions included; they neither throw nor log. The same inputs
// give the same bits on every call (the starts and the solver are
// deterministic and single threaded).
#ifndef CLPSWEEP_ENGINE_FIT_H_
#define CLPSWEEP_ENGINE_FIT_H_

#include <optional>

#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace clpsweep::engine {

// |G(jw)| = k |(jw)^alpha + a| / |(jw)^alpha + b|  (21),
// with (jw)^alpha = w^alpha e^{i alpha pi / 2}.
struct FractionalModel {
  double k = 0;      // high-frequency gain, units of |G|
  double a = 0;      // zero, (rad/s)^alpha
  double b = 0;      // pole, (rad/s)^alpha; the DC gain is k a / b
  double alpha = 0;  // fractional order, 0 < alpha <= 2
};

// The model's magnitude at w (rad/s). Computed as
// k sqrt((u cos t + a)^2 + (u sin t)^2) / sqrt((u cos t + b)^2 + (u sin t)^2),
// u = w^alpha, t = alpha pi / 2, which never cancels catastrophically (near
// alpha = 2 the naive u^2 + 2 a u cos t + a^2 can).
// REQUIRES: w >= 0. With alpha = 2 the model is an undamped resonance: nearly
// 0 at w = sqrt(a) and very large at w = sqrt(b) (sin(pi) rounds to 1.2e-16,
// so neither is exact).
double FractionalMagnitude(const FractionalModel& m, double w);

struct FractionalFit {
  FractionalModel model;
  // sqrt(mean of (20 log10 model(w_i) - 20 log10 magnitude_i)^2), dB.
  double rms_db = 0;
};

// Fits (21) by least squares on 20 log10 |G| over the points
// (w[i], magnitude[i]), with k, a, b > 0 and 0 < alpha <= 2.
//
// The solver's variables are (ln k, ln a, ln b, s) with alpha = 2 / (1 + e^-s):
// the logistic maps the whole line onto (0, 2), is smooth, and flattens
// towards the ends, so a step can never leave the admissible range and the
// cost stays differentiable (a clamp would not). alpha = 2 itself is reached
// only in the limit (or once 1 + e^-s rounds to 1, s > 37), which loses nothing: such a
// model is an undamped resonance that no measured response has.
//
// Starts: for each starting alpha in {0.5, 0.8, 1.0, 1.2, 1.5, 1.8}, the zero
// and pole corner frequencies (w_a = a^(1/alpha), w_b = b^(1/alpha)) are
// screened over every ordered pair of distinct points of an 8-point log grid
// spanning the data's frequency range widened by a factor of 4 each way (so
// both a > b, a lag, and a < b, a lead, are tried), with ln k set to its
// optimum for the rest; Levenberg-Marquardt then runs from the two
// best-screened pairs of each alpha (12 runs). The lowest sum of squares wins,
// ties to the earlier start. Each run is capped at a fixed number of
// evaluations, so the time is bounded whatever the data (a few ms for 200
// points; ~0.1 s at worst, on data no parameter set fits).
//
// When the data do not determine every parameter (a flat response, where any
// a = b fits; a corner far outside the data's range) the result is one of the
// minimisers, finite and admissible, not a unique answer.
//
// InvalidArgument when the spans differ in length, hold fewer than 4 points,
// or any w or magnitude is not finite and > 0. Internal if no start ends at a
// finite, admissible model (not expected with valid input).
absl::StatusOr<FractionalFit> FitFractional(absl::Span<const double> w,
                                            absl::Span<const double> magnitude);

// What the DC law is fitted to (docs/MODEL.md section 3c): the drift term as a rate,
// |mean qd_i| (rad/s), or as the record's whole drift, T_record |mean qd_i|
// = |q_i(T) - q_i(0)| (rad): the zero-frequency bin of a transform scaled by
// dt rather than 1/N.
enum class DcScale { kMean, kIntegral };

// |qd(0)| = a rho^d / (b + r^c)  (22); r and rho in m, the result in rad/s.
struct DcLawModel {
  double a = 0, b = 0, c = 0, d = 0;
};

// The law at (r, rho). REQUIRES: r > 0, rho > 0.
double DcLaw(const DcLawModel& m, double r, double rho);

// One sweep point: radial distance r, circle radius rho (m), and the measured
// DC term |qd_i(0)| (rad/s) of one joint.
struct DcSample {
  double r = 0, rho = 0, dc = 0;
};

struct DcLawFit {
  DcLawModel model;
  // sqrt(mean of (ln DcLaw(r_i, rho_i) - ln dc_i)^2), dimensionless.
  double rms_ln = 0;
  // The number of samples fitted.
  int points = 0;
};

// Fits (22) by least squares on ln(dc), a, b, c, d > 0, the solver working on
// (ln a, ln b, ln c[, ln d]).
//
// fixed_d: when set, d is held at that value and only a, b, c are fitted (the
// per-rho slices of docs/MODEL.md section 6, which take d from the whole sweep's fit).
//
// Starts: every pair of c in {1, 2, 3.5, 5} and b in {0.05, 0.3, 2} (the
// paper's c span 1.2-4.8 and b 0.14-2), with ln a (and d, when free) set to
// their linear least-squares optimum given b and c; Levenberg-Marquardt runs
// from each and the lowest sum of squares wins, ties to the earlier start.
//
// InvalidArgument when any r, rho or dc is not finite and > 0; with d free,
// when there are fewer than 4 samples or fewer than 2 distinct rho (d and a
// are then confounded); with d fixed, when there are fewer than 3 samples or
// fixed_d is not finite and > 0; and in both modes when there are fewer than 3
// distinct r (b and c are then not determined). Internal if no start ends at a
// finite, admissible model (not expected with valid input).
absl::StatusOr<DcLawFit> FitDcLaw(absl::Span<const DcSample> samples,
                                  std::optional<double> fixed_d = std::nullopt);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_FIT_H_
