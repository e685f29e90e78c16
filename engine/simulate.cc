#include "engine/simulate.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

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

absl::Status ValidateTrajectoryRequest(const TrajectoryRequest& request) {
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
  return absl::OkStatus();
}

absl::Status ValidateSimulationRequest(const SimulationRequest& request) {
  if (absl::Status s = ValidateTrajectoryRequest(request); !s.ok()) return s;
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

void WindowSums::Merge(const WindowSums& other) {
  count += other.count;
  error2_max = std::max(error2_max, other.error2_max);
  det_min = std::min(det_min, other.det_min);
  det_max = std::max(det_max, other.det_max);
  mu_sum += other.mu_sum;
  lambda_min_sum += other.lambda_min_sum;
  lambda_max_sum += other.lambda_max_sum;
}

WindowStats WindowSums::Stats() const {
  // The extremes of |x_ref - f(q)| and of mu = sqrt(det) are kept squared,
  // with one square root each here: sqrt is correctly rounded and so
  // monotone, which makes the largest root the root of the largest square,
  // bit for bit (all values here are >= +0). The means need every root.
  const double n = static_cast<double>(count);
  WindowStats stats;
  stats.tracking_error_max = std::sqrt(error2_max);
  stats.mu_min = std::sqrt(det_min);
  stats.mu_max = std::sqrt(det_max);
  stats.mu_mean = mu_sum / n;
  stats.lambda_min_mean = lambda_min_sum / n;
  stats.lambda_max_mean = lambda_max_sum / n;
  return stats;
}

class Trajectory::Impl {
 public:
  virtual ~Impl() = default;
  virtual RunStatus Advance(int64_t end, const TrajectorySink& sink) = 0;
  virtual RunStatus Observe(const TrajectorySink& sink) = 0;
  virtual absl::Span<const double> q() const = 0;

  RunStatus status = RunStatus::kOk;
  int64_t n = 0;  // the sample reached
  double dt = 0;
  int joints = 0;
};

namespace {

// The run with K joints (Eigen::Dynamic: any k). Its whole state lives
// here, so that a run advanced in segments computes what one long loop
// would: the same operations on the same values in the same order.
template <int K>
class KernelRun final : public Trajectory::Impl {
 public:
  explicit KernelRun(const TrajectoryRequest& req)
      : kind_(req.resolver.kind),
        damping_(kind_ == ResolverKind::kDls ? req.resolver.dls_lambda * req.resolver.dls_lambda
                                             : 0.0),
        gain_(req.resolver.gp_gain),
        channel_(req.excitation_channel == Channel::kX ? 0 : 1),
        excitation_(req.excitation),
        circle_(req.reference) {
    const int k = req.arm.joints();
    joints = k;
    dt = req.dt;
    l_.resize(k);
    q_.resize(k);
    dq_.resize(k);
    grad_.resize(k);
    back_.resize(k);
    ct_.resize(k);
    st_.resize(k);
    for (int j = 0; j < k; ++j) {
      l_[j] = req.arm.links[j];
      q_[j] = req.q0[j];
    }
    state_.jacobian.resize(2, k);
    // The step's trigonometry is carried, not recomputed (docs/MODEL.md section 3
    // fixes the step, not how its sines are evaluated): the absolute angles'
    // cos and sin are turned by each step's increments, and the reference's
    // by w0 dt, each by a rotation through a short series (kinematics.h).
    // Every kTrigAnchor steps, and after any turn too large for the series,
    // they are computed afresh with std::cos and std::sin, so the carried
    // values never drift more than a few dozen rotations' rounding (about
    // 1e-14) from the library's. A step then costs arithmetic instead of
    // k + 1 sincos calls.
    const double ref_turn = circle_.w0 * dt;
    if (std::abs(ref_turn) <= kMaxSeriesTurn) {
      TurnSeries(ref_turn, &ref_cos_minus_1_, &ref_sin_);
    } else {
      ref_cos_minus_1_ = std::cos(ref_turn) - 1;
      ref_sin_ = std::sin(ref_turn);
    }
    TurnReference(0, circle_.w0, dt, ref_cos_minus_1_, ref_sin_, &ref_c_, &ref_s_);
    x_now_ = ReferencePoint(circle_, ref_c_, ref_s_, excitation_.data(),
                            static_cast<int64_t>(excitation_.size()), channel_, 0);
  }

  RunStatus Advance(int64_t end, const TrajectorySink& sink) override {
    if (status != RunStatus::kOk || end <= n) return status;
    if (sink.sums != nullptr) {
      return sink.record != nullptr ? Run<true, true>(end, sink) : Run<false, true>(end, sink);
    }
    return sink.record != nullptr ? Run<true, false>(end, sink) : Run<false, false>(end, sink);
  }

  RunStatus Observe(const TrajectorySink& sink) override {
    if (status != RunStatus::kOk) return status;
    if (!EvaluateArmAt(n, l_, q_, &ct_, &st_, &arm_carried_, &state_)) {
      status = StopStatus(state_);
      return status;
    }
    if (sink.record != nullptr) Record(sink.record + (n - sink.origin), sink.stride, q_);
    return status;
  }

  absl::Span<const double> q() const override { return absl::MakeConstSpan(q_.data(), joints); }

 private:
  // cos and sin of w0 t_m, turned from those of t_(m-1) by w0 dt (given as
  // cos - 1 and sin), or fresh at anchors.
  CLPSWEEP_ENGINE_INLINE static void TurnReference(int64_t m, double w0, double dt,
                                                   double turn_cos_minus_1, double turn_sin,
                                                   double* c, double* s) {
    if (m % kTrigAnchor == 0) {
      const double phase = w0 * (static_cast<double>(m) * dt);
      *c = std::cos(phase);
      *s = std::sin(phase);
    } else {
      Turn(turn_cos_minus_1, turn_sin, c, s);
    }
  }

  // x_ref(t_m) from cos and sin of w0 t_m, with the excitation.
  CLPSWEEP_ENGINE_INLINE static Eigen::Vector2d ReferencePoint(const CircleReference& circle,
                                                               double c, double s,
                                                               const double* excitation,
                                                               int64_t excited_until, int channel,
                                                               int64_t m) {
    Eigen::Vector2d x(circle.r + circle.rho * c, circle.rho * s);
    if (m < excited_until) x[channel] += excitation[m];
    return x;
  }

  // The arm at q_n into `state`, with the carried trigonometry refreshed at
  // anchors and after large turns; false at a singular posture or a
  // non-finite value (StopStatus tells which).
  CLPSWEEP_ENGINE_INLINE static bool EvaluateArmAt(int64_t at, const JointVector<K>& l,
                                                   const JointVector<K>& q, JointVector<K>* ct,
                                                   JointVector<K>* st, bool* carried,
                                                   ArmState<K>* state) {
    if (!*carried || at % kTrigAnchor == 0) {
      AbsoluteAngleTrig<K>(q, ct, st);
      *carried = true;
    }
    EvaluateArmFromTrig<K>(l, *ct, *st, state);
    // det alone tells a diverged run: a non-finite tip makes it non-finite
    // too. J's first column is (-tip_y, tip_x), so jjt_a holds the term
    // tip_y^2 and jjt_c the term tip_x^2. If tip_x is NaN, jjt_c and det are
    // NaN. If it is infinite, jjt_c is +inf or NaN (a sum of squares), a c is
    // then +inf or NaN (0 inf is NaN), and det = a c - b^2 is +inf or NaN
    // whatever b^2 is in [0, +inf] or NaN. Likewise for tip_y with jjt_a.
    const double det = state->det();
    return std::isfinite(det) && det > kSingularDet;
  }

  static RunStatus StopStatus(const ArmState<K>& state) {
    return std::isfinite(state.det()) ? RunStatus::kSingular : RunStatus::kDiverged;
  }

  CLPSWEEP_ENGINE_INLINE static void Record(double* column, int64_t stride,
                                            const JointVector<K>& q) {
    ForEachJoint<K>(static_cast<int>(q.size()), [&](int j) { column[j * stride] = q[j]; });
  }

  // The loop works on local copies of the state (moved in and out at the
  // ends), which the compiler keeps in registers: stores to the record may
  // alias members, never locals whose address does not escape. Flattened:
  // every call with a body, down to the loop bodies that ForEachJoint
  // unrolls, is inlined, so that a step is one straight-line block.
  template <bool kRecord, bool kSums>
  [[gnu::flatten]] RunStatus Run(int64_t end, const TrajectorySink& sink) {
    const int k = joints;
    const ResolverKind kind = kind_;
    const double damping = damping_, gain = gain_;
    const int channel = channel_;
    const double* const excitation = excitation_.data();
    const int64_t excited_until = static_cast<int64_t>(excitation_.size());
    const CircleReference circle = circle_;
    const double step = dt;
    const double ref_cos_minus_1 = ref_cos_minus_1_, ref_sin = ref_sin_;
    double* const record = kRecord ? sink.record - sink.origin : nullptr;
    const int64_t stride = sink.stride;
    const JointVector<K> l = l_;
    JointVector<K> q = std::move(q_), dq = std::move(dq_), grad = std::move(grad_),
                   back = std::move(back_), ct = std::move(ct_), st = std::move(st_);
    ArmState<K> state = std::move(state_);
    bool carried = arm_carried_;
    double ref_c = ref_c_, ref_s = ref_s_;
    Eigen::Vector2d x_now = x_now_;
    WindowSums sums;
    if constexpr (kSums) sums = *sink.sums;

    auto reference = [&](int64_t m) {
      TurnReference(m, circle.w0, step, ref_cos_minus_1, ref_sin, &ref_c, &ref_s);
      return ReferencePoint(circle, ref_c, ref_s, excitation, excited_until, channel, m);
    };

    int64_t m = n;
    for (; m < end; ++m) {
      // x_ref(t_{m+1}) comes first, so that any sincos call of the step (at
      // an anchor) precedes its arithmetic: every vector register is
      // caller-saved, and a call after the arm's evaluation would send the
      // Jacobian and the sums through the stack.
      const Eigen::Vector2d x_next = reference(m + 1);
      if (!EvaluateArmAt(m, l, q, &ct, &st, &carried, &state)) {
        status = StopStatus(state);
        break;
      }
      if constexpr (kRecord) Record(record + m, stride, q);
      if constexpr (kSums) {
        const double det = state.det();
        ++sums.count;
        sums.error2_max = std::max(sums.error2_max, (x_now - state.tip).squaredNorm());
        sums.det_min = std::min(sums.det_min, det);
        sums.det_max = std::max(sums.det_max, det);
        sums.mu_sum += std::sqrt(det);
        const Eigenvalues2 eig = SymmetricEigenvalues(state.jjt_a, state.jjt_b, state.jjt_c);
        sums.lambda_min_sum += eig.min;
        sums.lambda_max_sum += eig.max;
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
      carried = TurnAngles<K>(dq, &ct, &st);
      x_now = x_next;
    }
    n = m;
    q_ = std::move(q);
    dq_ = std::move(dq);
    grad_ = std::move(grad);
    back_ = std::move(back);
    ct_ = std::move(ct);
    st_ = std::move(st);
    state_ = std::move(state);
    arm_carried_ = carried;
    ref_c_ = ref_c;
    ref_s_ = ref_s;
    x_now_ = x_now;
    if constexpr (kSums) *sink.sums = sums;
    return status;
  }

  const ResolverKind kind_;
  const double damping_;  // lambda^2 for DLS, m^2
  const double gain_;
  const int channel_;
  const absl::Span<const double> excitation_;
  const CircleReference circle_;
  JointVector<K> l_, q_, dq_, grad_, back_;
  JointVector<K> ct_, st_;    // cos and sin of the absolute angles of q_n
  bool arm_carried_ = false;  // ct_, st_ hold the current angles' values
  ArmState<K> state_;
  double ref_cos_minus_1_ = 0, ref_sin_ = 0;
  double ref_c_ = 1, ref_s_ = 0;  // cos and sin of w0 t_m for the last m asked for
  Eigen::Vector2d x_now_;         // x_ref(t_n)
};

std::unique_ptr<Trajectory::Impl> MakeKernel(const TrajectoryRequest& request) {
  if (request.kernel == Kernel::kAuto) {
    switch (request.arm.joints()) {
      case 2:
        return std::make_unique<KernelRun<2>>(request);
      case 3:
        return std::make_unique<KernelRun<3>>(request);
      case 4:
        return std::make_unique<KernelRun<4>>(request);
      case 5:
        return std::make_unique<KernelRun<5>>(request);
      case 6:
        return std::make_unique<KernelRun<6>>(request);
      case 7:
        return std::make_unique<KernelRun<7>>(request);
      case 8:
        return std::make_unique<KernelRun<8>>(request);
      case 16:
        return std::make_unique<KernelRun<16>>(request);
      default:
        break;
    }
  }
  return std::make_unique<KernelRun<Eigen::Dynamic>>(request);
}

}  // namespace

Trajectory::Trajectory(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Trajectory::Trajectory(Trajectory&&) noexcept = default;
Trajectory& Trajectory::operator=(Trajectory&&) noexcept = default;
Trajectory::~Trajectory() = default;

absl::StatusOr<Trajectory> Trajectory::Start(const TrajectoryRequest& request) {
  if (absl::Status s = ValidateTrajectoryRequest(request); !s.ok()) return s;
  return Trajectory(MakeKernel(request));
}

RunStatus Trajectory::status() const { return impl_->status; }
int64_t Trajectory::sample() const { return impl_->n; }
double Trajectory::time() const { return static_cast<double>(impl_->n) * impl_->dt; }
int Trajectory::joints() const { return impl_->joints; }
absl::Span<const double> Trajectory::q() const { return impl_->q(); }
RunStatus Trajectory::Advance(int64_t end, const TrajectorySink& sink) {
  return impl_->Advance(end, sink);
}
RunStatus Trajectory::Observe(const TrajectorySink& sink) { return impl_->Observe(sink); }

SimulationResult RecordWindow(Trajectory& run, int64_t samples, bool record_q,
                              absl::Span<WindowSums> blocks) {
  SimulationResult result;
  result.joints = run.joints();
  const int64_t origin = run.sample();
  TrajectorySink window;
  if (record_q) {
    result.stride = samples + 1;
    // Unset until the run writes it; a run that stops early clears it.
    result.q.resize(static_cast<size_t>(result.joints) * result.stride);
    window.record = result.q.data();
    window.stride = result.stride;
    window.origin = origin;
  }
  const int64_t count = static_cast<int64_t>(blocks.size());
  WindowSums total;
  for (int64_t b = 0; b < count; ++b) {
    window.sums = &blocks[b];
    run.Advance(origin + (b + 1) * samples / count, window);
    total.Merge(blocks[b]);
  }
  window.sums = nullptr;
  if (run.Observe(window) != RunStatus::kOk) {
    result.status = run.status();
    result.stop_sample = run.sample();
    result.stop_time = run.time();
    result.q.clear();
    return result;
  }
  result.stats = total.Stats();
  return result;
}

absl::StatusOr<SimulationResult> Simulate(const SimulationRequest& request) {
  if (absl::Status s = ValidateSimulationRequest(request); !s.ok()) return s;
  absl::StatusOr<Trajectory> run = Trajectory::Start(request);
  if (!run.ok()) return run.status();
  run->Advance(request.window_start);
  WindowSums sums;
  return RecordWindow(*run, request.window_samples, request.record_q, absl::MakeSpan(&sums, 1));
}

}  // namespace clpsweep::engine
