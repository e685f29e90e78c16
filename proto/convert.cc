#include "proto/convert.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace clpsweep::wire {
namespace {

engine::AxisSpec AxisFromProto(const v1::Axis& axis) {
  engine::AxisSpec out;
  out.values.assign(axis.values().begin(), axis.values().end());
  if (axis.has_start()) out.start = axis.start();
  if (axis.has_stop()) out.stop = axis.stop();
  if (axis.has_step()) out.step = axis.step();
  if (axis.has_count()) out.count = axis.count();
  return out;
}

// The transient: FIXED when asked, or when only transient_cycles is given
// (a count means a fixed transient), SETTLE otherwise; the options of the
// other mode are refused rather than ignored.
absl::StatusOr<engine::TransientOptions> TransientFromProto(const v1::SweepSpec& spec) {
  engine::TransientOptions out;
  const bool settle_options = spec.has_settle_tol() || spec.has_settle_cycles() ||
                              spec.has_max_transient_cycles() || spec.has_stall_cycles();
  switch (spec.transient()) {
    case v1::TRANSIENT_MODE_UNSPECIFIED:
      out.mode = spec.has_transient_cycles() && !settle_options ? engine::TransientMode::kFixed
                                                                : engine::TransientMode::kSettle;
      break;
    case v1::TRANSIENT_MODE_FIXED:
      out.mode = engine::TransientMode::kFixed;
      break;
    case v1::TRANSIENT_MODE_SETTLE:
      out.mode = engine::TransientMode::kSettle;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("transient: unknown mode ", static_cast<int>(spec.transient())));
  }
  if (out.mode == engine::TransientMode::kFixed && settle_options) {
    return absl::InvalidArgumentError(
        "settle_tol, settle_cycles, max_transient_cycles and stall_cycles apply to the settle "
        "transient, not the fixed one");
  }
  if (out.mode == engine::TransientMode::kSettle && spec.has_transient_cycles()) {
    return absl::InvalidArgumentError(
        "transient_cycles applies to the fixed transient; the settle transient takes "
        "max_transient_cycles");
  }
  if (spec.has_transient_cycles()) out.fixed_cycles = spec.transient_cycles();
  if (spec.has_settle_tol()) out.tolerance = spec.settle_tol();
  if (spec.has_settle_cycles()) out.settle_cycles = spec.settle_cycles();
  if (spec.has_max_transient_cycles()) out.max_cycles = spec.max_transient_cycles();
  if (spec.has_stall_cycles()) out.rule.stall_cycles = spec.stall_cycles();
  if (absl::Status s = engine::ValidateTransientOptions(out); !s.ok()) return s;
  return out;
}

}  // namespace

absl::StatusOr<engine::ResolverKind> ResolverFromProto(v1::Resolver kind) {
  switch (kind) {
    case v1::RESOLVER_CLP:
      return engine::ResolverKind::kClp;
    case v1::RESOLVER_OLP:
      return engine::ResolverKind::kOlp;
    case v1::RESOLVER_DLS:
      return engine::ResolverKind::kDls;
    case v1::RESOLVER_GP:
      return engine::ResolverKind::kGp;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("resolver: unspecified or unknown value ", static_cast<int>(kind)));
  }
}

absl::Status CheckLength(absl::string_view field, absl::string_view value, size_t max) {
  if (value.size() <= max) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat(field, " is ", value.size(), " bytes, more than the limit of ", max));
}

std::vector<FieldProblem> ResolverSpecProblems(const v1::ResolverSpec& resolver) {
  std::vector<FieldProblem> problems;
  if (resolver.kind() != v1::RESOLVER_DLS && resolver.has_dls_lambda()) {
    problems.push_back({"dls_lambda", "only a DLS resolver takes dls_lambda"});
  }
  if (resolver.kind() != v1::RESOLVER_GP && resolver.has_gp_gain()) {
    problems.push_back({"gp_gain", "only a GP resolver takes gp_gain"});
  }
  return problems;
}

absl::StatusOr<engine::SweepSpec> SweepFromProto(const v1::SweepSpec& spec) {
  if (absl::Status s = CheckLength("name", spec.name(), kMaxNameBytes); !s.ok()) return s;
  engine::SweepSpec out;
  out.name = spec.name();
  for (int i = 0; i < spec.robots_size(); ++i) {
    const v1::Robot& robot = spec.robots(i);
    engine::Arm arm;
    if (robot.links_size() > 0) {
      if (robot.joints() != 0 && robot.joints() != robot.links_size()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "robots[", i, "]: ", robot.joints(), " joints but ", robot.links_size(), " links"));
      }
      arm.links.assign(robot.links().begin(), robot.links().end());
      arm.masses.assign(robot.masses().begin(), robot.masses().end());
    } else if (robot.joints() > engine::kMaxJoints) {
      // Refused before EqualArm allocates a link per joint.
      return absl::InvalidArgumentError(absl::StrCat(
          "robots[", i, "]: ", robot.joints(), " joints; an arm has at most ", engine::kMaxJoints));
    } else if (robot.joints() > 0) {
      arm = engine::EqualArm(robot.joints());
      if (robot.masses_size() > 0) arm.masses.assign(robot.masses().begin(), robot.masses().end());
    } else {
      return absl::InvalidArgumentError(
          absl::StrCat("robots[", i, "]: give joints >= 2 or a list of links"));
    }
    out.robots.push_back(std::move(arm));
  }
  for (int i = 0; i < spec.resolvers_size(); ++i) {
    const v1::ResolverSpec& resolver = spec.resolvers(i);
    absl::StatusOr<engine::ResolverKind> kind = ResolverFromProto(resolver.kind());
    if (const std::vector<FieldProblem> problems = ResolverSpecProblems(resolver);
        kind.ok() && !problems.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("resolvers[", i, "].", problems[0].field, ": ", problems[0].reason));
    }
    if (!kind.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("resolvers[", i, "]: ", kind.status().message()));
    }
    engine::ResolverOptions options;
    options.kind = *kind;
    // The axis sets the parameter of its kind's resolver: one given on the
    // resolver too would be ignored, so it is refused.
    if (resolver.has_dls_lambda() && spec.has_dls_lambda()) {
      return absl::InvalidArgumentError(
          absl::StrCat("resolvers[", i,
                       "].dls_lambda: the sweep's dls_lambda axis sets it; give one or the other"));
    }
    if (resolver.has_gp_gain() && spec.has_gp_gain()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "resolvers[", i, "].gp_gain: the sweep's gp_gain axis sets it; give one or the other"));
    }
    if (resolver.has_dls_lambda()) options.dls_lambda = resolver.dls_lambda();
    if (resolver.has_gp_gain()) options.gp_gain = resolver.gp_gain();
    out.resolvers.push_back(options);
  }
  if (out.resolvers.empty()) out.resolvers.push_back({});  // CLP
  out.r = AxisFromProto(spec.r());
  out.rho = AxisFromProto(spec.rho());
  out.w0 = spec.has_w0() ? AxisFromProto(spec.w0()) : engine::AxisSpec{{3.0}, {}, {}, {}, {}};
  // An optional axis that is set must have values: an empty one would read
  // as no axis at all.
  const std::pair<const char*, engine::AxisSpec*> optional_axes[] = {
      {"dls_lambda", &out.dls_lambda}, {"gp_gain", &out.gp_gain}, {"link_scale", &out.link_scale}};
  const v1::Axis* wire_axes[] = {spec.has_dls_lambda() ? &spec.dls_lambda() : nullptr,
                                 spec.has_gp_gain() ? &spec.gp_gain() : nullptr,
                                 spec.has_link_scale() ? &spec.link_scale() : nullptr};
  for (int a = 0; a < 3; ++a) {
    if (wire_axes[a] == nullptr) continue;
    *optional_axes[a].second = AxisFromProto(*wire_axes[a]);
    if (!engine::AxisGiven(*optional_axes[a].second)) {
      return absl::InvalidArgumentError(absl::StrCat(optional_axes[a].first, ": no values"));
    }
  }
  if (spec.has_dt()) out.dt = spec.dt();
  if (spec.has_cycles()) out.cycles = spec.cycles();
  absl::StatusOr<engine::TransientOptions> transient = TransientFromProto(spec);
  if (!transient.ok()) return transient.status();
  out.transient = *transient;
  out.q0.assign(spec.q0().begin(), spec.q0().end());
  if (spec.has_points_per_job()) out.points_per_job = spec.points_per_job();
  switch (spec.unreachable()) {
    case v1::UNREACHABLE_POINTS_UNSPECIFIED:
    case v1::UNREACHABLE_POINTS_REFUSE:
      out.unreachable = engine::UnreachablePoints::kRefuse;
      break;
    case v1::UNREACHABLE_POINTS_SKIP:
      out.unreachable = engine::UnreachablePoints::kSkip;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("unreachable: unknown value ", spec.unreachable(), " (REFUSE or SKIP)"));
  }

  engine::AnalysisOptions& analyses = out.analyses;
  analyses.dimensions = analyses.spectrum = analyses.phase_plane = false;
  engine::ExcitationOptions& excitation = out.experiment.excitation;
  if (spec.analyses_size() == 0) {
    analyses.dimensions = analyses.spectrum = true;
  }
  for (int i = 0; i < spec.analyses_size(); ++i) {
    switch (spec.analyses(i)) {
      case v1::ANALYSIS_DIMENSIONS:
        analyses.dimensions = true;
        break;
      case v1::ANALYSIS_SPECTRUM:
        analyses.spectrum = true;
        break;
      case v1::ANALYSIS_PHASE_PLANE:
        analyses.phase_plane = true;
        break;
      case v1::ANALYSIS_DOUBLET:
      case v1::ANALYSIS_NOISE: {
        const engine::ExcitationKind kind = spec.analyses(i) == v1::ANALYSIS_DOUBLET
                                                ? engine::ExcitationKind::kDoublet
                                                : engine::ExcitationKind::kWhiteNoise;
        if (excitation.kind != engine::ExcitationKind::kNone && excitation.kind != kind) {
          return absl::InvalidArgumentError(
              "analyses: DOUBLET and NOISE are separate experiments; submit one sweep for each");
        }
        excitation.kind = kind;
        break;
      }
      case v1::ANALYSIS_LYAPUNOV:
        analyses.lyapunov = true;
        break;
      default:
        return absl::InvalidArgumentError(absl::StrCat("analyses[", i,
                                                       "]: unspecified or unknown value ",
                                                       static_cast<int>(spec.analyses(i))));
    }
  }
  const v1::AnalysisOptions& o = spec.options();
  if (o.has_j_min()) analyses.box.j_min = o.j_min();
  if (o.has_j_max()) analyses.box.j_max = o.j_max();
  if (o.has_f_max()) analyses.spectrum_options.f_max = o.f_max();
  if (o.has_decimation()) analyses.spectrum_options.decimation = o.decimation();
  if (o.has_phase_plane_points()) analyses.phase_plane_points = o.phase_plane_points();
  switch (o.channel()) {
    case v1::CHANNEL_UNSPECIFIED:
    case v1::CHANNEL_X:
      excitation.channel = engine::Channel::kX;
      break;
    case v1::CHANNEL_Y:
      excitation.channel = engine::Channel::kY;
      break;
    default:
      return absl::InvalidArgumentError("options.channel: unknown value");
  }
  if (o.has_amplitude()) excitation.amplitude = o.amplitude();
  if (o.has_sigma()) excitation.sigma = o.sigma();
  if (o.has_seed()) excitation.seed = o.seed();
  if (o.has_bands()) out.experiment.response.bands = o.bands();
  if (o.has_w_max()) out.experiment.response.w_max = o.w_max();
  if (o.has_w_min()) out.experiment.response.w_min = o.w_min();
  if (o.has_response_cycles()) out.experiment.record_cycles = o.response_cycles();
  if (o.has_dim_l_blocks()) analyses.dim_l_blocks = o.dim_l_blocks();
  if (o.has_lyapunov_every()) analyses.lyapunov_options.reorthonormalize_every = o.lyapunov_every();
  if (o.has_lyapunov_blocks()) analyses.lyapunov_options.blocks = o.lyapunov_blocks();
  if (o.has_lyapunov_points()) analyses.lyapunov_options.convergence_points = o.lyapunov_points();
  switch (o.estimator()) {
    case v1::RESPONSE_ESTIMATOR_UNSPECIFIED:
    case v1::RESPONSE_ESTIMATOR_H1:
      out.experiment.response.estimator = engine::ResponseEstimatorKind::kH1;
      break;
    case v1::RESPONSE_ESTIMATOR_POWER_RATIO:
      out.experiment.response.estimator = engine::ResponseEstimatorKind::kPowerRatio;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("options.estimator: unknown value ", static_cast<int>(o.estimator())));
  }
  switch (o.dc_scale()) {
    case v1::DC_SCALE_UNSPECIFIED:
    case v1::DC_SCALE_MEAN:
      out.dc_scale = engine::DcScale::kMean;
      break;
    case v1::DC_SCALE_INTEGRAL:
      out.dc_scale = engine::DcScale::kIntegral;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("options.dc_scale: unknown value ", static_cast<int>(o.dc_scale())));
  }
  return out;
}

absl::StatusOr<engine::PointSpec> PointSpecAt(const engine::SweepSpec& sweep,
                                              const v1::PointCoordinates& at) {
  if (at.robot_index() < 0 || at.robot_index() >= static_cast<int>(sweep.robots.size()) ||
      at.resolver_index() < 0 || at.resolver_index() >= static_cast<int>(sweep.resolvers.size())) {
    return absl::InvalidArgumentError("point coordinates outside the sweep's robots or resolvers");
  }
  engine::PointPlace place{.r = at.r(), .rho = at.rho(), .w0 = at.w0()};
  if (at.has_link_scale()) place.link_scale = at.link_scale();
  if (at.has_dls_lambda()) place.dls_lambda = at.dls_lambda();
  if (at.has_gp_gain()) place.gp_gain = at.gp_gain();
  return engine::SweepPointSpec(sweep, at.robot_index(), at.resolver_index(), place);
}

absl::StatusOr<engine::PointSpec> PointSpecFromProto(const v1::SweepSpec& spec,
                                                     const v1::PointCoordinates& at) {
  absl::StatusOr<engine::SweepSpec> sweep = SweepFromProto(spec);
  if (!sweep.ok()) return sweep.status();
  return PointSpecAt(*sweep, at);
}

v1::Resolver ResolverToProto(engine::ResolverKind kind) {
  switch (kind) {
    case engine::ResolverKind::kClp:
      return v1::RESOLVER_CLP;
    case engine::ResolverKind::kOlp:
      return v1::RESOLVER_OLP;
    case engine::ResolverKind::kDls:
      return v1::RESOLVER_DLS;
    case engine::ResolverKind::kGp:
      return v1::RESOLVER_GP;
  }
  return v1::RESOLVER_UNSPECIFIED;
}

v1::Regime RegimeToProto(engine::Regime regime) {
  switch (regime) {
    case engine::Regime::kPeriodic:
      return v1::REGIME_PERIODIC;
    case engine::Regime::kChaotic:
      return v1::REGIME_CHAOTIC;
    case engine::Regime::kUnsettled:
      return v1::REGIME_UNSETTLED;
  }
  return v1::REGIME_UNSPECIFIED;
}

absl::StatusOr<engine::Regime> RegimeFromProto(v1::Regime regime) {
  switch (regime) {
    case v1::REGIME_PERIODIC:
      return engine::Regime::kPeriodic;
    case v1::REGIME_CHAOTIC:
      return engine::Regime::kChaotic;
    case v1::REGIME_UNSETTLED:
      return engine::Regime::kUnsettled;
    default:
      return absl::InvalidArgumentError("a result needs regime PERIODIC, CHAOTIC or UNSETTLED");
  }
}

v1::PointStatus PointStatusToProto(engine::PointStatus status) {
  switch (status) {
    case engine::PointStatus::kOk:
      return v1::POINT_STATUS_OK;
    case engine::PointStatus::kSingular:
      return v1::POINT_STATUS_SINGULAR;
    case engine::PointStatus::kDiverged:
      return v1::POINT_STATUS_DIVERGED;
    case engine::PointStatus::kFailed:
      return v1::POINT_STATUS_FAILED;
    case engine::PointStatus::kUnreachable:
      return v1::POINT_STATUS_UNREACHABLE;
  }
  return v1::POINT_STATUS_UNSPECIFIED;
}

namespace {

void LyapunovToProto(const engine::LyapunovResult& in, v1::LyapunovSpectrum* out) {
  const engine::LyapunovSpectrum& s = in.spectrum;
  out->mutable_exponents()->Assign(s.exponents.begin(), s.exponents.end());
  out->mutable_block_std()->Assign(s.block_std.begin(), s.block_std.end());
  out->set_kaplan_yorke(s.kaplan_yorke);
  out->mutable_convergence()->Assign(s.convergence.begin(), s.convergence.end());
  out->mutable_convergence_steps()->Assign(s.convergence_steps.begin(), s.convergence_steps.end());
  out->set_step_seconds(in.step_seconds);
  out->set_steps_per_cycle(in.steps_per_cycle);
}

// The spectrum's arrays must pair up (k exponents, k spreads, rows of k) and
// every value be finite; the scales positive.
absl::StatusOr<engine::LyapunovResult> LyapunovFromProto(const v1::LyapunovSpectrum& in) {
  engine::LyapunovResult out;
  engine::LyapunovSpectrum& s = out.spectrum;
  s.exponents.assign(in.exponents().begin(), in.exponents().end());
  s.block_std.assign(in.block_std().begin(), in.block_std().end());
  s.kaplan_yorke = in.kaplan_yorke();
  s.convergence.assign(in.convergence().begin(), in.convergence().end());
  s.convergence_steps.assign(in.convergence_steps().begin(), in.convergence_steps().end());
  out.step_seconds = in.step_seconds();
  out.steps_per_cycle = in.steps_per_cycle();
  const size_t k = s.exponents.size();
  if (k == 0 || s.block_std.size() != k || s.convergence.size() != k * s.convergence_steps.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "a result's Lyapunov spectrum has ", k, " exponents, ", s.block_std.size(),
        " spreads and ", s.convergence.size(), " convergence values for ",
        s.convergence_steps.size(), " steps"));
  }
  const auto finite = [](const std::vector<double>& v) {
    return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
  };
  if (!finite(s.exponents) || !finite(s.block_std) || !finite(s.convergence) ||
      !std::isfinite(s.kaplan_yorke)) {
    return absl::InvalidArgumentError("a result holds a non-finite Lyapunov value");
  }
  if (!(std::isfinite(out.step_seconds) && out.step_seconds > 0 &&
        std::isfinite(out.steps_per_cycle) && out.steps_per_cycle > 0)) {
    return absl::InvalidArgumentError("a result's Lyapunov scales must be finite and > 0");
  }
  return out;
}

}  // namespace

void PointResultToProto(const engine::PointResult& result, v1::PointResult* out) {
  out->set_status(PointStatusToProto(result.status));
  out->set_error(result.error);
  out->set_stop_time(result.stop_time);
  out->mutable_q0()->Assign(result.q0.begin(), result.q0.end());
  out->set_tracking_error_max(result.tracking_error_max);
  out->set_mu_min(result.mu_min);
  out->set_mu_mean(result.mu_mean);
  out->set_mu_max(result.mu_max);
  out->set_drift_norm(result.drift_norm);
  out->set_drift_cycles(result.drift_cycles);
  out->set_lambda1(result.lambda1);
  out->set_lambda2(result.lambda2);
  if (result.dim_l) out->set_dim_l(*result.dim_l);
  out->set_dim_l_reason(result.dim_l_reason);
  if (result.dim_l_blocks) {
    out->mutable_dim_l_blocks()->Assign(result.dim_l_blocks->values.begin(),
                                        result.dim_l_blocks->values.end());
    out->set_dim_l_min(result.dim_l_blocks->min);
    out->set_dim_l_max(result.dim_l_blocks->max);
    out->set_dim_l_std(result.dim_l_blocks->std);
  }
  out->set_transient_cycles(result.transient_cycles);
  out->set_settled(result.settled);
  out->set_regime(RegimeToProto(result.regime));
  if (result.settle_step) out->set_settle_step(*result.settle_step);
  out->mutable_settle_steps()->Assign(result.settle_steps.begin(), result.settle_steps.end());
  if (result.lyapunov) LyapunovToProto(*result.lyapunov, out->mutable_lyapunov());
  for (const engine::JointMetrics& joint : result.joints) {
    v1::JointResult* j = out->add_joints();
    j->set_drift(joint.drift);
    j->set_dc(joint.dc);
    if (joint.dim_c) {
      j->set_dim_c(joint.dim_c->dim);
      j->set_dim_c_r2(joint.dim_c->r2);
      if (joint.dim_c->stderr_dim) j->set_dim_c_stderr(*joint.dim_c->stderr_dim);
      for (const engine::BoxCount& c : joint.dim_c->counts) {
        v1::BoxCount* count = j->add_box_counts();
        count->set_j(c.j);
        count->set_eps(c.eps);
        count->set_count(c.count);
      }
    }
    if (joint.spectrum) {
      j->mutable_spectrum_ratio()->Assign(joint.spectrum->ratio.begin(),
                                          joint.spectrum->ratio.end());
      j->mutable_spectrum_magnitude()->Assign(joint.spectrum->magnitude.begin(),
                                              joint.spectrum->magnitude.end());
      j->set_spectrum_dc(joint.spectrum->dc);
      j->set_has_spectrum(true);
    }
    if (joint.phase_plane) {
      j->mutable_phase_q()->Assign(joint.phase_plane->q.begin(), joint.phase_plane->q.end());
      j->mutable_phase_qd()->Assign(joint.phase_plane->qd.begin(), joint.phase_plane->qd.end());
      j->set_has_phase_plane(true);
    }
    if (joint.response) {
      j->set_has_response(true);
      for (const engine::ResponseBand& band : joint.response->bands) {
        j->add_response_w(band.w);
        j->add_response_re(band.g.real());
        j->add_response_im(band.g.imag());
        j->add_response_bins(band.bins);
      }
      if (joint.response->fit) {
        v1::FractionalFit* fit = j->mutable_fit();
        fit->set_k(joint.response->fit->model.k);
        fit->set_a(joint.response->fit->model.a);
        fit->set_b(joint.response->fit->model.b);
        fit->set_alpha(joint.response->fit->model.alpha);
        fit->set_rms_db(joint.response->fit->rms_db);
      }
      j->set_fit_error(joint.response->fit_error);
    }
  }
}

absl::StatusOr<engine::PointResult> PointResultFromProto(const v1::PointResult& in) {
  engine::PointResult out;
  switch (in.status()) {
    case v1::POINT_STATUS_OK:
      out.status = engine::PointStatus::kOk;
      break;
    case v1::POINT_STATUS_SINGULAR:
      out.status = engine::PointStatus::kSingular;
      break;
    case v1::POINT_STATUS_DIVERGED:
      out.status = engine::PointStatus::kDiverged;
      break;
    case v1::POINT_STATUS_FAILED:
      out.status = engine::PointStatus::kFailed;
      break;
    case v1::POINT_STATUS_UNREACHABLE:
      out.status = engine::PointStatus::kUnreachable;
      break;
    default:
      return absl::InvalidArgumentError(
          "a result needs status OK, SINGULAR, DIVERGED, FAILED or UNREACHABLE");
  }
  if (absl::Status s = CheckLength("error", in.error(), kMaxErrorBytes); !s.ok()) return s;
  if (absl::Status s = CheckLength("dim_l_reason", in.dim_l_reason(), kMaxErrorBytes); !s.ok()) {
    return s;
  }
  out.error = in.error();
  out.stop_time = in.stop_time();
  out.q0.assign(in.q0().begin(), in.q0().end());
  out.tracking_error_max = in.tracking_error_max();
  out.mu_min = in.mu_min();
  out.mu_mean = in.mu_mean();
  out.mu_max = in.mu_max();
  out.drift_norm = in.drift_norm();
  out.drift_cycles = in.drift_cycles();
  out.lambda1 = in.lambda1();
  out.lambda2 = in.lambda2();
  if (in.has_dim_l()) out.dim_l = in.dim_l();
  out.dim_l_reason = in.dim_l_reason();
  auto finite = [](double v) { return std::isfinite(v); };
  for (double v : {out.tracking_error_max, out.mu_min, out.mu_mean, out.mu_max, out.drift_norm,
                   out.lambda1, out.lambda2, out.stop_time}) {
    if (!finite(v)) return absl::InvalidArgumentError("a result holds a non-finite metric");
  }
  if (out.dim_l && !finite(*out.dim_l)) {
    return absl::InvalidArgumentError("a result holds a non-finite dim_l");
  }
  if (in.dim_l_blocks_size() > 0) {
    if (!in.has_dim_l_min() || !in.has_dim_l_max() || !in.has_dim_l_std()) {
      return absl::InvalidArgumentError("a result's dim_L blocks come without their spread");
    }
    engine::BlockSpread blocks;
    blocks.values.assign(in.dim_l_blocks().begin(), in.dim_l_blocks().end());
    blocks.min = in.dim_l_min();
    blocks.max = in.dim_l_max();
    blocks.std = in.dim_l_std();
    for (double v : blocks.values) {
      if (!finite(v)) return absl::InvalidArgumentError("a result holds a non-finite dim_L block");
    }
    if (!finite(blocks.min) || !finite(blocks.max) || !finite(blocks.std)) {
      return absl::InvalidArgumentError("a result holds a non-finite dim_L spread");
    }
    out.dim_l_blocks = std::move(blocks);
  }
  // A point that did not end OK has no transient to speak of: its regime may
  // be left unspecified (UNSETTLED).
  if (out.status == engine::PointStatus::kOk || in.regime() != v1::REGIME_UNSPECIFIED) {
    absl::StatusOr<engine::Regime> regime = RegimeFromProto(in.regime());
    if (!regime.ok()) return regime.status();
    out.regime = *regime;
  }
  out.transient_cycles = in.transient_cycles();
  out.settled = in.settled();
  if (out.transient_cycles < 0) {
    return absl::InvalidArgumentError("a result has a negative transient");
  }
  if (out.settled != (out.regime == engine::Regime::kPeriodic)) {
    return absl::InvalidArgumentError("a result is settled exactly when its regime is PERIODIC");
  }
  if (in.has_settle_step()) {
    if (!finite(in.settle_step()) || in.settle_step() < 0) {
      return absl::InvalidArgumentError("a result's settle step must be finite and >= 0");
    }
    out.settle_step = in.settle_step();
  }
  out.settle_steps.assign(in.settle_steps().begin(), in.settle_steps().end());
  if (in.has_lyapunov()) {
    absl::StatusOr<engine::LyapunovResult> lyapunov = LyapunovFromProto(in.lyapunov());
    if (!lyapunov.ok()) return lyapunov.status();
    out.lyapunov = *std::move(lyapunov);
  }
  for (double v : out.settle_steps) {
    if (!finite(v) || v < 0) {
      return absl::InvalidArgumentError("a result's settle steps must be finite and >= 0");
    }
  }
  for (const v1::JointResult& j : in.joints()) {
    engine::JointMetrics joint;
    joint.drift = j.drift();
    joint.dc = j.dc();
    if (!finite(joint.drift) || !finite(joint.dc)) {
      return absl::InvalidArgumentError("a result holds a non-finite joint metric");
    }
    if (j.has_dim_c()) {
      engine::BoxDimension dim;
      dim.dim = j.dim_c();
      dim.r2 = j.dim_c_r2();
      if (j.has_dim_c_stderr()) {
        if (!finite(j.dim_c_stderr())) {
          return absl::InvalidArgumentError("a result holds a non-finite dim_c standard error");
        }
        dim.stderr_dim = j.dim_c_stderr();
      }
      for (const v1::BoxCount& c : j.box_counts())
        dim.counts.push_back({c.j(), c.eps(), c.count()});
      joint.dim_c = std::move(dim);
    }
    if (j.has_spectrum()) {
      if (j.spectrum_ratio_size() != j.spectrum_magnitude_size()) {
        return absl::InvalidArgumentError("a spectrum has ratios and magnitudes of unequal length");
      }
      engine::Spectrum spectrum;
      spectrum.ratio.assign(j.spectrum_ratio().begin(), j.spectrum_ratio().end());
      spectrum.magnitude.assign(j.spectrum_magnitude().begin(), j.spectrum_magnitude().end());
      spectrum.dc = j.spectrum_dc();
      joint.spectrum = std::move(spectrum);
    }
    if (j.has_phase_plane()) {
      if (j.phase_q_size() != j.phase_qd_size()) {
        return absl::InvalidArgumentError("a phase plane has q and qd of unequal length");
      }
      joint.phase_plane = engine::PhasePlane{{j.phase_q().begin(), j.phase_q().end()},
                                             {j.phase_qd().begin(), j.phase_qd().end()}};
    }
    if (absl::Status s = CheckLength("fit_error", j.fit_error(), kMaxErrorBytes); !s.ok()) {
      return s;
    }
    if (j.has_response()) {
      const int n = j.response_w_size();
      if (j.response_re_size() != n || j.response_im_size() != n || j.response_bins_size() != n) {
        return absl::InvalidArgumentError("a response has bands of unequal length");
      }
      engine::JointResponse response;
      for (int b = 0; b < n; ++b) {
        response.bands.push_back(
            {j.response_w(b), {j.response_re(b), j.response_im(b)}, j.response_bins(b)});
      }
      if (j.has_fit()) {
        response.fit = engine::FractionalFit{
            {j.fit().k(), j.fit().a(), j.fit().b(), j.fit().alpha()}, j.fit().rms_db()};
      }
      response.fit_error = j.fit_error();
      joint.response = std::move(response);
    }
    out.joints.push_back(std::move(joint));
  }
  return out;
}

grpc::Status ToGrpcStatus(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  v1::CoordinatorError details;
  details.set_code(static_cast<int>(status.code()));
  details.set_message(std::string(status.message()));
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()),
                      details.SerializeAsString());
}

bool FromCoordinator(const grpc::Status& status) {
  v1::CoordinatorError details;
  return !status.ok() && !status.error_details().empty() &&
         details.ParseFromString(status.error_details()) &&
         details.code() == static_cast<int>(status.error_code());
}

absl::Status FromGrpcStatus(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
}

}  // namespace clpsweep::wire
