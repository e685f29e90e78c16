#include "engine/point.h"

#include <cmath>
#include <new>
#include <numbers>

#include "absl/strings/str_cat.h"
#include "engine/point_internal.h"
#include "engine/posture.h"
#include "engine/samples.h"
#include "engine/tangent.h"

namespace clpsweep::engine {

absl::string_view PointStatusName(PointStatus status) {
  switch (status) {
    case PointStatus::kOk:
      return "OK";
    case PointStatus::kSingular:
      return "SINGULAR";
    case PointStatus::kDiverged:
      return "DIVERGED";
    case PointStatus::kFailed:
      return "FAILED";
    case PointStatus::kUnreachable:
      return "UNREACHABLE";
  }
  return "UNKNOWN";
}

namespace {

// The physical caps of point.h, checked before ValidatePointSpec does any
// arithmetic on these values (non-finite values are left to the checks
// there, which name them).
absl::Status CheckPhysicalCaps(const PointSpec& spec) {
  const auto over = [](absl::string_view what, double value, double cap, absl::string_view unit) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " = ", value, unit, ": ", what, " is at most ", cap, unit));
  };
  if (spec.r > kMaxReach) return over("r", spec.r, kMaxReach, " m");
  if (spec.rho > kMaxReach) return over("rho", spec.rho, kMaxReach, " m");
  if (spec.w0 > kMaxW0) return over("w0", spec.w0, kMaxW0, " rad/s");
  if (spec.dt > kMaxDt) return over("dt", spec.dt, kMaxDt, " s");
  if (spec.cycles > kMaxCycles) return over("cycles", spec.cycles, kMaxCycles, "");
  if (MaxTransientCycles(spec.transient) > kMaxCycles) {
    return over("transient cycles", MaxTransientCycles(spec.transient), kMaxCycles, "");
  }
  if (spec.analyses.phase_plane_points > kMaxSamples) {
    return over("phase plane points", static_cast<double>(spec.analyses.phase_plane_points),
                static_cast<double>(kMaxSamples), "");
  }
  return absl::OkStatus();
}

// ValidatePointSpec, with the workspace check only when `reach`.
absl::Status ValidatePoint(const PointSpec& spec, bool reach) {
  if (absl::Status s = ValidateArm(spec.arm); !s.ok()) return s;
  if (absl::Status s = ValidateResolver(spec.resolver); !s.ok()) return s;
  if (absl::Status s = CheckPhysicalCaps(spec); !s.ok()) return s;
  if (!(std::isfinite(spec.w0) && spec.w0 > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("w0 must be finite and > 0 rad/s, got ", spec.w0));
  }
  if (!(std::isfinite(spec.dt) && spec.dt > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("dt must be finite and > 0 s, got ", spec.dt));
  }
  if (absl::Status s =
          reach ? CheckReachable(spec.arm, spec.r, spec.rho) : CheckCircle(spec.r, spec.rho);
      !s.ok()) {
    return s;
  }
  if (absl::Status s = ValidateTransientOptions(spec.transient); !s.ok()) return s;
  if (spec.cycles < 1 || spec.cycles > kMaxCycles) {
    return absl::InvalidArgumentError(
        absl::StrCat("cycles must be in 1..", kMaxCycles, ", got ", spec.cycles));
  }
  const double per_cycle = 2.0 * std::numbers::pi / (spec.w0 * spec.dt);
  if (per_cycle < 4) {
    return absl::InvalidArgumentError(absl::StrCat("dt = ", spec.dt, " s gives ", per_cycle,
                                                   " samples a cycle; at least 4 are needed"));
  }
  if (per_cycle * (static_cast<double>(MaxTransientCycles(spec.transient)) + spec.cycles) >
      static_cast<double>(kMaxSamples)) {
    return absl::InvalidArgumentError(absl::StrCat("the point needs more than ", kMaxSamples,
                                                   " samples; use fewer cycles or a larger dt"));
  }
  if (!spec.q0.empty()) {
    if (static_cast<int>(spec.q0.size()) != spec.arm.joints()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "q0 has ", spec.q0.size(), " angles for an arm of ", spec.arm.joints(), " joints"));
    }
    for (double v : spec.q0) {
      if (!std::isfinite(v)) return absl::InvalidArgumentError("q0 holds a non-finite angle");
    }
  }
  if (absl::Status s = ValidateBoxCountOptions(spec.analyses.box); !s.ok()) return s;
  if (absl::Status s = ValidateSpectrumOptions(spec.analyses.spectrum_options); !s.ok()) return s;
  if (spec.analyses.phase_plane_points < 2) {
    return absl::InvalidArgumentError(absl::StrCat("the phase plane needs at least 2 points, got ",
                                                   spec.analyses.phase_plane_points));
  }
  if (spec.analyses.dim_l_blocks < 2 || spec.analyses.dim_l_blocks > kMaxDimLBlocks) {
    return absl::InvalidArgumentError(absl::StrCat("dim_L blocks must be in 2..", kMaxDimLBlocks,
                                                   ", got ", spec.analyses.dim_l_blocks));
  }
  if (SamplesForCycles(spec.cycles, spec.w0, spec.dt) < spec.analyses.dim_l_blocks) {
    return absl::InvalidArgumentError(absl::StrCat("the window has fewer samples than the ",
                                                   spec.analyses.dim_l_blocks, " dim_L blocks"));
  }
  if (spec.analyses.lyapunov) {
    const LyapunovOptions& o = spec.analyses.lyapunov_options;
    if (o.blocks > kMaxLyapunovBlocks) {
      return absl::InvalidArgumentError(absl::StrCat(
          "the Lyapunov blocks must be at most ", kMaxLyapunovBlocks, ", got ", o.blocks));
    }
    if (o.convergence_points > kMaxConvergencePoints) {
      return absl::InvalidArgumentError(absl::StrCat("the Lyapunov convergence points must be at most ",
                                                     kMaxConvergencePoints, ", got ",
                                                     o.convergence_points));
    }
    // The window's n samples after the first are its n steps.
    if (absl::Status s =
            ValidateLyapunovOptions(o, SamplesForCycles(spec.cycles, spec.w0, spec.dt));
        !s.ok()) {
      return s;
    }
  }
  if (absl::Status s = ValidateExcitation(spec.experiment.excitation); !s.ok()) return s;
  if (spec.experiment.excitation.kind != ExcitationKind::kNone) {
    if (absl::Status s = ValidateResponseOptions(spec.experiment.response); !s.ok()) return s;
    const int record = spec.experiment.record_cycles;
    if (record < 0 || record > kMaxCycles) {
      return absl::InvalidArgumentError(absl::StrCat("the response record must be 0 (Nc) or 1..",
                                                     kMaxCycles, " cycles, got ", record));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidatePointSpec(const PointSpec& spec) { return ValidatePoint(spec, true); }

absl::Status ValidatePointSpecBesidesReach(const PointSpec& spec) {
  return ValidatePoint(spec, false);
}

std::vector<double> PoincareDrift(const SimulationResult& sim, int64_t window_start, double dt,
                                  double w0, double* norm, int* cycles) {
  const int k = sim.joints;
  const int64_t last = sim.stride - 1;  // last recorded sample, window-relative
  const double period_samples = 2.0 * std::numbers::pi / (w0 * dt);
  // Section times m T inside [t(window_start), t(window_start + last)].
  const int64_t m_first =
      static_cast<int64_t>(std::ceil(static_cast<double>(window_start) / period_samples - 1e-9));
  std::vector<double> previous(k), current(k), drift(k, 0.0);
  double norm_sum = 0;
  int count = 0;
  for (int64_t m = m_first;; ++m) {
    const double s = static_cast<double>(m) * period_samples - static_cast<double>(window_start);
    if (s > static_cast<double>(last) + 1e-9) break;
    const double clamped = std::max(0.0, std::min(s, static_cast<double>(last)));
    const int64_t i = std::min(static_cast<int64_t>(clamped), last);
    const double frac = clamped - static_cast<double>(i);
    // Cubic interpolation (CubicSectionWeights says why), linear at the
    // window's edges.
    const bool cubic = i >= 1 && i + 2 <= last;
    const CubicWeights c = CubicSectionWeights(frac);
    for (int j = 0; j < k; ++j) {
      absl::Span<const double> qj = sim.joint(j);
      if (cubic) {
        current[j] = c.w[0] * qj[i - 1] + c.w[1] * qj[i] + c.w[2] * qj[i + 1] + c.w[3] * qj[i + 2];
      } else {
        current[j] = i < last ? qj[i] + frac * (qj[i + 1] - qj[i]) : qj[i];
      }
    }
    if (m > m_first) {
      double sq = 0;
      for (int j = 0; j < k; ++j) {
        const double d = current[j] - previous[j];
        drift[j] += std::abs(d);
        sq += d * d;
      }
      norm_sum += std::sqrt(sq);
      ++count;
    }
    previous.swap(current);
  }
  if (count > 0) {
    for (double& d : drift) d /= count;
    norm_sum /= count;
  }
  *norm = norm_sum;
  *cycles = count;
  return drift;
}

absl::StatusOr<double> LyapunovDimension(double lambda1, double lambda2) {
  if (!(lambda1 > 0) || !(lambda2 > 0) || !std::isfinite(lambda1) || !std::isfinite(lambda2)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "dim_L needs positive eigenvalue means, got lambda1 = ", lambda1, ", lambda2 = ", lambda2));
  }
  const double denominator = std::log(lambda2);
  if (std::abs(denominator) < 1e-12) {
    return absl::InvalidArgumentError("dim_L is undefined: lambda2 = 1, so ln(lambda2) = 0");
  }
  return 1.0 - std::log(lambda1) / denominator;
}

std::optional<BlockSpread> BlockLyapunovDimensions(absl::Span<const WindowSums> blocks) {
  BlockSpread spread;
  double sum = 0;
  for (const WindowSums& block : blocks) {
    const WindowStats stats = block.Stats();
    absl::StatusOr<double> dim = LyapunovDimension(stats.lambda_min_mean, stats.lambda_max_mean);
    if (!dim.ok()) return std::nullopt;
    spread.values.push_back(*dim);
    sum += *dim;
  }
  const double n = static_cast<double>(spread.values.size());
  const double mean = sum / n;
  double ss = 0;
  spread.min = spread.max = spread.values.front();
  for (double v : spread.values) {
    spread.min = std::min(spread.min, v);
    spread.max = std::max(spread.max, v);
    ss += (v - mean) * (v - mean);
  }
  spread.std = std::sqrt(ss / (n - 1));
  return spread;
}

std::vector<double> LyapunovResult::ExponentsPerSecond() const {
  std::vector<double> out;
  for (double v : spectrum.exponents) out.push_back(PerSecond(v));
  return out;
}

std::vector<double> LyapunovResult::ExponentsPerCycle() const {
  std::vector<double> out;
  for (double v : spectrum.exponents) out.push_back(PerCycle(v));
  return out;
}

namespace {

PointResult Failed(PointStatus status, std::string error) {
  PointResult result;
  result.status = status;
  result.error = std::move(error);
  return result;
}

// The status of a stopped run, as a point result.
PointResult Stopped(const SimulationResult& sim, absl::string_view what) {
  PointResult result = Failed(
      sim.status == RunStatus::kSingular ? PointStatus::kSingular : PointStatus::kDiverged,
      absl::StrCat(what, ": ",
                   sim.status == RunStatus::kSingular ? "singular posture (det(J J^T) <= 1e-10)"
                                                      : "non-finite value",
                   " at t = ", sim.stop_time, " s"));
  result.stop_time = sim.stop_time;
  return result;
}

SimulationRequest BaseRequest(const PointSpec& spec, const std::vector<double>& q0) {
  SimulationRequest request;
  request.arm = spec.arm;
  request.reference = {spec.r, spec.rho, spec.w0};
  request.resolver = spec.resolver;
  request.dt = spec.dt;
  request.q0 = q0;
  return request;
}

// The frequency-response experiment: nominal and perturbed runs from t = 0
// over Nc cycles, dq = q(perturbed) - q(nominal) per joint.
absl::Status RunExperiment(const PointSpec& spec, const std::vector<double>& q0,
                           PointResult* result) {
  const int record_cycles =
      spec.experiment.record_cycles > 0 ? spec.experiment.record_cycles : spec.cycles;
  const int64_t n = SamplesForCycles(record_cycles, spec.w0, spec.dt);
  const std::vector<double> dx = ExcitationSignal(spec.experiment.excitation, spec.dt, n + 1);
  SimulationRequest request = BaseRequest(spec, q0);
  request.window_start = 0;
  request.window_samples = n;
  absl::StatusOr<SimulationResult> nominal = Simulate(request);
  if (!nominal.ok()) return nominal.status();
  if (nominal->status != RunStatus::kOk) {
    *result = Stopped(*nominal, "frequency response, nominal run");
    return absl::OkStatus();
  }
  request.excitation = dx;
  request.excitation_channel = spec.experiment.excitation.channel;
  absl::StatusOr<SimulationResult> perturbed = Simulate(request);
  if (!perturbed.ok()) return perturbed.status();
  if (perturbed->status != RunStatus::kOk) {
    *result = Stopped(*perturbed, "frequency response, perturbed run");
    return absl::OkStatus();
  }
  const absl::Span<const double> input(dx.data(), n);
  absl::StatusOr<ResponseEstimator> estimator =
      ResponseEstimator::Create(input, spec.dt, spec.experiment.response);
  if (!estimator.ok()) return estimator.status();
  Samples dq(n);  // each joint's loop below sets every element
  for (int j = 0; j < spec.arm.joints(); ++j) {
    absl::Span<const double> a = perturbed->joint(j), b = nominal->joint(j);
    for (int64_t s = 0; s < n; ++s) dq[s] = a[s] - b[s];
    absl::StatusOr<std::vector<ResponseBand>> bands = estimator->Estimate(dq);
    if (!bands.ok()) return bands.status();
    JointResponse response;
    response.bands = *std::move(bands);
    if (spec.experiment.fit) {
      std::vector<double> w, magnitude;
      for (const ResponseBand& band : response.bands) {
        if (std::abs(band.g) > 0) {
          w.push_back(band.w);
          magnitude.push_back(std::abs(band.g));
        }
      }
      absl::StatusOr<FractionalFit> fit = FitFractional(w, magnitude);
      if (fit.ok()) {
        response.fit = *fit;
      } else {
        response.fit_error = std::string(fit.status().message());
      }
    }
    result->joints[j].response = std::move(response);
  }
  return absl::OkStatus();
}

// The analyses of a metrics run that reached the end of its window.
absl::Status AnalyzeMetrics(const PointSpec& spec, point_internal::MetricsRun& run,
                            PointResult* result) {
  const int k = spec.arm.joints();
  const int64_t n = SamplesForCycles(spec.cycles, spec.w0, spec.dt);
  TransientOutcome& transient = run.transient;
  result->transient_cycles = transient.cycles;
  result->settled = transient.settled;
  result->regime = transient.regime;
  result->settle_step = transient.last_step;
  result->settle_steps = std::move(transient.steps);
  const int64_t start = run.window_start;
  const SimulationResult& sim = run.window;
  result->dim_l_blocks = BlockLyapunovDimensions(run.blocks);
  const WindowStats& stats = sim.stats;
  result->tracking_error_max = stats.tracking_error_max;
  result->mu_min = stats.mu_min;
  result->mu_mean = stats.mu_mean;
  result->mu_max = stats.mu_max;
  result->lambda1 = stats.lambda_min_mean;
  result->lambda2 = stats.lambda_max_mean;
  if (absl::StatusOr<double> dim_l = LyapunovDimension(result->lambda1, result->lambda2);
      dim_l.ok()) {
    result->dim_l = *dim_l;
  } else {
    result->dim_l_reason = std::string(dim_l.status().message());
  }
  const std::vector<double> drift =
      PoincareDrift(sim, start, spec.dt, spec.w0, &result->drift_norm, &result->drift_cycles);

  const AnalysisOptions& analyses = spec.analyses;
  if (analyses.lyapunov) {
    absl::StatusOr<LyapunovSpectrum> spectrum =
        WindowSpectrum(spec.arm, spec.resolver, {spec.r, spec.rho, spec.w0}, spec.dt, sim, start,
                       analyses.lyapunov_options);
    if (!spectrum.ok()) {
      return absl::Status(spectrum.status().code(),
                          absl::StrCat("LYAPUNOV: ", spectrum.status().message()));
    }
    LyapunovResult lyapunov;
    lyapunov.spectrum = *std::move(spectrum);
    lyapunov.step_seconds = spec.dt;
    lyapunov.steps_per_cycle = 2.0 * std::numbers::pi / (spec.w0 * spec.dt);
    result->lyapunov = std::move(lyapunov);
  }
  BoxCounter counter;
  Samples qd(n);  // each joint's loop below sets every element
  const int64_t stride = (n + analyses.phase_plane_points - 1) / analyses.phase_plane_points;
  for (int j = 0; j < k; ++j) {
    JointMetrics& joint = result->joints[j];
    absl::Span<const double> q = sim.joint(j);
    double sum = 0;
    for (int64_t s = 0; s < n; ++s) {
      qd[s] = (q[s + 1] - q[s]) / spec.dt;
      sum += qd[s];
    }
    joint.drift = drift[j];
    joint.dc = std::abs(sum / static_cast<double>(n));
    const absl::Span<const double> angles = q.subspan(0, n);
    if (analyses.dimensions) {
      absl::StatusOr<BoxDimension> dim =
          counter.Count(angles, qd, BoxGeometry::kPolyline, analyses.box);
      if (!dim.ok()) return dim.status();
      joint.dim_c = *std::move(dim);
    }
    if (analyses.spectrum) {
      absl::StatusOr<Spectrum> spectrum =
          VelocitySpectrum(qd, spec.dt, spec.w0, analyses.spectrum_options);
      if (!spectrum.ok()) return spectrum.status();
      joint.spectrum = *std::move(spectrum);
    }
    if (analyses.phase_plane) {
      PhasePlane plane;
      for (int64_t s = 0; s < n; s += stride) {
        plane.q.push_back(q[s]);
        plane.qd.push_back(qd[s]);
      }
      joint.phase_plane = std::move(plane);
    }
  }
  return absl::OkStatus();
}

}  // namespace

namespace point_internal {

absl::StatusOr<std::vector<double>> InitialPosture(const PointSpec& spec) {
  if (absl::Status s = ValidatePointSpec(spec); !s.ok()) return s;
  if (!spec.q0.empty()) return spec.q0;
  return ArcPosture(spec.arm, CircleReference{spec.r, spec.rho, spec.w0}.At(0));
}

TrajectoryRequest MetricsRequest(const PointSpec& spec, const std::vector<double>& q0) {
  return BaseRequest(spec, q0);
}

void MetricsRun::StartWindow(const PointSpec& spec, int64_t sample) {
  window_start = sample;
  window_samples = SamplesForCycles(spec.cycles, spec.w0, spec.dt);
  blocks.assign(spec.analyses.dim_l_blocks, WindowSums{});
}

void MetricsRun::AllocateWindow(int joints) {
  window = SimulationResult{};
  window.joints = joints;
  window.stride = window_samples + 1;
  // Unset until the run writes it.
  window.q.resize(static_cast<size_t>(joints) * window.stride);
}

int64_t MetricsRun::BlockEnd(int block) const {
  const int64_t count = static_cast<int64_t>(blocks.size());
  return window_start + (block + 1) * window_samples / count;
}

void MetricsRun::Stop(RunStatus run_status, double time, absl::string_view in) {
  status = run_status;
  stop_time = time;
  stage = std::string(in);
  window.q.clear();
}

void MetricsRun::EndWindow() {
  WindowSums total;
  for (const WindowSums& block : blocks) total.Merge(block);
  window.stats = total.Stats();
}

// The metrics run with the one-point kernel: the transient (docs/MODEL.md
// section 3b), then the analysis window, its statistics summed block by block for
// dim_L's spread. RecordWindow is this window, with the same segments.
absl::StatusOr<MetricsRun> SimulateMetrics(const PointSpec& spec, const std::vector<double>& q0) {
  absl::StatusOr<Trajectory> run = Trajectory::Start(BaseRequest(spec, q0));
  if (!run.ok()) return run.status();
  MetricsRun metrics;
  metrics.transient = RunTransient(*run, spec.w0, spec.dt, spec.transient, /*keep_steps=*/true);
  if (run->status() != RunStatus::kOk) {
    metrics.Stop(run->status(), run->time(), "transient");
    return metrics;
  }
  metrics.StartWindow(spec, run->sample());
  SimulationResult sim = RecordWindow(*run, metrics.window_samples, /*record_q=*/true,
                                      absl::MakeSpan(metrics.blocks));
  if (sim.status != RunStatus::kOk) {
    metrics.Stop(sim.status, sim.stop_time, "simulation");
    return metrics;
  }
  metrics.window = std::move(sim);
  return metrics;
}

PointResult FinishPoint(const PointSpec& spec, std::vector<double> q0, MetricsRun& run) {
  if (run.status != RunStatus::kOk) {
    SimulationResult stopped;
    stopped.status = run.status;
    stopped.stop_time = run.stop_time;
    PointResult result = Stopped(stopped, run.stage);
    result.q0 = std::move(q0);
    return result;
  }
  PointResult result;
  result.status = PointStatus::kOk;
  result.q0 = q0;
  result.joints.resize(spec.arm.joints());
  if (absl::Status s = AnalyzeMetrics(spec, run, &result); !s.ok()) {
    return Failed(PointStatus::kFailed, std::string(s.message()));
  }
  if (spec.experiment.excitation.kind != ExcitationKind::kNone) {
    if (absl::Status s = RunExperiment(spec, q0, &result); !s.ok()) {
      return Failed(PointStatus::kFailed, std::string(s.message()));
    }
  }
  result.q0 = std::move(q0);
  return result;
}

PointResult FailedPoint(absl::string_view error) {
  return Failed(PointStatus::kFailed, std::string(error));
}

}  // namespace point_internal

PointResult RunPoint(const PointSpec& spec) {
  absl::StatusOr<std::vector<double>> q0 = point_internal::InitialPosture(spec);
  if (!q0.ok()) return point_internal::FailedPoint(q0.status().message());
  absl::StatusOr<point_internal::MetricsRun> run = point_internal::SimulateMetrics(spec, *q0);
  if (!run.ok()) return point_internal::FailedPoint(run.status().message());
  return point_internal::FinishPoint(spec, *std::move(q0), *run);
}

}  // namespace clpsweep::engine
