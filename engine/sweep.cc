#include "engine/sweep.h"

#include <openssl/evp.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <map>
#include <set>
#include <string>
#include <tuple>
#include <utility>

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

PointSpec SweepPointSpec(const SweepSpec& sweep, int robot, int resolver, double r, double rho,
                         double w0) {
  PointSpec spec;
  spec.arm = sweep.robots[robot];
  spec.resolver = sweep.resolvers[resolver];
  spec.r = Canonical(r);
  spec.rho = Canonical(rho);
  spec.w0 = Canonical(w0);
  spec.dt = sweep.dt;
  spec.transient = sweep.transient;
  spec.cycles = sweep.cycles;
  spec.q0 = sweep.q0;
  for (double& angle : spec.q0) angle = Canonical(angle);
  spec.analyses = sweep.analyses;
  spec.experiment = sweep.experiment;
  return spec;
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

// What is wrong with the sweep's own lists, before any point: the robots,
// the resolvers (each once: a repeat would repeat every point of it), q0,
// points_per_job and the rho and w0 axes (and r unless `r` is null). The
// axes' values go to rho, w0 and *r. Lists are checked by size before they
// are read, and for repeats in n log n.
void CheckSweep(const SweepSpec& sweep, const SweepLimits& limits, std::vector<double>* r,
                std::vector<double>* rho, std::vector<double>* w0, Reasons* reasons) {
  const auto too_many = [&](absl::string_view what, size_t n) {
    reasons->Add(
        absl::StrCat(what, ": ", n, ", more than the limit of ", limits.max_points, " points"));
  };
  if (sweep.robots.empty()) reasons->Add("robots: none given");
  if (sweep.robots.size() > static_cast<size_t>(limits.max_points)) {
    too_many("robots", sweep.robots.size());
  } else {
    std::map<std::vector<double>, size_t> arms;  // links -> first robot with them
    for (size_t i = 0; i < sweep.robots.size(); ++i) {
      if (absl::Status s = ValidateArm(sweep.robots[i]); !s.ok()) {
        reasons->Add(absl::StrCat("robots[", i, "]: ", s.message()));
        continue;
      }
      auto [first, inserted] = arms.try_emplace(sweep.robots[i].links, i);
      if (!inserted) {
        reasons->Add(absl::StrCat("robots[", i, "]: the same arm as robots[", first->second,
                                  "] (the same links; masses change no result)"));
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
  }
  if (sweep.q0.size() > static_cast<size_t>(kMaxJoints)) {
    reasons->Add(absl::StrCat("q0: ", sweep.q0.size(), " angles; an arm has at most ", kMaxJoints,
                              " joints"));
  }
  if (sweep.points_per_job < 0) {
    reasons->Add(absl::StrCat("points_per_job must be >= 0, got ", sweep.points_per_job));
  }
  const std::pair<const AxisSpec*, std::vector<double>*> axes[] = {
      {&sweep.r, r}, {&sweep.rho, rho}, {&sweep.w0, w0}};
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

// The points of robots x every resolver x r x rho x w0, numbered from
// first_index in grid order, each validated and keyed; InvalidArgument with
// a reason per invalid point (up to limits.max_reasons). REQUIRES: the
// lists passed CheckSweep; robots index into sweep.robots.
absl::StatusOr<std::vector<SweepPoint>> ExpandGrid(const SweepSpec& sweep,
                                                   const std::vector<int>& robots,
                                                   const std::vector<double>& r_values,
                                                   const std::vector<double>& rho_values,
                                                   const std::vector<double>& w0_values,
                                                   int64_t first_index, const SweepLimits& limits) {
  const double total = static_cast<double>(robots.size()) * sweep.resolvers.size() *
                       r_values.size() * rho_values.size() * w0_values.size();
  if (total > static_cast<double>(limits.max_points)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "invalid sweep: ", total, " points, more than the limit of ", limits.max_points));
  }
  std::vector<std::string> reasons;
  std::vector<SweepPoint> points;
  points.reserve(static_cast<size_t>(total));
  int64_t invalid = 0;
  for (int robot : robots) {
    for (int resolver = 0; resolver < static_cast<int>(sweep.resolvers.size()); ++resolver) {
      for (double r : r_values) {
        for (double rho : rho_values) {
          for (double w0 : w0_values) {
            SweepPoint point;
            point.index = first_index + static_cast<int64_t>(points.size()) + invalid;
            point.robot_index = robot;
            point.resolver = resolver;
            point.spec = SweepPointSpec(sweep, robot, resolver, r, rho, w0);
            const PointSpec& spec = point.spec;
            point.r = spec.r;
            point.rho = spec.rho;
            point.w0 = spec.w0;
            absl::Status s = ValidatePointSpec(spec);
            if (!s.ok() && sweep.unreachable == UnreachablePoints::kSkip &&
                ValidatePointSpecBesidesReach(spec).ok()) {
              point.unreachable = std::string(s.message());
              s = absl::OkStatus();
            }
            if (!s.ok()) {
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
  // The checks above leave no two points alike; a key seen twice would
  // store one result for two points.
  std::set<absl::string_view> keys;
  for (const SweepPoint& p : points) {
    if (!keys.insert(p.key).second) {
      return absl::InternalError(
          absl::StrCat("invalid sweep: point ", p.index, " has the key of an earlier point"));
    }
  }
  return points;
}

}  // namespace

absl::StatusOr<std::vector<SweepPoint>> ExpandSweep(const SweepSpec& sweep,
                                                    const SweepLimits& limits) {
  std::vector<double> r, rho, w0;
  Reasons reasons(limits.max_reasons);
  CheckSweep(sweep, limits, &r, &rho, &w0, &reasons);
  if (!reasons.empty()) return reasons.ToStatus();
  std::vector<int> robots(sweep.robots.size());
  for (size_t i = 0; i < robots.size(); ++i) robots[i] = static_cast<int>(i);
  return ExpandGrid(sweep, robots, r, rho, w0, /*first_index=*/0, limits);
}

namespace {

// The robots an extension names (every one when none is named), each
// checked against the sweep; reasons for the bad ones.
std::vector<int> ChosenRobots(const SweepSpec& sweep, const std::vector<int>& robots,
                              Reasons* reasons) {
  std::vector<int> chosen = robots;
  if (chosen.empty()) {
    for (size_t i = 0; i < sweep.robots.size(); ++i) chosen.push_back(static_cast<int>(i));
  }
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

}  // namespace

absl::StatusOr<std::vector<SweepPoint>> ExpandSweepAt(const SweepSpec& sweep,
                                                      const std::vector<int>& robots,
                                                      const std::vector<GridPlace>& at,
                                                      int64_t first_index,
                                                      const SweepLimits& limits) {
  std::vector<double> r, rho, w0;
  Reasons reasons(limits.max_reasons);
  CheckSweep(sweep, limits, &r, &rho, &w0, &reasons);
  const std::vector<int> chosen = ChosenRobots(sweep, robots, &reasons);
  if (at.empty()) reasons.Add("at: no place given");
  if (at.size() > static_cast<size_t>(limits.max_points)) {
    reasons.Add(absl::StrCat("at: ", at.size(), " places, more than the limit of ",
                             limits.max_points, " points"));
  }
  std::set<std::tuple<std::optional<double>, std::optional<double>, std::optional<double>>> seen;
  for (size_t i = 0; i < at.size() && reasons.empty(); ++i) {
    const GridPlace& place = at[i];
    for (const std::optional<double>& v : {place.r, place.rho, place.w0}) {
      if (v && !std::isfinite(*v)) reasons.Add(absl::StrCat("at[", i, "]: a value is not finite"));
    }
    // -0.0 and 0.0 are one place, as they are one axis value.
    auto norm = [](std::optional<double> v) { return v ? std::optional(*v + 0.0) : v; };
    if (!seen.insert({norm(place.r), norm(place.rho), norm(place.w0)}).second) {
      reasons.Add(absl::StrCat("at[", i, "]: the same place as an earlier one"));
    }
  }
  if (!reasons.empty()) return reasons.ToStatus();
  std::vector<SweepPoint> points;
  std::set<std::string> keys;
  int64_t next = first_index;
  for (size_t i = 0; i < at.size(); ++i) {
    const GridPlace& place = at[i];
    absl::StatusOr<std::vector<SweepPoint>> some =
        ExpandGrid(sweep, chosen, place.r ? std::vector<double>{*place.r} : r,
                   place.rho ? std::vector<double>{*place.rho} : rho,
                   place.w0 ? std::vector<double>{*place.w0} : w0, next, limits);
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
  std::vector<double> rho, w0;
  Reasons reasons(limits.max_reasons);
  CheckSweep(sweep, limits, /*r=*/nullptr, &rho, &w0, &reasons);
  const std::vector<int> chosen = ChosenRobots(sweep, robots, &reasons);
  AxisSpec new_r;
  new_r.values = r;
  absl::StatusOr<std::vector<double>> r_values = ExpandAxis(new_r, "r", limits.max_points);
  if (!r_values.ok()) reasons.Add(std::string(r_values.status().message()));
  if (!reasons.empty()) return reasons.ToStatus();
  return ExpandGrid(sweep, chosen, *r_values, rho, w0, first_index, limits);
}

}  // namespace clpsweep::engine
