// `clpsweep simulate` and `clpsweep analyze boxdim`.
#include <cmath>
#include <iomanip>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/commands.h"
#include "client/csv.h"
#include "client/result_json.h"
#include "common/file.h"
#include "common/number.h"
#include "engine/boxdim.h"
#include "engine/point.h"

namespace clpsweep::client {
namespace {

struct SimulateFlags {
  int robot = 3;
  std::vector<double> links;
  double r = 0, rho = 0, w0 = 3.0, dt = 0.001;
  std::string resolver = "clp";
  double dls_lambda = 0.01, gp_gain = 0.1;
  int cycles = 500;
  std::string transient = "settle";  // settle, fixed, or a count of fixed cycles
  int transient_cycles = 10;
  double settle_tol = 1e-7;
  int settle_cycles = 3, max_transient = 3000, stall_cycles = 700;
  int dim_l_blocks = 10;
  std::vector<double> q0;
  int j_min = 2, j_max = 10;
  double f_max = 10.0;
  int decimate = 1;
  bool no_dimensions = false, no_spectrum = false;
  std::string excitation = "none", channel = "x";
  double amplitude = 0.01, sigma = 0.001;
  uint64_t seed = 1;
  int bands = 200;
  double w_max = 100.0, w_min = 0.0;
  std::string estimator = "h1";
  int response_cycles = 0;
  bool lyapunov = false;
  int lyapunov_every = 1, lyapunov_blocks = 10, lyapunov_points = 100;
  bool json = false, full = false;
  std::string phase_plane_csv, spectrum_csv, response_csv, transient_csv, lyapunov_csv;
};

// --transient: "settle", "fixed" (--transient-cycles of them), or a count,
// which means that many fixed cycles.
absl::StatusOr<engine::TransientOptions> ToTransient(const SimulateFlags& f) {
  engine::TransientOptions t;
  int count = 0;
  if (absl::SimpleAtoi(f.transient, &count)) {
    t.mode = engine::TransientMode::kFixed;
    t.fixed_cycles = count;
  } else {
    absl::StatusOr<engine::TransientMode> mode = engine::ParseTransientMode(f.transient);
    if (!mode.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--transient: ", mode.status().message(), ", or a count of cycles"));
    }
    t.mode = *mode;
    t.fixed_cycles = f.transient_cycles;
  }
  t.tolerance = f.settle_tol;
  t.settle_cycles = f.settle_cycles;
  t.max_cycles = f.max_transient;
  t.rule.stall_cycles = f.stall_cycles;
  return t;
}

absl::StatusOr<engine::PointSpec> ToSpec(const SimulateFlags& f) {
  engine::PointSpec spec;
  if (f.links.empty()) {
    if (f.robot < 2 || f.robot > engine::kMaxJoints) {
      return absl::InvalidArgumentError(
          absl::StrCat("--robot must be 2 to ", engine::kMaxJoints, " joints, got ", f.robot));
    }
    spec.arm = engine::EqualArm(f.robot);
  } else {
    if (static_cast<int>(f.links.size()) != f.robot) {
      return absl::InvalidArgumentError(
          absl::StrCat("--links gives ", f.links.size(), " lengths for --robot ", f.robot));
    }
    spec.arm.links = f.links;
  }
  absl::StatusOr<engine::ResolverKind> resolver = engine::ParseResolver(f.resolver);
  if (!resolver.ok()) return resolver.status();
  spec.resolver = {*resolver, f.dls_lambda, f.gp_gain};
  spec.r = f.r;
  spec.rho = f.rho;
  spec.w0 = f.w0;
  spec.dt = f.dt;
  spec.cycles = f.cycles;
  absl::StatusOr<engine::TransientOptions> transient = ToTransient(f);
  if (!transient.ok()) return transient.status();
  spec.transient = *transient;
  spec.analyses.dim_l_blocks = f.dim_l_blocks;
  spec.q0 = f.q0;
  spec.analyses.dimensions = !f.no_dimensions;
  spec.analyses.spectrum = !f.no_spectrum || !f.spectrum_csv.empty();
  spec.analyses.phase_plane = f.full || !f.phase_plane_csv.empty();
  spec.analyses.box = {f.j_min, f.j_max};
  spec.analyses.spectrum_options = {f.f_max, f.decimate};
  absl::StatusOr<engine::ExcitationKind> kind = engine::ParseExcitationKind(f.excitation);
  if (!kind.ok()) return kind.status();
  absl::StatusOr<engine::Channel> channel = engine::ParseChannel(f.channel);
  if (!channel.ok()) return channel.status();
  engine::ExcitationOptions& excitation = spec.experiment.excitation;
  excitation.kind = *kind;
  excitation.channel = *channel;
  excitation.amplitude = f.amplitude;
  excitation.sigma = f.sigma;
  excitation.seed = f.seed;
  absl::StatusOr<engine::ResponseEstimatorKind> estimator =
      engine::ParseResponseEstimator(f.estimator);
  if (!estimator.ok()) return estimator.status();
  spec.experiment.response = {f.bands, f.w_max, *estimator, f.w_min};
  spec.experiment.record_cycles = f.response_cycles;
  spec.analyses.lyapunov = f.lyapunov || !f.lyapunov_csv.empty();
  spec.analyses.lyapunov_options = {f.lyapunov_every, f.lyapunov_blocks, f.lyapunov_points};
  if (!f.response_csv.empty() && *kind == engine::ExcitationKind::kNone) {
    return absl::InvalidArgumentError("--response-csv needs --excitation doublet or noise");
  }
  if (absl::Status s = engine::ValidatePointSpec(spec); !s.ok()) return s;
  return spec;
}

std::string Number(double v) { return RoundTrip(v); }

std::string PhasePlaneCsv(const engine::PointResult& result) {
  std::string csv = "joint,q,qd\n";
  for (size_t j = 0; j < result.joints.size(); ++j) {
    const engine::PhasePlane& plane = *result.joints[j].phase_plane;
    for (size_t s = 0; s < plane.q.size(); ++s) {
      absl::StrAppend(&csv, j + 1, ",", Number(plane.q[s]), ",", Number(plane.qd[s]), "\n");
    }
  }
  return csv;
}

std::string SpectrumCsv(const engine::PointResult& result) {
  std::string csv = "w_over_w0";
  for (size_t j = 0; j < result.joints.size(); ++j) absl::StrAppend(&csv, ",x_", j + 1);
  csv += "\n";
  const engine::Spectrum& first = *result.joints[0].spectrum;
  for (size_t m = 0; m < first.ratio.size(); ++m) {
    csv += Number(first.ratio[m]);
    for (const engine::JointMetrics& joint : result.joints) {
      absl::StrAppend(&csv, ",", Number(joint.spectrum->magnitude[m]));
    }
    csv += "\n";
  }
  return csv;
}

std::string TransientCsv(const engine::PointResult& result) {
  std::string csv = "cycle,step\n";
  for (size_t m = 0; m < result.settle_steps.size(); ++m) {
    absl::StrAppend(&csv, m + 1, ",", Number(result.settle_steps[m]), "\n");
  }
  return csv;
}

// The running estimates of the spectrum, per second, one row per kept step.
std::string LyapunovCsv(const engine::PointResult& result) {
  const engine::LyapunovResult& l = *result.lyapunov;
  const size_t k = l.spectrum.exponents.size();
  std::string csv = "step,t";
  for (size_t j = 1; j <= k; ++j) absl::StrAppend(&csv, ",lambda_", j);
  csv += "\n";
  for (size_t t = 0; t < l.spectrum.convergence_steps.size(); ++t) {
    const int64_t step = l.spectrum.convergence_steps[t];
    absl::StrAppend(&csv, step, ",", Number(static_cast<double>(step) * l.step_seconds));
    for (size_t j = 0; j < k; ++j) {
      absl::StrAppend(&csv, ",", Number(l.PerSecond(l.spectrum.convergence[t * k + j])));
    }
    csv += "\n";
  }
  return csv;
}

std::string ResponseCsv(const engine::PointResult& result) {
  std::string csv = "joint,w,magnitude,phase,fit_magnitude\n";
  for (size_t j = 0; j < result.joints.size(); ++j) {
    const engine::JointResponse& response = *result.joints[j].response;
    for (const engine::ResponseBand& band : response.bands) {
      absl::StrAppend(&csv, j + 1, ",", Number(band.w), ",", Number(std::abs(band.g)), ",",
                      Number(std::arg(band.g)), ",",
                      response.fit
                          ? Number(engine::FractionalMagnitude(response.fit->model, band.w))
                          : std::string(""),
                      "\n");
    }
  }
  return csv;
}

void PrintHuman(const engine::PointSpec& spec, const engine::PointResult& result,
                std::ostream& out) {
  out << absl::StrFormat("%dR %s  r = %g m  rho = %g m  w0 = %g rad/s  %d cycles: %s\n",
                         spec.arm.joints(), engine::ResolverName(spec.resolver.kind), spec.r,
                         spec.rho, spec.w0, spec.cycles, engine::PointStatusName(result.status));
  if (result.status != engine::PointStatus::kOk) {
    out << "  " << result.error << "\n";
    return;
  }
  out << absl::StrFormat("  transient           %s, %d cycles: %s",
                         TransientModeName(spec.transient.mode), result.transient_cycles,
                         engine::RegimeName(result.regime));
  if (result.settle_step) out << absl::StrFormat(" (last step %.3e rad)", *result.settle_step);
  out << "\n";
  out << absl::StrFormat("  tracking error max  %.3e m\n", result.tracking_error_max);
  out << absl::StrFormat("  manipulability      min %.4f  mean %.4f  max %.4f m^2\n", result.mu_min,
                         result.mu_mean, result.mu_max);
  out << absl::StrFormat("  drift per cycle     %.4e rad (norm)\n", result.drift_norm);
  if (result.dim_l) {
    out << absl::StrFormat("  dim_L               %.4f  (lambda1 %.4f, lambda2 %.4f m^2)\n",
                           *result.dim_l, result.lambda1, result.lambda2);
  } else {
    out << "  dim_L               undefined: " << result.dim_l_reason << "\n";
  }
  if (result.dim_l_blocks) {
    out << absl::StrFormat("  dim_L over %d blocks min %.4f  max %.4f  std %.4f\n",
                           result.dim_l_blocks->values.size(), result.dim_l_blocks->min,
                           result.dim_l_blocks->max, result.dim_l_blocks->std);
  }
  if (result.lyapunov) {
    const engine::LyapunovResult& l = *result.lyapunov;
    out << absl::StrFormat("  Lyapunov (m = %d)   Kaplan-Yorke %.4f\n",
                           spec.analyses.lyapunov_options.reorthonormalize_every,
                           l.spectrum.kaplan_yorke);
    out << "  exponent   per second  +- blocks    per cycle     per step\n";
    for (size_t j = 0; j < l.spectrum.exponents.size(); ++j) {
      const double e = l.spectrum.exponents[j];
      out << absl::StrFormat("  %8d  %11.4e  %9.2e  %11.4e  %11.4e\n", j + 1, l.PerSecond(e),
                             l.PerSecond(l.spectrum.block_std[j]), l.PerCycle(e), e);
    }
  }
  out << "  joint     dim_C  std.err      R^2      drift (rad)  DC (rad/s)\n";
  for (size_t j = 0; j < result.joints.size(); ++j) {
    const engine::JointMetrics& joint = result.joints[j];
    const bool se = joint.dim_c && joint.dim_c->stderr_dim;
    out << absl::StrFormat("  %5d  %8s %8s %8s   %.4e   %.4e\n", j + 1,
                           joint.dim_c ? absl::StrFormat("%.4f", joint.dim_c->dim) : "-",
                           se ? absl::StrFormat("%.4f", *joint.dim_c->stderr_dim) : "-",
                           joint.dim_c ? absl::StrFormat("%.5f", joint.dim_c->r2) : "-",
                           joint.drift, joint.dc);
  }
  bool header = false;
  for (size_t j = 0; j < result.joints.size(); ++j) {
    const auto& response = result.joints[j].response;
    if (!response) continue;
    if (!header) {
      out << "  fit (21)      k          a          b      alpha   rms (dB)\n";
      header = true;
    }
    if (response->fit) {
      const engine::FractionalModel& m = response->fit->model;
      out << absl::StrFormat("  q%-3d  %9.4g  %9.4g  %9.4g  %9.4f  %8.3f\n", j + 1, m.k, m.a, m.b,
                             m.alpha, response->fit->rms_db);
    } else {
      out << absl::StrFormat("  q%-3d  no fit: %s\n", j + 1, response->fit_error);
    }
  }
}

absl::Status RunSimulate(const SimulateFlags& flags, std::ostream& out) {
  absl::StatusOr<engine::PointSpec> spec = ToSpec(flags);
  if (!spec.ok()) return spec.status();
  const engine::PointResult result = engine::RunPoint(*spec);
  const bool ok = result.status == engine::PointStatus::kOk;
  // Files first, each whole or not at all, so a failed write leaves the
  // output unprinted and the exit code says so.
  if (ok && !flags.phase_plane_csv.empty()) {
    if (absl::Status s = WriteFileAtomically(flags.phase_plane_csv, PhasePlaneCsv(result));
        !s.ok()) {
      return s;
    }
  }
  if (ok && !flags.spectrum_csv.empty()) {
    if (absl::Status s = WriteFileAtomically(flags.spectrum_csv, SpectrumCsv(result)); !s.ok()) {
      return s;
    }
  }
  if (ok && !flags.transient_csv.empty()) {
    if (absl::Status s = WriteFileAtomically(flags.transient_csv, TransientCsv(result)); !s.ok()) {
      return s;
    }
  }
  if (ok && !flags.response_csv.empty()) {
    if (absl::Status s = WriteFileAtomically(flags.response_csv, ResponseCsv(result)); !s.ok()) {
      return s;
    }
  }
  if (ok && !flags.lyapunov_csv.empty()) {
    if (absl::Status s = WriteFileAtomically(flags.lyapunov_csv, LyapunovCsv(result)); !s.ok()) {
      return s;
    }
  }
  if (flags.json) {
    out << PointResultToJson(*spec, result, flags.full).dump() << "\n";
  } else {
    PrintHuman(*spec, result, out);
  }
  // A singular or divergent point is a result, not an error; a FAILED one
  // (which validation makes rare) is reported as an error after printing.
  if (result.status == engine::PointStatus::kFailed) {
    return absl::InternalError(absl::StrCat("the point failed: ", result.error));
  }
  return absl::OkStatus();
}

struct BoxdimFlags {
  std::string input;
  bool points = false;
  int j_min = 2, j_max = 10;
  bool json = false;
};

absl::Status RunBoxdim(const BoxdimFlags& flags, std::ostream& out) {
  const engine::BoxCountOptions options{flags.j_min, flags.j_max};
  if (absl::Status s = engine::ValidateBoxCountOptions(options); !s.ok()) return s;
  absl::StatusOr<XyData> data = ReadXyCsv(flags.input);
  if (!data.ok()) return data.status();
  absl::StatusOr<engine::BoxDimension> dim = engine::BoxCountingDimension(
      data->x, data->y,
      flags.points ? engine::BoxGeometry::kPoints : engine::BoxGeometry::kPolyline, options);
  if (!dim.ok()) {
    return absl::Status(dim.status().code(),
                        absl::StrCat(flags.input, ": ", dim.status().message()));
  }
  if (flags.json) {
    nlohmann::json j = BoxDimensionToJson(*dim);
    j["samples"] = data->x.size();
    j["geometry"] = flags.points ? "points" : "polyline";
    out << j.dump() << "\n";
    return absl::OkStatus();
  }
  out << absl::StrFormat("dim_C = %.6f  (R^2 = %.6f, %d samples as a %s)\n", dim->dim, dim->r2,
                         data->x.size(), flags.points ? "point set" : "polyline");
  out << "   j        eps          N\n";
  for (const engine::BoxCount& c : dim->counts) {
    out << absl::StrFormat("  %2d  %9.6f  %9d\n", c.j, c.eps, c.count);
  }
  return absl::OkStatus();
}

}  // namespace

void AddEngineCommands(CLI::App& app, Action* action, std::ostream& out) {
  auto simulate = std::make_shared<SimulateFlags>();
  CLI::App* sim = app.add_subcommand(
      "simulate", "Simulate one point (robot, r, rho, w0, resolver) and print its metrics");
  SimulateFlags& f = *simulate;
  sim->add_option("--robot", f.robot, "Number of joints k (2..64), equal links of 3 m in total")
      ->required();
  sim->add_option("--links", f.links, "Link lengths in m, comma separated (overrides equal links)")
      ->delimiter(',');
  sim->add_option("--r", f.r, "Radial distance of the circle's centre, m")->required();
  sim->add_option("--rho", f.rho, "Radius of the circle, m")->required();
  sim->add_option("--w0", f.w0, "Angular frequency of the circle, rad/s")->capture_default_str();
  sim->add_option("--dt", f.dt, "Time step, s")->capture_default_str();
  sim->add_option("--resolver", f.resolver, "Redundancy resolver: clp, olp, dls or gp")
      ->capture_default_str();
  sim->add_option("--dls-lambda", f.dls_lambda, "DLS damping lambda, m")->capture_default_str();
  sim->add_option("--gp-gain", f.gp_gain, "GP gain k0")->capture_default_str();
  sim->add_option("--cycles", f.cycles, "Cycles in the analysis window (Nc)")
      ->capture_default_str();
  sim->add_option("--transient", f.transient,
                  "How the transient before the window ends: settle (until the motion settles, "
                  "stalls or reaches --max-transient), fixed (--transient-cycles), or a count of "
                  "fixed cycles")
      ->capture_default_str();
  sim->add_option("--transient-cycles", f.transient_cycles, "Cycles of the fixed transient (Nt)")
      ->capture_default_str();
  sim->add_option("--settle-tol", f.settle_tol,
                  "Settled: the per-cycle step of the Poincare returns at or below this, rad")
      ->capture_default_str();
  sim->add_option("--settle-cycles", f.settle_cycles, "... for this many consecutive cycles")
      ->capture_default_str();
  sim->add_option("--max-transient", f.max_transient, "Most cycles of the settle transient")
      ->capture_default_str();
  sim->add_option("--stall-cycles", f.stall_cycles,
                  "Not converging (CHAOTIC): the step has set no new low for this many cycles")
      ->capture_default_str();
  sim->add_option("--dim-l-blocks", f.dim_l_blocks,
                  "Equal blocks of the window whose dim_L gives its spread")
      ->capture_default_str();
  sim->add_option("--q0", f.q0, "Initial joint angles in rad, comma separated (default: arc)")
      ->delimiter(',');
  sim->add_option("--jmin", f.j_min, "Coarsest box size 2^-jmin")->capture_default_str();
  sim->add_option("--jmax", f.j_max, "Finest box size 2^-jmax")->capture_default_str();
  sim->add_option("--fmax", f.f_max, "Highest w/w0 kept in the spectrum")->capture_default_str();
  sim->add_option("--decimate", f.decimate, "Keep the maximum of each group of this many bins")
      ->capture_default_str();
  sim->add_flag("--no-dimensions", f.no_dimensions, "Skip the box-counting dimensions");
  sim->add_flag("--no-spectrum", f.no_spectrum, "Skip the spectra");
  sim->add_option("--excitation", f.excitation,
                  "Frequency-response experiment: none, doublet or noise")
      ->capture_default_str();
  sim->add_option("--channel", f.channel, "Channel of x_ref the excitation is added to: x or y")
      ->capture_default_str();
  sim->add_option("--amplitude", f.amplitude, "Doublet amplitude, m")->capture_default_str();
  sim->add_option("--sigma", f.sigma, "White-noise standard deviation, m")->capture_default_str();
  sim->add_option("--seed", f.seed, "White-noise seed")->capture_default_str();
  sim->add_option("--bands", f.bands, "Log-spaced frequency bands of the response")
      ->capture_default_str();
  sim->add_option("--wmax", f.w_max, "Highest frequency of the response, rad/s")
      ->capture_default_str();
  sim->add_option("--wmin", f.w_min,
                  "Lowest frequency of the response, rad/s (0: the lowest nonzero bin)")
      ->capture_default_str();
  sim->add_option("--estimator", f.estimator,
                  "Response estimator: h1 (cross-spectrum, with phase) or power_ratio "
                  "(sqrt of the power ratio, magnitude only)")
      ->capture_default_str();
  sim->add_option("--response-cycles", f.response_cycles,
                  "Record length of the response experiment, cycles (0: --cycles)")
      ->capture_default_str();
  sim->add_flag("--lyapunov", f.lyapunov,
                "The Lyapunov spectrum of the resolver's map over the window, and Kaplan-Yorke");
  sim->add_option("--lyapunov-every", f.lyapunov_every,
                  "Steps between the QR re-orthonormalisations of the tangent vectors (m)")
      ->capture_default_str();
  sim->add_option("--lyapunov-blocks", f.lyapunov_blocks,
                  "Equal blocks of the window whose exponents give their spread")
      ->capture_default_str();
  sim->add_option("--lyapunov-points", f.lyapunov_points,
                  "Points of the running estimate kept (the convergence curve)")
      ->capture_default_str();
  sim->add_option("--lyapunov-csv", f.lyapunov_csv,
                  "Write the running estimates (step,t,lambda_1..k per second) to this CSV file "
                  "(implies --lyapunov)");
  sim->add_flag("--json", f.json, "Print one JSON object");
  sim->add_flag("--full", f.full, "With --json: include spectra, phase planes and response bands");
  sim->add_option("--phase-plane-csv", f.phase_plane_csv,
                  "Write the decimated phase planes (joint,q,qd) to this CSV file");
  sim->add_option("--spectrum-csv", f.spectrum_csv,
                  "Write the joint-velocity spectra (w/w0 and |X_i|) to this CSV file");
  sim->add_option("--response-csv", f.response_csv,
                  "Write the measured and fitted frequency responses to this CSV file");
  sim->add_option("--transient-csv", f.transient_csv,
                  "Write the transient's per-cycle steps (cycle,step in rad) to this CSV file");
  sim->callback([action, simulate, &out] {
    *action = [simulate, &out] { return RunSimulate(*simulate, out); };
  });

  CLI::App* analyze = app.add_subcommand("analyze", "Analyse data from elsewhere");
  analyze->require_subcommand(1);
  auto boxdim = std::make_shared<BoxdimFlags>();
  CLI::App* box = analyze->add_subcommand(
      "boxdim", "Box-counting dimension of a two-column CSV (x,y), a header line allowed");
  box->add_option("--input", boxdim->input, "CSV file of x,y rows")->required();
  box->add_flag("--points", boxdim->points,
                "Treat the rows as a set of points (default: a polyline through them in order)");
  box->add_option("--jmin", boxdim->j_min, "Coarsest box size 2^-jmin")->capture_default_str();
  box->add_option("--jmax", boxdim->j_max, "Finest box size 2^-jmax")->capture_default_str();
  box->add_flag("--json", boxdim->json, "Print one JSON object");
  box->callback(
      [action, boxdim, &out] { *action = [boxdim, &out] { return RunBoxdim(*boxdim, out); }; });
}

}  // namespace clpsweep::client
