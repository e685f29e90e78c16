#include "engine/sweep.h"

#include <openssl/evp.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "engine/version.h"

namespace clpsweep::engine {

namespace {

// 0.0 for -0.0: the same distance, angle or gain, so the same point, key
// and bits.
double Canonical(double v) { return v == 0 ? 0.0 : v; }

// The digits after the decimal point of v's shortest round-trip form
// (std::to_chars): 2 for 0.05, 0 for 3, 7 for 1e-07, 6 for 1.5e-05; -1 when
// v is no decimal a person writes: nan, inf, more than 17 places (1e-30), or
// more than 15 significant digits (1.0 / 3, 0.30000000000000004).
int DecimalPlaces(double v) {
  char buffer[32];
  const std::to_chars_result result = std::to_chars(buffer, buffer + sizeof(buffer), v);
  if (result.ec != std::errc()) return -1;
  const std::string text(buffer, result.ptr);
  if (text.find_first_of("ni") != std::string::npos) return -1;  // nan, inf
  const size_t e = text.find('e');
  const std::string mantissa = text.substr(0, e);
  const size_t first = mantissa.find_first_not_of("-0.");
  if (first != std::string::npos) {
    const std::string significant = mantissa.substr(first);
    const auto digits = significant.size() - (significant.find('.') != std::string::npos);
    if (digits > 15) return -1;
  }
  const size_t dot = mantissa.find('.');
  int places = dot == std::string::npos ? 0 : static_cast<int>(mantissa.size() - dot - 1);
  if (e != std::string::npos) places -= std::atoi(text.c_str() + e + 1);
  places = std::max(places, 0);
  return places <= 17 ? places : -1;
}

// The i-th value of the range start, start + step, ...: the decimal
// start + i step rounded to the places of start and step, as the nearest
// double (0.1 by 0.05 gives exactly 0.3 at i = 4, where the sum in doubles
// gives 0.30000000000000004), so a value typed by hand is the same point and
// meets the cache. Where the scaled integers do not fit 2^53 it falls back
// to the sum in doubles.
double RangeValue(double start, double step, int64_t i) {
  const int start_places = DecimalPlaces(start), step_places = DecimalPlaces(step);
  if (start_places >= 0 && step_places >= 0) {
    const int places = std::max(start_places, step_places);
    const double scale = std::pow(10.0, places);  // exact up to 1e22
    const double a = std::round(start * scale), b = std::round(step * scale);
    const double limit = 9007199254740992.0;  // 2^53: integers exact below it
    const double n = static_cast<double>(i);
    if (std::fabs(a) < limit && b < limit && n * b < limit && std::fabs(a + n * b) < limit) {
      // Both integers are exact and so is 10^places: one correctly rounded
      // division gives the double nearest the decimal.
      return (a + n * b) / scale;
    }
  }
  return start + static_cast<double>(i) * step;
}

// InvalidArgument naming the first value that repeats an earlier one
// (after Canonical, so 0.0 repeats -0.0).
absl::Status CheckDistinct(const std::vector<double>& values, absl::string_view name) {
  std::vector<double> sorted = values;
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end()) return absl::OkStatus();
  std::set<double> seen;
  for (double v : values) {
    if (!seen.insert(v).second) {
      return absl::InvalidArgumentError(absl::StrCat(
          name, ": ", v, " is given twice (each value of an axis makes points of its own)"));
    }
  }
  return absl::OkStatus();
}

// The axis's values as the spec gives them (see ExpandAxis), before they
// are made canonical and checked for repeats.
absl::StatusOr<std::vector<double>> AxisValues(const AxisSpec& axis, absl::string_view name,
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
    for (int64_t i = 0; i < n; ++i) values.push_back(RangeValue(start, step, i));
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

}  // namespace

absl::StatusOr<std::vector<double>> ExpandAxis(const AxisSpec& axis, absl::string_view name,
                                               int64_t max_values) {
  absl::StatusOr<std::vector<double>> values = AxisValues(axis, name, max_values);
  if (!values.ok()) return values.status();
  for (double& v : *values) v = Canonical(v);
  if (absl::Status s = CheckDistinct(*values, name); !s.ok()) return s;
  return values;
}

namespace {

void AppendHex(std::string* out, double v) { absl::StrAppendFormat(out, "%a,", Canonical(v)); }

std::string Sha256Hex(absl::string_view data) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(data.data(), data.size(), digest, &length, EVP_sha256(), nullptr);
  // Two lowercase digits a byte, as "%02x" writes them (a table: a sweep
  // of a million points makes a million keys).
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string hex(2 * length, '0');
  for (unsigned int i = 0; i < length; ++i) {
    hex[2 * i] = kDigits[digest[i] >> 4];
    hex[2 * i + 1] = kDigits[digest[i] & 0xf];
  }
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
  // Only when on, so that the keys of points without it stay as they were.
  if (a.lyapunov) {
    const LyapunovOptions& l = a.lyapunov_options;
    absl::StrAppend(&e, ";lyapunov=", l.reorthonormalize_every, ",", l.blocks, ",",
                    l.convergence_points);
  }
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

bool AxisGiven(const AxisSpec& axis) {
  return !axis.values.empty() || axis.start || axis.stop || axis.step || axis.count;
}

PointSpec SweepPointSpec(const SweepSpec& sweep, int robot, int resolver, const PointPlace& at) {
  PointSpec spec;
  spec.arm = sweep.robots[robot];
  // Scale 1 leaves every link as it is, bit for bit, so the key too.
  if (at.link_scale != 1) {
    for (double& l : spec.arm.links) l *= at.link_scale;
  }
  spec.resolver = sweep.resolvers[resolver];
  if (spec.resolver.kind == ResolverKind::kDls && at.dls_lambda) {
    spec.resolver.dls_lambda = Canonical(*at.dls_lambda);
  }
  if (spec.resolver.kind == ResolverKind::kGp && at.gp_gain) {
    spec.resolver.gp_gain = Canonical(*at.gp_gain);
  }
  spec.r = Canonical(at.r);
  spec.rho = Canonical(at.rho);
  spec.w0 = Canonical(at.w0);
  spec.dt = sweep.dt;
  spec.transient = sweep.transient;
  spec.cycles = sweep.cycles;
  spec.q0 = sweep.q0;
  for (double& angle : spec.q0) angle = Canonical(angle);
  spec.analyses = sweep.analyses;
  spec.experiment = sweep.experiment;
  return spec;
}

PointSpec SweepPointSpec(const SweepSpec& sweep, int robot, int resolver, double r, double rho,
                         double w0) {
  return SweepPointSpec(sweep, robot, resolver, PointPlace{.r = r, .rho = rho, .w0 = w0});
}

namespace {

// The parameter that tells two resolvers of one kind apart (PointKey's
// rule: only DLS and GP take one).
double ResolverParameter(const ResolverOptions& resolver) {
  if (resolver.kind == ResolverKind::kDls) return Canonical(resolver.dls_lambda);
  if (resolver.kind == ResolverKind::kGp) return Canonical(resolver.gp_gain);
  return 0;
}

// The reasons a sweep is refused, at most limits.max_reasons of them listed
// and the rest counted, so a hostile spec gets a message of bounded size.
class Reasons {
 public:
  explicit Reasons(int max) : max_(max) {}
  void Add(std::string reason) {
    if (static_cast<int>(listed_.size()) < max_) {
      listed_.push_back(std::move(reason));
    } else {
      ++more_;
    }
  }
  bool empty() const { return listed_.empty(); }
  absl::Status ToStatus() const {
    std::string message = absl::StrCat("invalid sweep: ", absl::StrJoin(listed_, "; "));
    if (more_ > 0) absl::StrAppend(&message, "; and ", more_, " more");
    return absl::InvalidArgumentError(message);
  }

 private:
  const int max_;
  std::vector<std::string> listed_;
  int64_t more_ = 0;
};

// The axes of a grid. parameters[i] lists the values resolver i takes on its
// parameter axis (nullopt: its own parameter), one each; empty: the
// resolver has no point in this grid (a place at a dls_lambda says nothing
// of a CLP resolver).
struct Grid {
  std::vector<double> link_scale = {1.0};
  std::vector<std::vector<std::optional<double>>> parameters;
  std::vector<double> r, rho, w0;
};

// How many resolvers of the sweep are of `kind`.
int CountKind(const SweepSpec& sweep, ResolverKind kind) {
  return static_cast<int>(
      std::count_if(sweep.resolvers.begin(), sweep.resolvers.end(),
                    [kind](const ResolverOptions& o) { return o.kind == kind; }));
}

// The reason a value of link_scale, dls_lambda or gp_gain (`name`, in
// `where`) cannot be one, or "" when it can: each must be finite and > 0.
std::string PositiveProblem(absl::string_view where, absl::string_view name, double v) {
  if (std::isfinite(v) && v > 0) return "";
  return absl::StrCat(where, name, " must be finite and > 0, got ", v);
}

// The values of an optional axis of a resolver parameter (dls_lambda over
// DLS, gp_gain over GP) into *values; reasons when the sweep has no resolver
// of that kind, or more than one (the axis sets the parameter, so two would
// make the same points), or a value is not > 0.
void CheckParameterAxis(const SweepSpec& sweep, const AxisSpec& axis, absl::string_view name,
                        ResolverKind kind, const SweepLimits& limits, std::vector<double>* values,
                        Reasons* reasons) {
  if (!AxisGiven(axis)) return;
  const int n = CountKind(sweep, kind);
  if (n == 0) {
    reasons->Add(absl::StrCat(name, ": an axis over a parameter of ", ResolverName(kind),
                              ", but no resolver of the sweep is ", ResolverName(kind)));
  } else if (n > 1) {
    reasons->Add(absl::StrCat(name, ": the sweep has ", n, " ", ResolverName(kind),
                              " resolvers; give one with a ", name,
                              " axis (the axis sets its parameter)"));
  }
  absl::StatusOr<std::vector<double>> expanded = ExpandAxis(axis, name, limits.max_points);
  if (!expanded.ok()) {
    reasons->Add(std::string(expanded.status().message()));
    return;
  }
  for (double v : *expanded) {
    if (std::string problem = PositiveProblem(absl::StrCat(name, ": "), "a value", v);
        !problem.empty()) {
      reasons->Add(std::move(problem));
      return;
    }
  }
  *values = *std::move(expanded);
}

// What is wrong with the sweep's own lists, before any point: the robots,
// the resolvers (each once: a repeat would repeat every point of it), q0,
// points_per_job, the optional axes and the rho and w0 axes (and r unless
// `with_r` is false). The axes' values go to *grid, each resolver's
// parameter values included. Lists are checked by size before they are
// read, and for repeats in n log n.
void CheckSweep(const SweepSpec& sweep, const SweepLimits& limits, bool with_r, Grid* grid,
                Reasons* reasons) {
  const auto too_many = [&](absl::string_view what, size_t n) {
    reasons->Add(
        absl::StrCat(what, ": ", n, ", more than the limit of ", limits.max_points, " points"));
  };
  if (AxisGiven(sweep.link_scale)) {
    absl::StatusOr<std::vector<double>> scales =
        ExpandAxis(sweep.link_scale, "link_scale", limits.max_points);
    if (!scales.ok()) {
      reasons->Add(std::string(scales.status().message()));
    } else {
      for (double v : *scales) {
        if (std::string problem = PositiveProblem("link_scale: ", "a value", v); !problem.empty()) {
          reasons->Add(std::move(problem));
          break;
        }
      }
      grid->link_scale = *std::move(scales);
    }
  }
  if (sweep.robots.empty()) reasons->Add("robots: none given");
  if (static_cast<double>(sweep.robots.size()) * static_cast<double>(grid->link_scale.size()) >
      static_cast<double>(limits.max_points)) {
    too_many("robots", sweep.robots.size() * grid->link_scale.size());
  } else {
    // Scaled links -> the first robot and scale with them: two robots that
    // one scale makes alike would be the same points.
    std::map<std::vector<double>, std::pair<size_t, double>> arms;
    for (size_t i = 0; i < sweep.robots.size(); ++i) {
      if (absl::Status s = ValidateArm(sweep.robots[i]); !s.ok()) {
        reasons->Add(absl::StrCat("robots[", i, "]: ", s.message()));
        continue;
      }
      for (double scale : grid->link_scale) {
        std::vector<double> links = sweep.robots[i].links;
        if (scale != 1) {
          for (double& l : links) l *= scale;
        }
        auto [first, inserted] = arms.try_emplace(links, i, scale);
        if (inserted) continue;
        if (first->second.first == i) continue;  // a scale given twice: ExpandAxis says so
        if (grid->link_scale.size() == 1) {
          reasons->Add(absl::StrCat("robots[", i, "]: the same arm as robots[", first->second.first,
                                    "] (the same links; masses change no result)"));
        } else {
          reasons->Add(absl::StrCat("robots[", i, "] at link_scale ", scale,
                                    ": the same arm as robots[", first->second.first,
                                    "] at link_scale ", first->second.second));
        }
      }
    }
  }
  if (sweep.resolvers.empty()) reasons->Add("resolvers: none given");
  if (sweep.resolvers.size() > static_cast<size_t>(limits.max_points)) {
    too_many("resolvers", sweep.resolvers.size());
  } else {
    // (kind, its parameter) -> the first resolver with them.
    std::map<std::pair<ResolverKind, double>, size_t> kinds;
    for (size_t i = 0; i < sweep.resolvers.size(); ++i) {
      const ResolverOptions& resolver = sweep.resolvers[i];
      if (absl::Status s = ValidateResolver(resolver); !s.ok()) {
        reasons->Add(absl::StrCat("resolvers[", i, "]: ", s.message()));
        continue;
      }
      auto [first, inserted] = kinds.try_emplace({resolver.kind, ResolverParameter(resolver)}, i);
      if (!inserted) {
        reasons->Add(absl::StrCat("resolvers[", i, "]: the same resolver as resolvers[",
                                  first->second, "]"));
      }
    }
    std::vector<double> lambdas, gains;
    CheckParameterAxis(sweep, sweep.dls_lambda, "dls_lambda", ResolverKind::kDls, limits, &lambdas,
                       reasons);
    CheckParameterAxis(sweep, sweep.gp_gain, "gp_gain", ResolverKind::kGp, limits, &gains, reasons);
    grid->parameters.assign(sweep.resolvers.size(), {std::nullopt});
    for (size_t i = 0; i < sweep.resolvers.size(); ++i) {
      const ResolverKind kind = sweep.resolvers[i].kind;
      const std::vector<double>* values = kind == ResolverKind::kDls  ? &lambdas
                                          : kind == ResolverKind::kGp ? &gains
                                                                      : nullptr;
      if (values == nullptr || values->empty()) continue;
      grid->parameters[i].assign(values->begin(), values->end());
    }
  }
  if (sweep.q0.size() > static_cast<size_t>(kMaxJoints)) {
    reasons->Add(absl::StrCat("q0: ", sweep.q0.size(), " angles; an arm has at most ", kMaxJoints,
                              " joints"));
  }
  if (sweep.points_per_job < 0) {
    reasons->Add(absl::StrCat("points_per_job must be >= 0, got ", sweep.points_per_job));
  }
  const std::pair<const AxisSpec*, std::vector<double>*> axes[] = {
      {&sweep.r, with_r ? &grid->r : nullptr}, {&sweep.rho, &grid->rho}, {&sweep.w0, &grid->w0}};
  const char* names[] = {"r", "rho", "w0"};
  for (int a = 0; a < 3; ++a) {
    if (axes[a].second == nullptr) continue;
    absl::StatusOr<std::vector<double>> values =
        ExpandAxis(*axes[a].first, names[a], limits.max_points);
    if (values.ok()) {
      *axes[a].second = *std::move(values);
    } else {
      reasons->Add(std::string(values.status().message()));
    }
  }
}

// Which of the grid's points a pass makes: those at positions [begin, end)
// of the grid (0 its first point), keyed or not.
struct GridPass {
  int64_t begin = 0;
  int64_t end = std::numeric_limits<int64_t>::max();
  bool keys = true;
};

// The points of robots x link_scale x every resolver (x its parameter) x r
// x rho x w0, numbered from first_index in grid order, each validated and
// keyed, handed to `each` in index order up to `chunk` at a time as they
// are made; InvalidArgument with a reason per invalid point (up to
// limits.max_reasons) once every point has been looked at, no point being
// handed over after the first invalid one. Only the points of `pass` are
// made (the others are neither validated nor counted among the invalid),
// keyed only if it says so. REQUIRES: the lists passed CheckSweep; robots
// index into sweep.robots.
absl::Status ForEachGridPoint(const SweepSpec& sweep, const std::vector<int>& robots,
                              const Grid& grid, int64_t first_index, const SweepLimits& limits,
                              size_t chunk, const SweepChunkSink& each,
                              const GridPass& pass = {}) {
  double resolver_points = 0;
  for (const auto& values : grid.parameters) resolver_points += static_cast<double>(values.size());
  const double total = static_cast<double>(robots.size()) * grid.link_scale.size() *
                       resolver_points * grid.r.size() * grid.rho.size() * grid.w0.size();
  if (total > static_cast<double>(limits.max_points)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "invalid sweep: ", total, " points, more than the limit of ", limits.max_points));
  }
  std::vector<std::string> reasons;
  std::vector<SweepPoint> points;
  points.reserve(static_cast<size_t>(std::min(total, static_cast<double>(chunk))));
  int64_t made = 0, invalid = 0;
  int64_t position = -1;  // of the point in the grid
  for (int robot : robots) {
    for (double scale : grid.link_scale) {
      for (int resolver = 0; resolver < static_cast<int>(sweep.resolvers.size()); ++resolver) {
        const ResolverKind kind = sweep.resolvers[resolver].kind;
        for (const std::optional<double>& parameter : grid.parameters[resolver]) {
          for (double r : grid.r) {
            for (double rho : grid.rho) {
              for (double w0 : grid.w0) {
                ++position;
                if (position >= pass.end) break;
                if (position < pass.begin) continue;
                PointPlace place{.r = r, .rho = rho, .w0 = w0, .link_scale = scale};
                if (kind == ResolverKind::kDls) place.dls_lambda = parameter;
                if (kind == ResolverKind::kGp) place.gp_gain = parameter;
                SweepPoint point;
                point.index = first_index + position;
                point.robot_index = robot;
                point.resolver = resolver;
                point.spec = SweepPointSpec(sweep, robot, resolver, place);
                const PointSpec& spec = point.spec;
                point.r = spec.r;
                point.rho = spec.rho;
                point.w0 = spec.w0;
                point.link_scale = scale;
                if (kind == ResolverKind::kDls) point.dls_lambda = spec.resolver.dls_lambda;
                if (kind == ResolverKind::kGp) point.gp_gain = spec.resolver.gp_gain;
                absl::Status s = ValidatePointSpec(spec);
                // A scale changes the reach, so this is decided per scaled arm.
                if (!s.ok() && sweep.unreachable == UnreachablePoints::kSkip &&
                    ValidatePointSpecBesidesReach(spec).ok()) {
                  point.unreachable = std::string(s.message());
                  s = absl::OkStatus();
                }
                if (!s.ok()) {
                  ++invalid;
                  if (static_cast<int>(reasons.size()) < limits.max_reasons) {
                    std::string where =
                        absl::StrFormat("point %s %s r=%g rho=%g w0=%g", ArmLabel(spec.arm),
                                        ResolverName(spec.resolver.kind), r, rho, w0);
                    if (scale != 1) absl::StrAppendFormat(&where, " link_scale=%g", scale);
                    if (parameter) {
                      absl::StrAppendFormat(&where, " %s=%g",
                                            kind == ResolverKind::kDls ? "dls_lambda" : "gp_gain",
                                            *parameter);
                    }
                    reasons.push_back(absl::StrCat(where, ": ", s.message()));
                  }
                  continue;
                }
                ++made;
                if (invalid > 0) continue;  // nothing more is handed over
                if (pass.keys) point.key = PointKey(spec);
                points.push_back(std::move(point));
                if (points.size() >= chunk) {
                  if (absl::Status s = each(points); !s.ok()) return s;
                  points.clear();
                }
              }
            }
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
  if (points.empty()) return absl::OkStatus();
  return each(points);
}

// The checks of CheckSweep leave no two points alike; a key seen twice
// would store one result for two points.
absl::Status CheckKeysDistinct(const std::vector<SweepPoint>& points) {
  std::set<absl::string_view> keys;
  for (const SweepPoint& p : points) {
    if (!keys.insert(p.key).second) {
      return absl::InternalError(
          absl::StrCat("invalid sweep: point ", p.index, " has the key of an earlier point"));
    }
  }
  return absl::OkStatus();
}

// The points of the grid, all at once.
absl::StatusOr<std::vector<SweepPoint>> ExpandGrid(const SweepSpec& sweep,
                                                   const std::vector<int>& robots, const Grid& grid,
                                                   int64_t first_index, const SweepLimits& limits) {
  std::vector<SweepPoint> points;
  absl::Status s =
      ForEachGridPoint(sweep, robots, grid, first_index, limits, std::numeric_limits<size_t>::max(),
                       [&](std::vector<SweepPoint>& chunk) {
                         points = std::move(chunk);
                         return absl::OkStatus();
                       });
  if (!s.ok()) return s;
  if (absl::Status distinct = CheckKeysDistinct(points); !distinct.ok()) return distinct;
  return points;
}

// The axes of the whole sweep (with r), after CheckSweep's checks; the
// error with every reason otherwise.
absl::StatusOr<Grid> WholeGrid(const SweepSpec& sweep, const SweepLimits& limits) {
  Grid grid;
  Reasons reasons(limits.max_reasons);
  CheckSweep(sweep, limits, /*with_r=*/true, &grid, &reasons);
  if (!reasons.empty()) return reasons.ToStatus();
  return grid;
}

// Points held at once by a pass that only counts them.
constexpr size_t kCheckChunk = 4096;

std::vector<int> AllRobots(const SweepSpec& sweep) {
  std::vector<int> robots(sweep.robots.size());
  for (size_t i = 0; i < robots.size(); ++i) robots[i] = static_cast<int>(i);
  return robots;
}

}  // namespace

absl::StatusOr<std::vector<SweepPoint>> ExpandSweep(const SweepSpec& sweep,
                                                    const SweepLimits& limits) {
  absl::StatusOr<Grid> grid = WholeGrid(sweep, limits);
  if (!grid.ok()) return grid.status();
  return ExpandGrid(sweep, AllRobots(sweep), *grid, /*first_index=*/0, limits);
}

absl::StatusOr<int64_t> CheckSweepPoints(const SweepSpec& sweep, const SweepLimits& limits) {
  absl::StatusOr<Grid> grid = WholeGrid(sweep, limits);
  if (!grid.ok()) return grid.status();
  int64_t count = 0;
  absl::Status s = ForEachGridPoint(
      sweep, AllRobots(sweep), *grid, /*first_index=*/0, limits, kCheckChunk,
      [&](std::vector<SweepPoint>& points) {
        count += static_cast<int64_t>(points.size());
        return absl::OkStatus();
      },
      {.keys = false});
  if (!s.ok()) return s;
  return count;
}

absl::Status ExpandSweepRange(const SweepSpec& sweep, const SweepLimits& limits, int64_t begin,
                              int64_t end, size_t chunk, const SweepChunkSink& each) {
  absl::StatusOr<Grid> grid = WholeGrid(sweep, limits);
  if (!grid.ok()) return grid.status();
  return ForEachGridPoint(sweep, AllRobots(sweep), *grid, /*first_index=*/0, limits,
                          std::max<size_t>(chunk, 1), each, {.begin = begin, .end = end});
}

absl::Status ExpandSweepInChunks(const SweepSpec& sweep, const SweepLimits& limits, size_t chunk,
                                 const SweepChunkSink& each) {
  absl::StatusOr<Grid> grid = WholeGrid(sweep, limits);
  if (!grid.ok()) return grid.status();
  // Keys told apart by their first 8 bytes of hash, not held whole: two
  // distinct keys alike there (odds of about 1e-8 in a sweep of a million)
  // are refused as one key seen twice.
  std::vector<uint64_t> prefixes;
  absl::Status s = ForEachGridPoint(
      sweep, AllRobots(sweep), *grid, /*first_index=*/0, limits, std::max<size_t>(chunk, 1),
      [&](std::vector<SweepPoint>& points) {
        for (const SweepPoint& p : points) {
          uint64_t prefix = 0;
          std::from_chars(p.key.data(), p.key.data() + std::min<size_t>(16, p.key.size()), prefix,
                          16);
          prefixes.push_back(prefix);
        }
        return each(points);
      });
  if (!s.ok()) return s;
  std::sort(prefixes.begin(), prefixes.end());
  if (std::adjacent_find(prefixes.begin(), prefixes.end()) != prefixes.end()) {
    return absl::InternalError("invalid sweep: two points have the same key");
  }
  return absl::OkStatus();
}

namespace {

// The robots an extension names (every one when none is named), each
// checked against the sweep; reasons for the bad ones.
std::vector<int> ChosenRobots(const SweepSpec& sweep, const std::vector<int>& robots,
                              Reasons* reasons) {
  std::vector<int> chosen = robots.empty() ? AllRobots(sweep) : robots;
  std::set<int> seen;
  for (int robot : chosen) {
    if (robot < 0 || robot >= static_cast<int>(sweep.robots.size())) {
      reasons->Add(
          absl::StrCat("robot ", robot, " is not in the sweep (it has ", sweep.robots.size(), ")"));
    } else if (!seen.insert(robot).second) {
      reasons->Add(absl::StrCat("robot ", robot, " is given twice"));
    }
  }
  return chosen;
}

// The grid of one place: the place's values on the axes it sets, the
// sweep's on the others. A place that sets a resolver parameter keeps only
// the resolvers of the kinds it sets.
Grid PlaceGrid(const SweepSpec& sweep, const Grid& sweep_grid, const GridPlace& place) {
  Grid grid = sweep_grid;
  if (place.r) grid.r = {*place.r};
  if (place.rho) grid.rho = {*place.rho};
  if (place.w0) grid.w0 = {*place.w0};
  if (place.link_scale) grid.link_scale = {*place.link_scale};
  if (place.dls_lambda || place.gp_gain) {
    for (size_t i = 0; i < sweep.resolvers.size(); ++i) {
      const ResolverKind kind = sweep.resolvers[i].kind;
      if (kind == ResolverKind::kDls && place.dls_lambda) {
        grid.parameters[i] = {*place.dls_lambda};
      } else if (kind == ResolverKind::kGp && place.gp_gain) {
        grid.parameters[i] = {*place.gp_gain};
      } else {
        grid.parameters[i].clear();
      }
    }
  }
  return grid;
}

}  // namespace

absl::StatusOr<std::vector<SweepPoint>> ExpandSweepAt(const SweepSpec& sweep,
                                                      const std::vector<int>& robots,
                                                      const std::vector<GridPlace>& at,
                                                      int64_t first_index,
                                                      const SweepLimits& limits) {
  Grid grid;
  Reasons reasons(limits.max_reasons);
  CheckSweep(sweep, limits, /*with_r=*/true, &grid, &reasons);
  const std::vector<int> chosen = ChosenRobots(sweep, robots, &reasons);
  if (at.empty()) reasons.Add("at: no place given");
  if (at.size() > static_cast<size_t>(limits.max_points)) {
    reasons.Add(absl::StrCat("at: ", at.size(), " places, more than the limit of ",
                             limits.max_points, " points"));
  }
  using PlaceKey = std::array<std::optional<double>, 6>;
  std::set<PlaceKey> seen;
  for (size_t i = 0; i < at.size() && reasons.empty(); ++i) {
    const GridPlace& place = at[i];
    for (const std::optional<double>& v : {place.r, place.rho, place.w0}) {
      if (v && !std::isfinite(*v)) reasons.Add(absl::StrCat("at[", i, "]: a value is not finite"));
    }
    const std::pair<const char*, const std::optional<double>*> positive[] = {
        {"link_scale", &place.link_scale},
        {"dls_lambda", &place.dls_lambda},
        {"gp_gain", &place.gp_gain}};
    for (const auto& [name, v] : positive) {
      if (!*v) continue;
      if (std::string problem = PositiveProblem(absl::StrCat("at[", i, "]: "), name, **v);
          !problem.empty()) {
        reasons.Add(std::move(problem));
      }
    }
    const std::pair<const std::optional<double>*, ResolverKind> parameters[] = {
        {&place.dls_lambda, ResolverKind::kDls}, {&place.gp_gain, ResolverKind::kGp}};
    for (const auto& [v, kind] : parameters) {
      if (!*v) continue;
      const int n = CountKind(sweep, kind);
      if (n == 0) {
        reasons.Add(absl::StrCat("at[", i, "]: sets a parameter of ", ResolverName(kind),
                                 ", but no resolver of the sweep is ", ResolverName(kind)));
      } else if (n > 1) {
        reasons.Add(absl::StrCat("at[", i, "]: sets a parameter of ", ResolverName(kind),
                                 ", which ", n, " resolvers of the sweep are"));
      }
    }
    // -0.0 and 0.0 are one place, as they are one axis value.
    auto norm = [](std::optional<double> v) { return v ? std::optional(*v + 0.0) : v; };
    if (!seen.insert({norm(place.r), norm(place.rho), norm(place.w0), norm(place.link_scale),
                      norm(place.dls_lambda), norm(place.gp_gain)})
             .second) {
      reasons.Add(absl::StrCat("at[", i, "]: the same place as an earlier one"));
    }
  }
  if (!reasons.empty()) return reasons.ToStatus();
  std::vector<SweepPoint> points;
  std::set<std::string> keys;
  int64_t next = first_index;
  for (size_t i = 0; i < at.size(); ++i) {
    absl::StatusOr<std::vector<SweepPoint>> some =
        ExpandGrid(sweep, chosen, PlaceGrid(sweep, grid, at[i]), next, limits);
    if (!some.ok()) return some.status();
    if (static_cast<int64_t>(points.size() + some->size()) > limits.max_points) {
      return absl::InvalidArgumentError(absl::StrCat(
          "invalid extension: more than the limit of ", limits.max_points, " points"));
    }
    next += static_cast<int64_t>(some->size());
    for (SweepPoint& p : *some) {
      if (!keys.insert(p.key).second) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "invalid extension: at[%d] has the point r=%g rho=%g w0=%g of an earlier place", i,
            p.r, p.rho, p.w0));
      }
      points.push_back(std::move(p));
    }
  }
  return points;
}

absl::StatusOr<std::vector<SweepPoint>> ExpandSweepAtR(const SweepSpec& sweep,
                                                       const std::vector<int>& robots,
                                                       const std::vector<double>& r,
                                                       int64_t first_index,
                                                       const SweepLimits& limits) {
  Grid grid;
  Reasons reasons(limits.max_reasons);
  CheckSweep(sweep, limits, /*with_r=*/false, &grid, &reasons);
  const std::vector<int> chosen = ChosenRobots(sweep, robots, &reasons);
  AxisSpec new_r;
  new_r.values = r;
  absl::StatusOr<std::vector<double>> r_values = ExpandAxis(new_r, "r", limits.max_points);
  if (!r_values.ok()) reasons.Add(std::string(r_values.status().message()));
  if (!reasons.empty()) return reasons.ToStatus();
  grid.r = *std::move(r_values);
  return ExpandGrid(sweep, chosen, grid, first_index, limits);
}

}  // namespace clpsweep::engine
