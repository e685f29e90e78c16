#include "server/result_check.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numbers>

#include "absl/strings/str_cat.h"

namespace clpsweep::server {
namespace {

absl::Status Mismatch(absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("the result does not fit its point: ", what));
}

bool SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](double x, double y) {
           return std::bit_cast<uint64_t>(x) == std::bit_cast<uint64_t>(y);
         });
}

// The most spectrum entries a window of n samples gives: the DFT bins up to
// f_max (engine/spectrum.cc reads two past the last one kept), grouped by
// the decimation.
int64_t MaxSpectrumEntries(const engine::PointSpec& spec, int64_t n) {
  const engine::SpectrumOptions& o = spec.analyses.spectrum_options;
  const double last_kept =
      o.f_max * spec.w0 * (static_cast<double>(n) * spec.dt) / (2 * std::numbers::pi);
  const int64_t bins = last_kept < static_cast<double>(n) ? static_cast<int64_t>(last_kept) + 2 : n;
  return (bins + o.decimation - 1) / o.decimation;
}

absl::Status CheckJoint(const engine::PointSpec& spec, int64_t n, const engine::JointMetrics& j,
                        absl::string_view where) {
  const engine::AnalysisOptions& a = spec.analyses;
  if (j.dim_c.has_value() != a.dimensions) {
    return Mismatch(absl::StrCat(where, a.dimensions ? "no dim_C, which" : "a dim_C, which not",
                                 " the point asks for"));
  }
  if (j.dim_c) {
    const std::vector<engine::BoxCount>& counts = j.dim_c->counts;
    if (static_cast<int>(counts.size()) != a.box.j_max - a.box.j_min + 1) {
      return Mismatch(absl::StrCat(where, counts.size(), " box-count levels, not ",
                                   a.box.j_max - a.box.j_min + 1));
    }
    for (size_t i = 0; i < counts.size(); ++i) {
      if (counts[i].j != a.box.j_min + static_cast<int>(i)) {
        return Mismatch(absl::StrCat(where, "box-count level ", i, " is j = ", counts[i].j));
      }
    }
  }
  if (j.spectrum.has_value() != a.spectrum) {
    return Mismatch(absl::StrCat(where, a.spectrum ? "no spectrum, which" : "a spectrum, which not",
                                 " the point asks for"));
  }
  if (j.spectrum) {
    const int64_t entries = static_cast<int64_t>(j.spectrum->ratio.size());
    if (j.spectrum->magnitude.size() != j.spectrum->ratio.size() || entries < 1 ||
        entries > MaxSpectrumEntries(spec, n)) {
      return Mismatch(absl::StrCat(where, "a spectrum of ", entries, " ratios and ",
                                   j.spectrum->magnitude.size(), " magnitudes (1 to ",
                                   MaxSpectrumEntries(spec, n), " each)"));
    }
  }
  if (j.phase_plane.has_value() != a.phase_plane) {
    return Mismatch(
        absl::StrCat(where, a.phase_plane ? "no phase plane, which" : "a phase plane, which not",
                     " the point asks for"));
  }
  if (j.phase_plane) {
    // engine/point.cc keeps every stride-th sample of the window.
    const int64_t stride = (n + a.phase_plane_points - 1) / a.phase_plane_points;
    const int64_t length = (n + stride - 1) / stride;
    if (static_cast<int64_t>(j.phase_plane->q.size()) != length ||
        j.phase_plane->qd.size() != j.phase_plane->q.size()) {
      return Mismatch(absl::StrCat(where, "a phase plane of ", j.phase_plane->q.size(), " and ",
                                   j.phase_plane->qd.size(), " samples, not ", length));
    }
  }
  const bool experiment = spec.experiment.excitation.kind != engine::ExcitationKind::kNone;
  if (j.response.has_value() != experiment) {
    return Mismatch(absl::StrCat(
        where, experiment ? "no frequency response, which" : "a frequency response, which not",
        " the point asks for"));
  }
  if (j.response) {
    const engine::JointResponse& r = *j.response;
    if (r.bands.empty() || static_cast<int>(r.bands.size()) > spec.experiment.response.bands) {
      return Mismatch(absl::StrCat(where, r.bands.size(), " response bands (1 to ",
                                   spec.experiment.response.bands, ")"));
    }
    if (!spec.experiment.fit && (r.fit || !r.fit_error.empty())) {
      return Mismatch(absl::StrCat(where, "a fit, which the point does not ask for"));
    }
    if (spec.experiment.fit && r.fit.has_value() == !r.fit_error.empty()) {
      return Mismatch(absl::StrCat(where, "a fit must come with no error, or an error without it"));
    }
  }
  return absl::OkStatus();
}

// LYAPUNOV: present exactly when asked for, k exponents and k spreads, the
// convergence rows of k, no more than the points asked for, at increasing
// steps up to the window's, and the scales of the point's dt and w0. A
// value's bits are the worker's; a non-finite one is refused, since the
// engine fails the point instead of giving one.
absl::Status CheckLyapunov(const engine::PointSpec& spec, int64_t n,
                           const engine::PointResult& result) {
  const bool asked = spec.analyses.lyapunov;
  if (result.lyapunov.has_value() != asked) {
    return Mismatch(asked ? "no Lyapunov spectrum, which the point asks for"
                          : "a Lyapunov spectrum, which the point does not ask for");
  }
  if (!asked) return absl::OkStatus();
  const engine::LyapunovResult& l = *result.lyapunov;
  const size_t k = static_cast<size_t>(spec.arm.joints());
  const engine::LyapunovSpectrum& s = l.spectrum;
  if (s.exponents.size() != k || s.block_std.size() != k) {
    return Mismatch(absl::StrCat("a Lyapunov spectrum of ", s.exponents.size(), " exponents and ",
                                 s.block_std.size(), " spreads for an arm of ", k));
  }
  const size_t rows = s.convergence_steps.size();
  if (rows < 1 || rows > static_cast<size_t>(spec.analyses.lyapunov_options.convergence_points) ||
      s.convergence.size() != rows * k) {
    return Mismatch(absl::StrCat("a Lyapunov convergence of ", rows, " steps and ",
                                 s.convergence.size(), " values (1 to ",
                                 spec.analyses.lyapunov_options.convergence_points,
                                 " rows of ", k, ")"));
  }
  for (size_t i = 0; i < rows; ++i) {
    const int64_t step = s.convergence_steps[i];
    if (step < 1 || step > n || (i > 0 && step <= s.convergence_steps[i - 1])) {
      return Mismatch(absl::StrCat("Lyapunov convergence step ", i, " is ", step,
                                   "; the steps increase within 1..", n));
    }
  }
  const auto finite = [](const std::vector<double>& v) {
    return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
  };
  if (!finite(s.exponents) || !finite(s.block_std) || !finite(s.convergence) ||
      !std::isfinite(s.kaplan_yorke) || s.kaplan_yorke < 0 ||
      s.kaplan_yorke > static_cast<double>(k)) {
    return Mismatch("a Lyapunov value that is not finite, or a Kaplan-Yorke dimension out of 0..k");
  }
  const double steps_per_cycle = 2.0 * std::numbers::pi / (spec.w0 * spec.dt);
  if (std::bit_cast<uint64_t>(l.step_seconds) != std::bit_cast<uint64_t>(spec.dt) ||
      std::bit_cast<uint64_t>(l.steps_per_cycle) != std::bit_cast<uint64_t>(steps_per_cycle)) {
    return Mismatch("Lyapunov scales that are not the point's dt and steps a cycle");
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckResultFitsPoint(const engine::PointSpec& spec,
                                  const engine::PointResult& result) {
  const size_t k = static_cast<size_t>(spec.arm.joints());
  const bool ok = result.status == engine::PointStatus::kOk;
  if (ok != result.error.empty()) {
    return Mismatch(ok ? "an OK result with an error"
                       : "a result that is not OK, without an error");
  }
  if (!ok) {
    if (!result.joints.empty()) {
      return Mismatch(absl::StrCat(result.joints.size(), " joints in a result that is not OK"));
    }
    // A run that stopped (SINGULAR, DIVERGED) started from its posture; a
    // FAILED point may have failed before it had one.
    const bool stopped = result.status != engine::PointStatus::kFailed;
    if ((stopped && result.q0.size() != k) ||
        (!stopped && !result.q0.empty() && result.q0.size() != k)) {
      return Mismatch(absl::StrCat("q0 of ", result.q0.size(), " angles for an arm of ", k));
    }
    return absl::OkStatus();
  }
  if (result.joints.size() != k) {
    return Mismatch(absl::StrCat(result.joints.size(), " joints for an arm of ", k));
  }
  if (result.q0.size() != k || (!spec.q0.empty() && !SameBits(result.q0, spec.q0))) {
    return Mismatch(
        absl::StrCat("q0 of ", result.q0.size(), " angles is not the point's initial posture"));
  }
  if (result.dim_l.has_value() == !result.dim_l_reason.empty()) {
    return Mismatch("dim_L must come with no reason, or a reason without it");
  }
  const int64_t n = engine::SamplesForCycles(spec.cycles, spec.w0, spec.dt);
  if (absl::Status s = CheckLyapunov(spec, n, result); !s.ok()) return s;
  for (size_t i = 0; i < result.joints.size(); ++i) {
    if (absl::Status s = CheckJoint(spec, n, result.joints[i], absl::StrCat("joint ", i + 1, ": "));
        !s.ok()) {
      return s;
    }
  }
  return absl::OkStatus();
}

}  // namespace clpsweep::server
