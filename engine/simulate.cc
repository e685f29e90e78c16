#include "engine/simulate.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "engine/kinematics.h"

namespace clpsweep::engine {

absl::string_view ResolverName(ResolverKind kind) {
  switch (kind) {
    case ResolverKind::kClp:
      return "clp";
    case ResolverKind::kOlp:
      return "olp";
    case ResolverKind::kDls:
      return "dls";
    case ResolverKind::kGp:
      return "gp";
  }
  return "unknown";
}

absl::StatusOr<ResolverKind> ParseResolver(absl::string_view name) {
  const std::string lower = absl::AsciiStrToLower(name);
  if (lower == "clp") return ResolverKind::kClp;
  if (lower == "olp") return ResolverKind::kOlp;
  if (lower == "dls") return ResolverKind::kDls;
  if (lower == "gp") return ResolverKind::kGp;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown resolver '", name, "' (expected clp, olp, dls or gp)"));
}

absl::Status ValidateResolver(const ResolverOptions& options) {
  if (options.kind == ResolverKind::kDls &&
      !(std::isfinite(options.dls_lambda) && options.dls_lambda > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the DLS damping must be finite and > 0 m, got ", options.dls_lambda));
  }
  if (options.kind == ResolverKind::kGp &&
      !(std::isfinite(options.gp_gain) && options.gp_gain > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the GP gain k0 must be finite and > 0, got ", options.gp_gain));
  }
  return absl::OkStatus();
}

Eigen::Vector2d CircleReference::At(double t) const {
  const double phase = w0 * t;
  return Eigen::Vector2d(r + rho * std::cos(phase), rho * std::sin(phase));
}

absl::string_view RunStatusName(RunStatus status) {
  switch (status) {
    case RunStatus::kOk:
      return "OK";
    case RunStatus::kSingular:
      return "SINGULAR";
    case RunStatus::kDiverged:
      return "DIVERGED";
  }
  return "UNKNOWN";
}

absl::Status ValidateSimulationRequest(const SimulationRequest& request) {
  if (absl::Status s = ValidateArm(request.arm); !s.ok()) return s;
  if (absl::Status s = ValidateResolver(request.resolver); !s.ok()) return s;
  const CircleReference& ref = request.reference;
  if (!std::isfinite(ref.r) || !std::isfinite(ref.rho) || !std::isfinite(ref.w0) || !(ref.w0 > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the reference needs finite r and rho and w0 > 0", ", got r = ", ref.r,
                     ", rho = ", ref.rho, ", w0 = ", ref.w0));
  }
  if (!(std::isfinite(request.dt) && request.dt > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("dt must be finite and > 0 s, got ", request.dt));
  }
  if (static_cast<int>(request.q0.size()) != request.arm.joints()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "q0 has ", request.q0.size(), " angles for an arm of ", request.arm.joints(), " joints"));
  }
  for (double v : request.q0) {
    if (!std::isfinite(v)) return absl::InvalidArgumentError("q0 holds a non-finite angle");
  }
  if (request.window_start < 0 || request.window_samples < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("the window needs start >= 0 and at least one sample, got start ",
                     request.window_start, " and ", request.window_samples, " samples"));
  }
  const int64_t needed = request.window_start + request.window_samples + 1;
  if (!request.excitation.empty() && static_cast<int64_t>(request.excitation.size()) < needed) {
    return absl::InvalidArgumentError(absl::StrCat("the excitation has ", request.excitation.size(),
                                                   " samples, the run needs ", needed));
  }
  return absl::OkStatus();
}

namespace {

// Steps between fresh evaluations of the carried cos and sin (RunKernel).
constexpr int64_t kTrigAnchor = 64;

// One run with K joints (Eigen::Dynamic: any k). Flattened: every call with
// a body, down to the loop bodies that ForEachJoint unrolls, is inlined, so
// that a step is one straight-line block.
template <int K>
[[gnu::flatten]] SimulationResult RunKernel(const SimulationRequest& req) {
  const int k = req.arm.joints();
  const ResolverKind kind = req.resolver.kind;
  const double damping =
      kind == ResolverKind::kDls ? req.resolver.dls_lambda * req.resolver.dls_lambda : 0.0;
  const double gain = req.resolver.gp_gain;
  const int channel = req.excitation_channel == Channel::kX ? 0 : 1;
  const bool excited = !req.excitation.empty();
  const double* const excitation = req.excitation.data();
  const CircleReference circle = req.reference;
  const double dt = req.dt;
  const int64_t first = req.window_start;
  const int64_t last = req.window_start + req.window_samples;  // q recorded, no stats

  SimulationResult result;
  result.joints = k;
  double* recorded = nullptr;  // q_j at sample first + s goes to recorded[j * stride + s]
  int64_t stride = 0;
  if (req.record_q) {
    stride = result.stride = req.window_samples + 1;
    // Unset until the run writes it; a run that stops early clears it.
    result.q.resize(static_cast<size_t>(k) * stride);
    recorded = result.q.data();
  }

  JointVector<K> l(k), q(k), dq(k), grad(k), back(k);
  for (int j = 0; j < k; ++j) {
    l[j] = req.arm.links[j];
    q[j] = req.q0[j];
  }
  ArmState<K> state;
  state.jacobian.resize(2, k);

  // The step's trigonometry is carried, not recomputed (SPEC section 3 fixes
  // the step, not how its sines are evaluated): the absolute angles' cos
  // and sin are turned by each step's increments, and the reference's by
  // w0 dt, each by a rotation through a short series (kinematics.h). Every
  // kTrigAnchor steps, and after any turn too large for the series, they are
  // computed afresh with std::cos and std::sin, so the carried values never
  // drift more than a few dozen rotations' rounding (about 1e-14) from the
  // library's. A step then costs arithmetic instead of k + 1 sincos calls.
  JointVector<K> ct(k), st(k);
  bool arm_carried = false;  // ct, st hold the current angles' values
  const double ref_turn = circle.w0 * dt;
  double ref_cos_minus_1, ref_sin;
  if (std::abs(ref_turn) <= kMaxSeriesTurn) {
    TurnSeries(ref_turn, &ref_cos_minus_1, &ref_sin);
  } else {
    ref_cos_minus_1 = std::cos(ref_turn) - 1;
    ref_sin = std::sin(ref_turn);
  }
  double ref_c = 1, ref_s = 0;  // cos and sin of w0 t_m for the last m asked for
  auto reference = [&](int64_t m) {
    if (m % kTrigAnchor == 0) {
      const double phase = circle.w0 * (static_cast<double>(m) * dt);
      ref_c = std::cos(phase);
      ref_s = std::sin(phase);
    } else {
      Turn(ref_cos_minus_1, ref_sin, &ref_c, &ref_s);
    }
    Eigen::Vector2d x(circle.r + circle.rho * ref_c, circle.rho * ref_s);
    if (excited) x[channel] += excitation[m];
    return x;
  };

  // The extremes of |x_ref - f(q)| and of mu = sqrt(det) are kept squared,
  // with one square root each at the end: sqrt is correctly rounded and so
  // monotone, which makes the largest root the root of the largest square,
  // bit for bit (all values here are >= +0). The means need every root.
  double error2_max = 0, det_min = std::numeric_limits<double>::infinity(), det_max = 0;
  double mu_sum = 0, lmin_sum = 0, lmax_sum = 0;
  Eigen::Vector2d x_now = reference(0);
  for (int64_t n = 0;; ++n) {
    // x_ref(t_{n+1}) comes first (at the last sample there is none), so that
    // any sincos call of the step (at an anchor) precedes its arithmetic:
    // every vector register is caller-saved, and a call after the arm's
    // evaluation would send the Jacobian and the sums through the stack.
    const Eigen::Vector2d x_next = n < last ? reference(n + 1) : x_now;
    if (!arm_carried || n % kTrigAnchor == 0) AbsoluteAngleTrig<K>(q, &ct, &st);
    EvaluateArmFromTrig<K>(l, ct, st, &state);
    const double det = state.det();
    // det alone tells a diverged run: a non-finite tip makes it non-finite
    // too. J's first column is (-tip_y, tip_x), so jjt_a holds the term
    // tip_y^2 and jjt_c the term tip_x^2. If tip_x is NaN, jjt_c and det are
    // NaN. If it is infinite, jjt_c is +inf or NaN (a sum of squares), a c
    // is then +inf or NaN (0 inf is NaN), and det = a c - b^2 is +inf or NaN
    // whatever b^2 is in [0, +inf] or NaN. Likewise for tip_y with jjt_a.
    if (!std::isfinite(det) || det <= kSingularDet) {
      result.status = std::isfinite(det) ? RunStatus::kSingular : RunStatus::kDiverged;
      result.stop_sample = n;
      result.stop_time = static_cast<double>(n) * dt;
      result.q.clear();
      return result;
    }
    if (n >= first) {
      if (recorded != nullptr) {
        double* column = recorded + (n - first);
        ForEachJoint<K>(k, [&](int j) { column[j * stride] = q[j]; });
      }
      if (n == last) break;
      error2_max = std::max(error2_max, (x_now - state.tip).squaredNorm());
      det_min = std::min(det_min, det);
      det_max = std::max(det_max, det);
      mu_sum += std::sqrt(det);
      const Eigenvalues2 eig = SymmetricEigenvalues(state.jjt_a, state.jjt_b, state.jjt_c);
      lmin_sum += eig.min;
      lmax_sum += eig.max;
    }
    // CLP, DLS and GP close the loop on the tip error; OLP integrates the
    // reference velocity only.
    const Eigen::Vector2d e = kind == ResolverKind::kOlp ? x_next - x_now : x_next - state.tip;
    ApplyPseudoinverse<K>(state, damping, e, &dq);
    if (kind == ResolverKind::kGp) {
      // (I - J# J) k0 grad mu: the gradient's component in the null space.
      ManipulabilityGradient<K>(state, &grad);
      Eigen::Vector2d jg(0, 0);
      ForEachJoint<K>(k, [&](int i) {
        jg[0] += state.jacobian(0, i) * grad[i];
        jg[1] += state.jacobian(1, i) * grad[i];
      });
      ApplyPseudoinverse<K>(state, 0.0, jg, &back);
      ForEachJoint<K>(k, [&](int i) { dq[i] += gain * (grad[i] - back[i]); });
    }
    ForEachJoint<K>(k, [&](int i) { q[i] += dq[i]; });
    arm_carried = TurnAngles<K>(dq, &ct, &st);
    x_now = x_next;
  }
  const double count = static_cast<double>(req.window_samples);
  result.stats.tracking_error_max = std::sqrt(error2_max);
  result.stats.mu_min = std::sqrt(det_min);
  result.stats.mu_max = std::sqrt(det_max);
  result.stats.mu_mean = mu_sum / count;
  result.stats.lambda_min_mean = lmin_sum / count;
  result.stats.lambda_max_mean = lmax_sum / count;
  return result;
}

}  // namespace

absl::StatusOr<SimulationResult> Simulate(const SimulationRequest& request) {
  if (absl::Status s = ValidateSimulationRequest(request); !s.ok()) return s;
  if (request.kernel == Kernel::kAuto) {
    switch (request.arm.joints()) {
      case 2:
        return RunKernel<2>(request);
      case 3:
        return RunKernel<3>(request);
      case 4:
        return RunKernel<4>(request);
      case 5:
        return RunKernel<5>(request);
      case 6:
        return RunKernel<6>(request);
      case 7:
        return RunKernel<7>(request);
      case 8:
        return RunKernel<8>(request);
      case 16:
        return RunKernel<16>(request);
      default:
        break;
    }
  }
  return RunKernel<Eigen::Dynamic>(request);
}

}  // namespace clpsweep::engine
