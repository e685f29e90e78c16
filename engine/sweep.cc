#include "engine/sweep.h"

#include <openssl/evp.h>

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "engine/version.h"

namespace clpsweep::engine {

absl::StatusOr<std::vector<double>> ExpandAxis(const AxisSpec& axis, absl::string_view name,
                                               int64_t max_values) {
  const bool range = axis.start || axis.stop || axis.step || axis.count;
  if (!axis.values.empty() && range) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": give either values or start/stop with step or count, not both"));
  }
  if (!range) {
    if (axis.values.empty()) return absl::InvalidArgumentError(absl::StrCat(name, ": no values"));
    if (static_cast<int64_t>(axis.values.size()) > max_values) {
      return absl::InvalidArgumentError(absl::StrCat(
          name, ": ", axis.values.size(), " values, more than the limit of ", max_values));
    }
    for (double v : axis.values) {
      if (!std::isfinite(v)) {
        return absl::InvalidArgumentError(absl::StrCat(name, ": non-finite value ", v));
      }
    }
    return axis.values;
  }
  if (!axis.start || !axis.stop) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": a range needs both start and stop"));
  }
  if (axis.step.has_value() == axis.count.has_value()) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": a range needs exactly one of step or count"));
  }
  const double start = *axis.start, stop = *axis.stop;
  if (!std::isfinite(start) || !std::isfinite(stop)) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": start and stop must be finite"));
  }
  if (stop < start) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": stop ", stop, " is below start ", start));
  }
  std::vector<double> values;
  if (axis.step) {
    const double step = *axis.step;
    if (!(std::isfinite(step) && step > 0)) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": step must be finite and > 0"));
    }
    // The relative slack lets a stop that the step reaches up to rounding
    // (0.5, 1.0, ..., 2.5 by 0.5) be included.
    const double span = (stop - start) / step;
    if (span + 1 > static_cast<double>(max_values)) {
      return absl::InvalidArgumentError(absl::StrCat(
          name, ": ", std::floor(span) + 1, " values, more than the limit of ", max_values));
    }
    const int64_t n = static_cast<int64_t>(std::floor(span + 1e-9)) + 1;
    for (int64_t i = 0; i < n; ++i) values.push_back(start + static_cast<double>(i) * step);
  } else {
    const int64_t n = *axis.count;
    if (n < 1) return absl::InvalidArgumentError(absl::StrCat(name, ": count must be >= 1"));
    if (n > max_values) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": count ", n, " is more than the limit of ", max_values));
    }
    if (n == 1) {
      if (start != stop) {
        return absl::InvalidArgumentError(absl::StrCat(name, ": count 1 needs start == stop"));
      }
      values.push_back(start);
    } else {
      for (int64_t i = 0; i < n; ++i) {
        values.push_back(i == n - 1 ? stop
                                    : start + (stop - start) * static_cast<double>(i) /
                                                  static_cast<double>(n - 1));
      }
    }
  }
  return values;
}

namespace {

void AppendHex(std::string* out, double v) { absl::StrAppendFormat(out, "%a,", v); }

std::string Sha256Hex(absl::string_view data) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(data.data(), data.size(), digest, &length, EVP_sha256(), nullptr);
  std::string hex;
  for (unsigned int i = 0; i < length; ++i) absl::StrAppendFormat(&hex, "%02x", digest[i]);
  return hex;
}

std::string ArmLabel(const Arm& arm) { return absl::StrCat(arm.joints(), "R"); }

}  // namespace

std::string PointKey(const PointSpec& spec) {
  std::string e = absl::StrCat("engine=", EngineVersion(), ";links=");
  for (double l : spec.arm.links) AppendHex(&e, l);
  absl::StrAppend(&e, ";resolver=", ResolverName(spec.resolver.kind), ";");
  if (spec.resolver.kind == ResolverKind::kDls) AppendHex(&e, spec.resolver.dls_lambda);
  if (spec.resolver.kind == ResolverKind::kGp) AppendHex(&e, spec.resolver.gp_gain);
  e += ";r,rho,w0,dt=";
  for (double v : {spec.r, spec.rho, spec.w0, spec.dt}) AppendHex(&e, v);
  const TransientOptions& t = spec.transient;
  absl::StrAppend(&e, ";transient=", TransientModeName(t.mode), ",");
  if (t.mode == TransientMode::kFixed) {
    absl::StrAppend(&e, t.fixed_cycles);
  } else {
    AppendHex(&e, t.tolerance);
    absl::StrAppend(&e, t.settle_cycles, ",", t.max_cycles, ",", t.rule.stall_cycles);
  }
  absl::StrAppend(&e, ";nc=", spec.cycles, ";q0=");
  for (double v : spec.q0) AppendHex(&e, v);
  const AnalysisOptions& a = spec.analyses;
  absl::StrAppend(&e, ";dims=", a.dimensions, ",", a.box.j_min, ",", a.box.j_max);
  absl::StrAppend(&e, ";spectrum=", a.spectrum, ",", a.spectrum_options.decimation, ",");
  AppendHex(&e, a.spectrum_options.f_max);
  absl::StrAppend(&e, ";plane=", a.phase_plane, ",", a.phase_plane_points);
  absl::StrAppend(&e, ";dim_l_blocks=", a.dim_l_blocks);
  const ExcitationOptions& x = spec.experiment.excitation;
  absl::StrAppend(&e, ";experiment=", ExcitationKindName(x.kind));
  if (x.kind != ExcitationKind::kNone) {
    absl::StrAppend(&e, ",", ChannelName(x.channel), ",");
    if (x.kind == ExcitationKind::kDoublet) {
      for (double v : {x.amplitude, x.doublet_start, x.doublet_width}) AppendHex(&e, v);
    } else {
      AppendHex(&e, x.sigma);
      absl::StrAppend(&e, x.seed, ",");
    }
    const ResponseOptions& response = spec.experiment.response;
    absl::StrAppend(&e, response.bands, ",", spec.experiment.fit, ",");
    AppendHex(&e, response.w_max);
    absl::StrAppend(&e, ResponseEstimatorName(response.estimator), ",");
    AppendHex(&e, response.w_min);
    absl::StrAppend(&e, spec.experiment.record_cycles);
  }
  return Sha256Hex(e);
}

PointSpec SweepPointSpec(const SweepSpec& sweep, int robot, int resolver, double r, double rho,
                         double w0) {
  PointSpec spec;
  spec.arm = sweep.robots[robot];
  spec.resolver = sweep.resolvers[resolver];
  spec.r = r;
  spec.rho = rho;
  spec.w0 = w0;
  spec.dt = sweep.dt;
  spec.transient = sweep.transient;
  spec.cycles = sweep.cycles;
  spec.q0 = sweep.q0;
  spec.analyses = sweep.analyses;
  spec.experiment = sweep.experiment;
  return spec;
}

absl::StatusOr<std::vector<SweepPoint>> ExpandSweep(const SweepSpec& sweep,
                                                    const SweepLimits& limits) {
  std::vector<std::string> reasons;
  if (sweep.robots.empty()) reasons.push_back("robots: none given");
  for (size_t i = 0; i < sweep.robots.size(); ++i) {
    if (absl::Status s = ValidateArm(sweep.robots[i]); !s.ok()) {
      reasons.push_back(absl::StrCat("robots[", i, "]: ", s.message()));
    }
  }
  if (sweep.resolvers.empty()) reasons.push_back("resolvers: none given");
  for (size_t i = 0; i < sweep.resolvers.size(); ++i) {
    if (absl::Status s = ValidateResolver(sweep.resolvers[i]); !s.ok()) {
      reasons.push_back(absl::StrCat("resolvers[", i, "]: ", s.message()));
    }
  }
  if (sweep.points_per_job < 0) {
    reasons.push_back(absl::StrCat("points_per_job must be >= 0, got ", sweep.points_per_job));
  }
  std::vector<double> axes[3];
  const AxisSpec* specs[3] = {&sweep.r, &sweep.rho, &sweep.w0};
  const char* names[3] = {"r", "rho", "w0"};
  for (int a = 0; a < 3; ++a) {
    absl::StatusOr<std::vector<double>> values = ExpandAxis(*specs[a], names[a], limits.max_points);
    if (values.ok()) {
      axes[a] = *std::move(values);
    } else {
      reasons.push_back(std::string(values.status().message()));
    }
  }
  if (!reasons.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("invalid sweep: ", absl::StrJoin(reasons, "; ")));
  }
  const double total = static_cast<double>(sweep.robots.size()) * sweep.resolvers.size() *
                       axes[0].size() * axes[1].size() * axes[2].size();
  if (total > static_cast<double>(limits.max_points)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "invalid sweep: ", total, " points, more than the limit of ", limits.max_points));
  }
  std::vector<SweepPoint> points;
  points.reserve(static_cast<size_t>(total));
  int64_t invalid = 0;
  for (int robot = 0; robot < static_cast<int>(sweep.robots.size()); ++robot) {
    for (int resolver = 0; resolver < static_cast<int>(sweep.resolvers.size()); ++resolver) {
      for (double r : axes[0]) {
        for (double rho : axes[1]) {
          for (double w0 : axes[2]) {
            SweepPoint point;
            point.index = static_cast<int64_t>(points.size()) + invalid;
            point.robot = robot;
            point.resolver = resolver;
            point.r = r;
            point.rho = rho;
            point.w0 = w0;
            point.spec = SweepPointSpec(sweep, robot, resolver, r, rho, w0);
            const PointSpec& spec = point.spec;
            if (absl::Status s = ValidatePointSpec(spec); !s.ok()) {
              ++invalid;
              if (static_cast<int>(reasons.size()) < limits.max_reasons) {
                reasons.push_back(
                    absl::StrFormat("point %s %s r=%g rho=%g w0=%g: %s", ArmLabel(spec.arm),
                                    ResolverName(spec.resolver.kind), r, rho, w0, s.message()));
              }
              continue;
            }
            point.key = PointKey(spec);
            points.push_back(std::move(point));
          }
        }
      }
    }
  }
  if (invalid > 0) {
    std::string message =
        absl::StrCat("invalid sweep: ", invalid, " of ", static_cast<int64_t>(total),
                     " points are invalid: ", absl::StrJoin(reasons, "; "));
    if (invalid > static_cast<int64_t>(reasons.size())) {
      absl::StrAppend(&message, "; and ", invalid - static_cast<int64_t>(reasons.size()), " more");
    }
    return absl::InvalidArgumentError(message);
  }
  return points;
}

}  // namespace clpsweep::engine
