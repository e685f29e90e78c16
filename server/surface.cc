#include "server/surface.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/string_view.h"
#include "engine/fit.h"
#include "engine/point.h"
#include "engine/simulate.h"
#include "proto/convert.h"

namespace clpsweep::server {
namespace {

namespace v1 = ::clpsweep::v1;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The tolerance of filters and of comparing spectrum grids: numbers that
// came through a decimal form or a range's start + i * step.
constexpr double kRelativeTolerance = 1e-9;

bool NearlyEqual(double a, double b) {
  return a == b || std::fabs(a - b) <= kRelativeTolerance * std::max(std::fabs(a), std::fabs(b));
}

// The shortest decimal form that reads back as the same double.
std::string FormatNumber(double v) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), v);
  return std::string(buffer, result.ptr);
}

// ---------------------------------------------------------------- axes

enum Axis { kRobot = 0, kResolver, kR, kRho, kW0, kLinkScale, kDlsLambda, kGpGain, kGridAxes };
constexpr std::array<absl::string_view, kGridAxes> kAxisNames = {
    "robot", "resolver", "r", "rho", "w0", "link_scale", "dls_lambda", "gp_gain"};

// The identity of a point without the resolver parameter (a CLP point on
// the dls_lambda axis, or one stored before schema 4): below every value.
constexpr double kNoParameter = -std::numeric_limits<double>::infinity();

// The axes of a resolver's parameter, which only some points have.
bool ParameterAxis(Axis axis) { return axis == kDlsLambda || axis == kGpGain; }
constexpr absl::string_view kFrequencyAxis = "w_over_w0";

std::optional<Axis> FindAxis(absl::string_view name) {
  for (int a = 0; a < kGridAxes; ++a) {
    if (kAxisNames[a] == name) return static_cast<Axis>(a);
  }
  return std::nullopt;
}

std::string KnownAxes(bool with_frequency) {
  std::string known = absl::StrJoin(kAxisNames, ", ");
  if (with_frequency) absl::StrAppend(&known, ", ", kFrequencyAxis, " (spectrum only)");
  return known;
}

// Which grid entry the point is on.
double AxisIdentity(const PointRef& ref, Axis axis) {
  switch (axis) {
    case kRobot:
      return ref.robot_index;
    case kResolver:
      return ref.resolver;
    case kR:
      return ref.r;
    case kRho:
      return ref.rho;
    case kLinkScale:
      return ref.link_scale;
    case kDlsLambda:
      return ref.dls_lambda.value_or(kNoParameter);
    case kGpGain:
      return ref.gp_gain.value_or(kNoParameter);
    case kW0:
    case kGridAxes:
      break;
  }
  return ref.w0;
}

// Whether the point is on the axis at all: every point is on the grid axes
// and link_scale; only DLS (GP) points are on dls_lambda (gp_gain).
bool OnAxis(const PointRef& ref, Axis axis) {
  return !ParameterAxis(axis) || AxisIdentity(ref, axis) != kNoParameter;
}

// What the surface's x or y carries.
double AxisValue(const PointRef& ref, Axis axis) {
  return axis == kRobot ? ref.joints : AxisIdentity(ref, axis);
}

// Labels of the axis entries, which need to know every robot and resolver
// of the points to tell when a joints count or a kind is ambiguous.
class AxisLabeler {
 public:
  explicit AxisLabeler(const std::vector<StoredPoint>& points) {
    for (const StoredPoint& p : points) {
      robots_by_joints_[p.ref.joints].insert(p.ref.robot_index);
      resolvers_by_kind_[static_cast<int>(p.ref.resolver_kind)].insert(p.ref.resolver);
    }
  }
  // The same from the robots and resolvers a sweep's points take.
  explicit AxisLabeler(const SweepAxes& axes) {
    for (const auto& [robot, joints] : axes.robots) robots_by_joints_[joints].insert(robot);
    for (const auto& [resolver, kind] : axes.resolvers) {
      resolvers_by_kind_[static_cast<int>(kind)].insert(resolver);
    }
  }

  std::string Label(const PointRef& ref, Axis axis) const {
    switch (axis) {
      case kRobot: {
        std::string label = absl::StrCat(ref.joints);
        if (robots_by_joints_.at(ref.joints).size() > 1)
          absl::StrAppend(&label, "#", ref.robot_index);
        return label;
      }
      case kResolver: {
        std::string label(engine::ResolverName(ref.resolver_kind));
        if (resolvers_by_kind_.at(static_cast<int>(ref.resolver_kind)).size() > 1) {
          absl::StrAppend(&label, "#", ref.resolver);
        }
        return label;
      }
      default:
        if (!OnAxis(ref, axis)) return "none";
        return FormatNumber(AxisIdentity(ref, axis));
    }
  }

 private:
  std::map<int, std::set<int>> robots_by_joints_;
  std::map<int, std::set<int>> resolvers_by_kind_;
};

// The coordinates of a point, for messages.
std::string Describe(const PointRef& ref, const AxisLabeler& labeler) {
  std::string out = absl::StrCat("point #", ref.index, " (");
  for (int a = 0; a < kGridAxes; ++a) {
    const Axis axis = static_cast<Axis>(a);
    // The optional axes only where the point is off their default.
    if (axis == kLinkScale && ref.link_scale == 1) continue;
    if (!OnAxis(ref, axis)) continue;
    absl::StrAppend(&out, a == 0 ? "" : ", ", kAxisNames[a], "=", labeler.Label(ref, axis));
  }
  absl::StrAppend(&out, ")");
  return out;
}

// ---------------------------------------------------------------- filters

struct Filter {
  Axis axis = kR;
  std::optional<int> index;                  // robot, resolver: "#k"
  std::optional<engine::ResolverKind> kind;  // resolver: a name
  double value = 0;                          // robot (joints), r, rho, w0
  std::string text;                          // as given
};

absl::StatusOr<Filter> ParseFilter(absl::string_view axis_name, absl::string_view text) {
  const std::optional<Axis> axis = FindAxis(axis_name);
  if (!axis) {
    return absl::InvalidArgumentError(
        absl::StrCat("unknown filter axis \"", axis_name, "\"; the axes are ", KnownAxes(false)));
  }
  Filter filter;
  filter.axis = *axis;
  filter.text = std::string(text);
  if ((*axis == kRobot || *axis == kResolver) && absl::StartsWith(text, "#")) {
    int index = -1;
    if (!absl::SimpleAtoi(text.substr(1), &index) || index < 0) {
      return absl::InvalidArgumentError(absl::StrCat("filter ", axis_name, "=", text,
                                                     ": \"#\" must be followed by an index >= 0"));
    }
    filter.index = index;
    return filter;
  }
  if (*axis == kResolver) {
    absl::StatusOr<engine::ResolverKind> kind = engine::ParseResolver(text);
    if (!kind.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "filter resolver=", text, ": not a resolver name (clp, olp, dls, gp) or #index"));
    }
    filter.kind = *kind;
    return filter;
  }
  if (!absl::SimpleAtod(text, &filter.value) || !std::isfinite(filter.value)) {
    return absl::InvalidArgumentError(absl::StrCat("filter ", axis_name, "=", text,
                                                   ": not a finite number",
                                                   *axis == kRobot ? " of joints or #index" : ""));
  }
  return filter;
}

bool Matches(const Filter& filter, const PointRef& ref) {
  if (filter.index) {
    return AxisIdentity(ref, filter.axis) == *filter.index;
  }
  if (filter.kind) return ref.resolver_kind == *filter.kind;
  // A point off a parameter axis matches no value (its identity, -inf,
  // would be "near" any number by a relative tolerance).
  if (!OnAxis(ref, filter.axis)) return false;
  return NearlyEqual(AxisValue(ref, filter.axis), filter.value);
}

// The labels the points take on an axis, ordered by identity.
std::string AvailableValues(const std::vector<const StoredPoint*>& points, Axis axis,
                            const AxisLabeler& labeler) {
  std::map<double, std::string> labels;
  for (const StoredPoint* p : points) {
    labels.emplace(AxisIdentity(p->ref, axis), labeler.Label(p->ref, axis));
  }
  std::vector<std::string> out;
  for (auto& [identity, label] : labels) out.push_back(std::move(label));
  return absl::StrJoin(out, ", ");
}

// ---------------------------------------------------------------- metrics

double RegimeValue(engine::Regime regime) {
  switch (regime) {
    case engine::Regime::kPeriodic:
      return 0;
    case engine::Regime::kUnsettled:
      return 1;
    case engine::Regime::kChaotic:
      return 2;
  }
  return 1;
}

// The largest exponent of a spectrum (per step) and its block spread; the
// QR's order is descending only for windows long enough, so it is looked for.
std::pair<double, double> LargestExponent(const engine::LyapunovResult& l) {
  const std::vector<double>& e = l.spectrum.exponents;
  size_t best = 0;
  for (size_t j = 1; j < e.size(); ++j) {
    if (e[j] > e[best]) best = j;
  }
  if (e.empty()) return {std::nan(""), std::nan("")};
  return {e[best], best < l.spectrum.block_std.size() ? l.spectrum.block_std[best] : std::nan("")};
}

using PointGetter = std::optional<double> (*)(const engine::PointResult&);
using JointGetter = std::optional<double> (*)(const engine::JointMetrics&);

struct Metric {
  absl::string_view name;
  PointGetter point = nullptr;  // per point
  JointGetter joint = nullptr;  // per joint
  bool spectrum = false;        // per joint, over w/w0
};

constexpr Metric kMetrics[] =
    {
        {.name = "dim_c",
         .joint = [](const engine::JointMetrics& m) -> std::optional<double> {
           if (!m.dim_c) return std::nullopt;
           return m.dim_c->dim;
         }},
        {.name = "dim_c_r2",
         .joint = [](const engine::JointMetrics& m) -> std::optional<double> {
           if (!m.dim_c) return std::nullopt;
           return m.dim_c->r2;
         }},
        {.name = "dim_c_stderr",
         .joint = [](const engine::JointMetrics& m) -> std::optional<double> {
           if (!m.dim_c) return std::nullopt;
           return m.dim_c->stderr_dim;
         }},
        {.name = "dim_l",
         .point = [](const engine::PointResult& r) -> std::optional<double> { return r.dim_l; }},
        {.name = "dim_l_min",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           if (!r.dim_l_blocks) return std::nullopt;
           return r.dim_l_blocks->min;
         }},
        {.name = "dim_l_max",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           if (!r.dim_l_blocks) return std::nullopt;
           return r.dim_l_blocks->max;
         }},
        {.name = "dim_l_std",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           if (!r.dim_l_blocks) return std::nullopt;
           return r.dim_l_blocks->std;
         }},
        // The regime as a number ordered from repeating to wandering, so that a
        // map of it reads as one (and refine can bisect on it).
        {.name = "regime",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           return RegimeValue(r.regime);
         }},
        {.name = "settled",
         .point = [](const engine::PointResult& r) -> std::optional<double> { return r.settled; }},
        {.name = "transient_cycles",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           return r.transient_cycles;
         }},
        {.name = "settle_step",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           return r.settle_step;
         }},
        {.name = "lambda1",
         .point = [](const engine::PointResult& r) -> std::optional<double> { return r.lambda1; }},
        {.name = "lambda2",
         .point = [](const engine::PointResult& r) -> std::optional<double> { return r.lambda2; }},
        {.name = "drift",
         .joint = [](const engine::JointMetrics& m) -> std::optional<double> { return m.drift; }},
        {.name = "drift_norm",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           return r.drift_norm;
         }},
        {.name = "dc",
         .joint = [](const engine::JointMetrics& m) -> std::optional<double> { return m.dc; }},
        {.name = "tracking_error_max",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           return r.tracking_error_max;
         }},
        {.name = "mu_min",
         .point = [](const engine::PointResult& r) -> std::optional<double> { return r.mu_min; }},
        {.name = "mu_mean",
         .point = [](const engine::PointResult& r) -> std::optional<double> { return r.mu_mean; }},
        {.name = "mu_max",
         .point = [](const engine::PointResult& r) -> std::optional<double> { return r.mu_max; }},
        // LYAPUNOV (absent when the point did not ask for it): the largest
        // exponent per second (1/s) and per cycle, its spread over the blocks
        // (1/s), the sum per second, and the Kaplan-Yorke dimension.
        {.name = "lyap_max",
         .point = [](
                      const engine::PointResult& r) -> std::
                                                        optional<double> {
                                                          if (!r.lyapunov) return std::nullopt;
                                                          return r.lyapunov->PerSecond(
                                                              LargestExponent(*r.lyapunov).first);
                                                        }},
        {.name = "lyap_max_cycle",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           if (!r.lyapunov) return std::nullopt;
           return r.lyapunov->PerCycle(LargestExponent(*r.lyapunov).first);
         }},
        {.name = "lyap_max_std",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           if (!r.lyapunov) return std::nullopt;
           return r.lyapunov->PerSecond(LargestExponent(*r.lyapunov).second);
         }},
        {.name = "lyap_sum",
         .point = [](const engine::PointResult& r) -> std::
                                                       optional<double> {
                                                         if (!r.lyapunov) return std::nullopt;
                                                         double sum = 0;
                                                         for (double v :
                                                              r.lyapunov->spectrum.exponents)
                                                           sum += v;
                                                         return r.lyapunov->PerSecond(sum);
                                                       }},
        {.name = "kaplan_yorke",
         .point = [](const engine::PointResult& r) -> std::optional<double> {
           if (!r.lyapunov) return std::nullopt;
           return r.lyapunov->spectrum.kaplan_yorke;
         }},
        {.name = "spectrum", .spectrum = true},
};

const Metric* FindMetric(absl::string_view name) {
  for (const Metric& m : kMetrics) {
    if (m.name == name) return &m;
  }
  return nullptr;
}

std::string KnownMetrics() {
  return absl::StrJoin(SurfaceMetrics(), ", ",
                       [](std::string* out, const SurfaceMetric& m) { out->append(m.name); });
}

const engine::PointResult* OkResult(const StoredPoint& p) {
  if (!p.result || p.result->status != engine::PointStatus::kOk) return nullptr;
  return &*p.result;
}

// The point's value of a scalar metric, or nullopt for a hole.
std::optional<double> ScalarValue(const Metric& metric, const StoredPoint& p, int joint0) {
  const engine::PointResult* result = OkResult(p);
  if (result == nullptr) return std::nullopt;
  std::optional<double> value;
  if (metric.point != nullptr) {
    value = metric.point(*result);
  } else if (joint0 < static_cast<int>(result->joints.size())) {
    value = metric.joint(result->joints[joint0]);
  }
  if (value && !std::isfinite(*value)) return std::nullopt;
  return value;
}

// The point's spectrum of the joint, or null for a hole.
const engine::Spectrum* SpectrumOf(const StoredPoint& p, int joint0) {
  const engine::PointResult* result = OkResult(p);
  if (result == nullptr || joint0 >= static_cast<int>(result->joints.size())) return nullptr;
  const std::optional<engine::Spectrum>& spectrum = result->joints[joint0].spectrum;
  if (!spectrum || spectrum->ratio.size() != spectrum->magnitude.size()) return nullptr;
  return &*spectrum;
}

// ---------------------------------------------------------------- series

// Sorted unique values of the points on the axis.
std::vector<double> AxisValues(const std::vector<const StoredPoint*>& points, Axis axis) {
  std::vector<double> values;
  for (const StoredPoint* p : points) values.push_back(AxisValue(p->ref, axis));
  std::sort(values.begin(), values.end());
  values.erase(std::unique(values.begin(), values.end()), values.end());
  return values;
}

int IndexOf(const std::vector<double>& sorted, double value) {
  return static_cast<int>(std::lower_bound(sorted.begin(), sorted.end(), value) - sorted.begin());
}

absl::Status CellCollision(const StoredPoint& a, const StoredPoint& b, const AxisLabeler& labeler) {
  std::string hint = "they are duplicates";
  for (int axis = 0; axis < kGridAxes; ++axis) {
    if (AxisIdentity(a.ref, static_cast<Axis>(axis)) !=
        AxisIdentity(b.ref, static_cast<Axis>(axis))) {
      hint = absl::StrCat("filter on ", kAxisNames[axis]);
      if (axis == kRobot) absl::StrAppend(&hint, " by index (robot=#", b.ref.robot_index, ")");
      break;
    }
  }
  return absl::FailedPreconditionError(absl::StrCat(Describe(a.ref, labeler), " and ",
                                                    Describe(b.ref, labeler),
                                                    " fall in the same cell: ", hint));
}

struct SurfaceAxes {
  std::optional<Axis> grid_x, grid_y;  // grid axes used as x and y
  bool frequency_x = false;            // spectrum: w_over_w0 is x (else y)
};

// One series of a scalar metric over grid_x (and grid_y).
absl::Status FillScalarSeries(const std::vector<const StoredPoint*>& points,
                              const SurfaceAxes& axes, const Metric& metric, int joint0,
                              const AxisLabeler& labeler, v1::Series* series,
                              std::vector<int64_t>* cell_points) {
  const std::vector<double> xs = AxisValues(points, *axes.grid_x);
  std::vector<double> ys;
  if (axes.grid_y) ys = AxisValues(points, *axes.grid_y);
  const size_t nx = xs.size();
  const size_t cells = nx * std::max<size_t>(1, ys.size());
  std::vector<const StoredPoint*> occupant(cells, nullptr);
  series->mutable_x()->Assign(xs.begin(), xs.end());
  series->mutable_y()->Assign(ys.begin(), ys.end());
  series->mutable_values()->Resize(static_cast<int>(cells), kNaN);
  series->mutable_done()->Resize(static_cast<int>(cells), false);
  series->mutable_present()->Resize(static_cast<int>(cells), false);
  for (const StoredPoint* p : points) {
    const int ix = IndexOf(xs, AxisValue(p->ref, *axes.grid_x));
    const int iy = axes.grid_y ? IndexOf(ys, AxisValue(p->ref, *axes.grid_y)) : 0;
    const size_t cell = static_cast<size_t>(iy) * nx + ix;
    if (occupant[cell] != nullptr) return CellCollision(*occupant[cell], *p, labeler);
    occupant[cell] = p;
    series->set_present(static_cast<int>(cell), true);
    if (std::optional<double> value = ScalarValue(metric, *p, joint0)) {
      series->set_values(static_cast<int>(cell), *value);
      series->set_done(static_cast<int>(cell), true);
    }
  }
  if (cell_points != nullptr) {
    cell_points->assign(cells, -1);
    for (size_t c = 0; c < cells; ++c) {
      if (occupant[c] != nullptr) (*cell_points)[c] = occupant[c]->ref.index;
    }
  }
  return absl::OkStatus();
}

bool SameGrid(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (!NearlyEqual(a[i], b[i])) return false;
  }
  return true;
}

// One series of the spectrum: w/w0 against the grid axis (or alone).
absl::Status FillSpectrumSeries(const std::vector<const StoredPoint*>& points,
                                const SurfaceAxes& axes, int joint0, const AxisLabeler& labeler,
                                v1::Series* series, std::vector<int64_t>* cell_points) {
  const std::optional<Axis> grid = axes.frequency_x ? axes.grid_y : axes.grid_x;
  const std::vector<double> grid_values =
      grid ? AxisValues(points, *grid) : std::vector<double>{0.0};

  const StoredPoint* grid_owner = nullptr;
  const std::vector<double>* ratio = nullptr;
  for (const StoredPoint* p : points) {
    const engine::Spectrum* spectrum = SpectrumOf(*p, joint0);
    if (spectrum == nullptr) continue;
    if (ratio == nullptr) {
      grid_owner = p;
      ratio = &spectrum->ratio;
    } else if (!SameGrid(*ratio, spectrum->ratio)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the w/w0 grids of the spectra of ", Describe(grid_owner->ref, labeler), " and ",
          Describe(p->ref, labeler),
          " differ (their dt, cycles or spectrum options differ); filter or split the axes so "
          "that the points of one series share one grid"));
    }
  }
  const std::vector<double> frequencies = ratio != nullptr ? *ratio : std::vector<double>{};
  const size_t ng = grid_values.size();
  const size_t nf = frequencies.size();

  // cell(ig, k): the layout values[iy * nx + ix] with the frequency on x or y.
  const auto cell = [&](size_t ig, size_t k) {
    return axes.frequency_x ? ig * nf + k : k * ng + ig;
  };
  if (axes.frequency_x) {
    series->mutable_x()->Assign(frequencies.begin(), frequencies.end());
    if (grid) series->mutable_y()->Assign(grid_values.begin(), grid_values.end());
  } else {
    series->mutable_x()->Assign(grid_values.begin(), grid_values.end());
    series->mutable_y()->Assign(frequencies.begin(), frequencies.end());
  }
  const size_t cells = ng * nf;
  series->mutable_values()->Resize(static_cast<int>(cells), kNaN);
  series->mutable_done()->Resize(static_cast<int>(cells), false);

  std::vector<const StoredPoint*> occupant(ng, nullptr);
  for (const StoredPoint* p : points) {
    const size_t ig = grid ? IndexOf(grid_values, AxisValue(p->ref, *grid)) : 0;
    if (occupant[ig] != nullptr) return CellCollision(*occupant[ig], *p, labeler);
    occupant[ig] = p;
    const engine::Spectrum* spectrum = SpectrumOf(*p, joint0);
    if (spectrum == nullptr) continue;
    for (size_t k = 0; k < nf; ++k) {
      const double magnitude = spectrum->magnitude[k];
      if (!std::isfinite(magnitude)) continue;
      series->set_values(static_cast<int>(cell(ig, k)), magnitude);
      series->set_done(static_cast<int>(cell(ig, k)), true);
    }
  }
  if (cell_points != nullptr) {
    cell_points->assign(cells, -1);
    for (size_t ig = 0; ig < ng; ++ig) {
      if (occupant[ig] == nullptr) continue;
      for (size_t k = 0; k < nf; ++k) (*cell_points)[cell(ig, k)] = occupant[ig]->ref.index;
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<SurfaceAxes> ParseAxes(const v1::GetSurfaceRequest& request, const Metric& metric) {
  const std::string& x = request.x_axis();
  const std::string& y = request.y_axis();
  if (x.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("x_axis is required; the axes are ", KnownAxes(true)));
  }
  if (x == y) {
    return absl::InvalidArgumentError(
        absl::StrCat("y_axis must differ from x_axis (both are \"", x, "\")"));
  }
  SurfaceAxes axes;
  bool frequency_y = false;
  const auto parse = [&](const std::string& name, absl::string_view field, bool* frequency,
                         std::optional<Axis>* grid) -> absl::Status {
    if (name.empty()) return absl::OkStatus();
    if (name == kFrequencyAxis) {
      *frequency = true;
      return absl::OkStatus();
    }
    *grid = FindAxis(name);
    if (!*grid) {
      return absl::InvalidArgumentError(
          absl::StrCat("unknown ", field, " \"", name, "\"; the axes are ", KnownAxes(true)));
    }
    return absl::OkStatus();
  };
  if (absl::Status s = parse(x, "x_axis", &axes.frequency_x, &axes.grid_x); !s.ok()) return s;
  if (absl::Status s = parse(y, "y_axis", &frequency_y, &axes.grid_y); !s.ok()) return s;
  const bool frequency = axes.frequency_x || frequency_y;
  if (metric.spectrum && !frequency) {
    return absl::InvalidArgumentError(
        "the spectrum is over w/w0: x_axis or y_axis must be w_over_w0");
  }
  if (!metric.spectrum && frequency) {
    return absl::InvalidArgumentError(
        absl::StrCat("w_over_w0 is an axis of the spectrum only, not of ", metric.name));
  }
  return axes;
}

// BuildSurface, labelled by the sweep's axes when given (else by the
// points').
absl::StatusOr<v1::Surface> BuildSurfaceLabelled(const std::vector<StoredPoint>& points,
                                                 const v1::GetSurfaceRequest& request,
                                                 std::vector<std::vector<int64_t>>* cell_points,
                                                 const SweepAxes* axes_of_sweep);

}  // namespace

absl::StatusOr<v1::Surface> BuildSurface(const std::vector<StoredPoint>& points,
                                         const v1::GetSurfaceRequest& request) {
  return BuildSurface(points, request, nullptr);
}

absl::StatusOr<v1::Surface> BuildSurface(const std::vector<StoredPoint>& points,
                                         const v1::GetSurfaceRequest& request,
                                         std::vector<std::vector<int64_t>>* cell_points) {
  return BuildSurfaceLabelled(points, request, cell_points, nullptr);
}

absl::StatusOr<v1::Surface> BuildSurface(const std::vector<StoredPoint>& points,
                                         const v1::GetSurfaceRequest& request,
                                         const SweepAxes& axes) {
  return BuildSurfaceLabelled(points, request, nullptr, &axes);
}

absl::StatusOr<v1::Surface> BuildSurface(const std::vector<StoredPoint>& points,
                                         const v1::GetSurfaceRequest& request,
                                         const SweepAxes& axes,
                                         std::vector<std::vector<int64_t>>* cell_points) {
  return BuildSurfaceLabelled(points, request, cell_points, &axes);
}

PointSelection SurfaceSelection(const v1::GetSurfaceRequest& request, const SweepAxes& axes) {
  PointSelection selection;
  for (const auto& [axis_name, text] : request.where()) {
    absl::StatusOr<Filter> filter = ParseFilter(axis_name, text);
    if (!filter.ok()) continue;  // BuildSurface reports it
    std::optional<std::vector<double>>* chosen = nullptr;
    const std::vector<double>* all = nullptr;
    switch (filter->axis) {
      case kR:
        chosen = &selection.r, all = &axes.r;
        break;
      case kRho:
        chosen = &selection.rho, all = &axes.rho;
        break;
      case kW0:
        chosen = &selection.w0, all = &axes.w0;
        break;
      default:
        continue;
    }
    // What Matches keeps on these axes, where a point's value is its
    // identity.
    std::vector<double> kept;
    for (const double v : *all) {
      if (NearlyEqual(v, filter->value)) kept.push_back(v);
    }
    *chosen = std::move(kept);
  }
  return selection;
}

namespace {

absl::StatusOr<v1::Surface> BuildSurfaceLabelled(const std::vector<StoredPoint>& points,
                                                 const v1::GetSurfaceRequest& request,
                                                 std::vector<std::vector<int64_t>>* cell_points,
                                                 const SweepAxes* axes_of_sweep) {
  if (cell_points != nullptr) cell_points->clear();
  // Names are matched against short lists and echoed in errors: anything
  // longer than any of them is refused unread.
  constexpr size_t kMaxName = 64;
  for (const auto& [field, value] :
       {std::pair<const char*, const std::string&>{"metric", request.metric()},
        {"x_axis", request.x_axis()},
        {"y_axis", request.y_axis()}}) {
    if (absl::Status s = wire::CheckLength(field, value, kMaxName); !s.ok()) return s;
  }
  if (request.where_size() > 16) {
    return absl::InvalidArgumentError(
        absl::StrCat(request.where_size(), " filters; there are only a few axes to filter"));
  }
  for (const auto& [axis, value] : request.where()) {
    if (absl::Status s = wire::CheckLength("a filter's axis", axis, kMaxName); !s.ok()) return s;
    if (absl::Status s = wire::CheckLength("a filter's value", value, kMaxName); !s.ok()) return s;
  }
  const Metric* metric = FindMetric(request.metric());
  if (metric == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat("unknown metric \"", request.metric(),
                                                   "\"; the metrics are ", KnownMetrics()));
  }
  absl::StatusOr<SurfaceAxes> axes = ParseAxes(request, *metric);
  if (!axes.ok()) return axes.status();
  const int joint = request.joint() == 0 ? 1 : request.joint();
  if (joint < 1) {
    return absl::InvalidArgumentError(absl::StrCat("joint ", request.joint(), " is not >= 1"));
  }

  // Every filter is parsed before any is applied, so a malformed one is
  // reported whatever the data.
  std::map<std::string, std::string> where;
  for (const auto& [axis, value] : request.where()) where.emplace(axis, value);
  std::vector<Filter> filters;
  for (const auto& [axis, value] : where) {
    absl::StatusOr<Filter> filter = ParseFilter(axis, value);
    if (!filter.ok()) return filter.status();
    filters.push_back(*std::move(filter));
  }

  const AxisLabeler labeler =
      axes_of_sweep != nullptr ? AxisLabeler(*axes_of_sweep) : AxisLabeler(points);
  std::vector<const StoredPoint*> selected;
  for (const StoredPoint& p : points) selected.push_back(&p);
  for (const Filter& filter : filters) {
    std::vector<const StoredPoint*> kept;
    for (const StoredPoint* p : selected) {
      if (Matches(filter, p->ref)) kept.push_back(p);
    }
    if (kept.empty() && !selected.empty()) {
      return absl::NotFoundError(absl::StrCat("no point has ", kAxisNames[filter.axis], "=",
                                              filter.text, "; ", kAxisNames[filter.axis], " takes ",
                                              AvailableValues(selected, filter.axis, labeler)));
    }
    selected = std::move(kept);
  }

  const bool per_joint = metric->point == nullptr;
  if (per_joint) {
    for (const StoredPoint* p : selected) {
      if (joint > p->ref.joints) {
        return absl::InvalidArgumentError(
            absl::StrCat("joint ", joint, " exceeds the ", p->ref.joints, " joints of robot ",
                         labeler.Label(p->ref, kRobot), "; filter the robot axis (e.g. robot=#",
                         p->ref.robot_index, " for another robot)"));
      }
    }
  }

  // A surface over a resolver's parameter is over the points that have it.
  for (const std::optional<Axis>& axis : {axes->grid_x, axes->grid_y}) {
    if (!axis || !ParameterAxis(*axis)) continue;
    std::vector<const StoredPoint*> kept;
    for (const StoredPoint* p : selected) {
      if (OnAxis(p->ref, *axis)) kept.push_back(p);
    }
    if (kept.empty() && !selected.empty()) {
      return absl::NotFoundError(absl::StrCat("no point has a ", kAxisNames[*axis], " (only ",
                                              *axis == kDlsLambda ? "DLS" : "GP",
                                              " points stored by schema 4 on have one)"));
    }
    selected = std::move(kept);
  }

  // Axes other than x and y on which the points still differ split them.
  // The optional axes split only where one robot (link_scale) or one
  // resolver (its parameter) takes several values, that is where the sweep
  // has the axis: two resolvers of one kind apart are told by the resolver.
  std::vector<Axis> split;
  for (int a = 0; a < kGridAxes; ++a) {
    const Axis axis = static_cast<Axis>(a);
    if (axis == axes->grid_x || axis == axes->grid_y) continue;
    bool splits = false;
    if (axis >= kLinkScale) {
      std::map<int, std::set<double>> by_owner;
      for (const StoredPoint* p : selected) {
        const int owner = axis == kLinkScale ? p->ref.robot_index : p->ref.resolver;
        by_owner[owner].insert(AxisIdentity(p->ref, axis));
      }
      for (const auto& [owner, identities] : by_owner) splits |= identities.size() > 1;
    } else {
      std::set<double> identities;
      for (const StoredPoint* p : selected) identities.insert(AxisIdentity(p->ref, axis));
      splits = identities.size() > 1;
    }
    if (splits) split.push_back(axis);
  }
  std::map<std::vector<double>, std::vector<const StoredPoint*>> groups;
  for (const StoredPoint* p : selected) {
    std::vector<double> key;
    for (Axis axis : split) key.push_back(AxisIdentity(p->ref, axis));
    groups[key].push_back(p);
  }

  v1::Surface surface;
  surface.set_metric(request.metric());
  surface.set_x_axis(request.x_axis());
  surface.set_y_axis(request.y_axis());
  for (const auto& [key, group] : groups) {
    v1::Series* series = surface.add_series();
    auto& labels = *series->mutable_labels();
    for (Axis axis : split)
      labels[std::string(kAxisNames[axis])] = labeler.Label(group[0]->ref, axis);
    for (const std::optional<Axis>& axis : {axes->grid_x, axes->grid_y}) {
      if (axis != kResolver) continue;
      for (const StoredPoint* p : group) {
        labels[absl::StrCat("resolver.", p->ref.resolver)] =
            std::string(engine::ResolverName(p->ref.resolver_kind));
      }
    }
    std::vector<int64_t>* indexes = nullptr;
    if (cell_points != nullptr) indexes = &cell_points->emplace_back();
    const absl::Status status =
        metric->spectrum
            ? FillSpectrumSeries(group, *axes, joint - 1, labeler, series, indexes)
            : FillScalarSeries(group, *axes, *metric, joint - 1, labeler, series, indexes);
    if (!status.ok()) return status;
  }
  return surface;
}

}  // namespace

// ---------------------------------------------------------------- fit table

namespace {

void SetContext(const PointRef& ref, v1::FitRow* row) {
  auto& params = *row->mutable_params();
  params["robot_index"] = ref.robot_index;
  params["resolver_index"] = ref.resolver;
  params["w0"] = ref.w0;
  // The optional axes where the point is off their default.
  if (ref.link_scale != 1) params["link_scale"] = ref.link_scale;
  if (ref.dls_lambda) params["dls_lambda"] = *ref.dls_lambda;
  if (ref.gp_gain) params["gp_gain"] = *ref.gp_gain;
}

void AddFractionalRows(const StoredPoint& p, std::vector<v1::FitRow>* rows) {
  const engine::PointResult* result = OkResult(p);
  if (result == nullptr) return;
  for (size_t j = 0; j < result->joints.size(); ++j) {
    const std::optional<engine::JointResponse>& response = result->joints[j].response;
    if (!response) continue;
    v1::FitRow& row = rows->emplace_back();
    row.set_robot(p.ref.joints);
    row.set_joint(static_cast<int>(j) + 1);
    row.set_r(p.ref.r);
    row.set_rho(p.ref.rho);
    row.set_kind("fractional");
    SetContext(p.ref, &row);
    auto& params = *row.mutable_params();
    params["index"] = static_cast<double>(p.ref.index);
    if (response->fit) {
      params["k"] = response->fit->model.k;
      params["a"] = response->fit->model.a;
      params["b"] = response->fit->model.b;
      params["alpha"] = response->fit->model.alpha;
      params["rms_db"] = response->fit->rms_db;
    } else {
      row.set_error(response->fit_error.empty() ? "the fit was not run" : response->fit_error);
    }
  }
}

// The points of one robot, resolver and w0.
struct DcGroup {
  std::vector<const StoredPoint*> points;
};

// The samples of joint0 at the rho (or every rho), from the OK points, in
// the options' DC scale.
std::vector<engine::DcSample> DcSamples(const DcGroup& group, int joint0, std::optional<double> rho,
                                        const FitTableOptions& options) {
  std::vector<engine::DcSample> samples;
  for (const StoredPoint* p : group.points) {
    if (rho && p->ref.rho != *rho) continue;
    const engine::PointResult* result = OkResult(*p);
    if (result == nullptr || joint0 >= static_cast<int>(result->joints.size())) continue;
    double dc = result->joints[joint0].dc;
    if (options.dc_scale == engine::DcScale::kIntegral) {
      dc *= static_cast<double>(engine::SamplesForCycles(options.cycles, p->ref.w0, options.dt)) *
            options.dt;
    }
    if (!std::isfinite(dc) || dc <= 0) continue;
    samples.push_back({.r = p->ref.r, .rho = p->ref.rho, .dc = dc});
  }
  return samples;
}

v1::FitRow DcRow(const PointRef& ref, int joint0, std::optional<double> rho,
                 engine::DcScale dc_scale, const std::vector<engine::DcSample>& samples,
                 const absl::StatusOr<engine::DcLawFit>& fit) {
  v1::FitRow row;
  row.set_robot(ref.joints);
  row.set_joint(joint0 + 1);
  if (rho) row.set_rho(*rho);
  row.set_kind("dc_law");
  SetContext(ref, &row);
  auto& params = *row.mutable_params();
  params["points"] = static_cast<double>(samples.size());
  params["dc_integral"] = dc_scale == engine::DcScale::kIntegral;
  if (fit.ok()) {
    params["a"] = fit->model.a;
    params["b"] = fit->model.b;
    params["c"] = fit->model.c;
    params["d"] = fit->model.d;
    params["rms_ln"] = fit->rms_ln;
    params["points"] = fit->points;
  } else {
    row.set_error(std::string(fit.status().message()));
  }
  return row;
}

void AddDcRows(const DcGroup& group, const FitTableOptions& options,
               std::vector<v1::FitRow>* rows) {
  // The grid of the group, pending points included: it decides which rows
  // exist, the results only what they hold.
  std::map<double, std::set<double>> r_by_rho;
  std::set<double> all_r;
  for (const StoredPoint* p : group.points) {
    r_by_rho[p->ref.rho].insert(p->ref.r);
    all_r.insert(p->ref.r);
  }
  if (all_r.size() < 3 || r_by_rho.size() < 2) return;
  const PointRef& ref = group.points.front()->ref;
  for (int j = 0; j < ref.joints; ++j) {
    const std::vector<engine::DcSample> samples = DcSamples(group, j, std::nullopt, options);
    const absl::StatusOr<engine::DcLawFit> fit = engine::FitDcLaw(samples);
    rows->push_back(DcRow(ref, j, std::nullopt, options.dc_scale, samples, fit));
    for (const auto& [rho, rs] : r_by_rho) {
      if (rs.size() < 3) continue;
      const std::vector<engine::DcSample> slice = DcSamples(group, j, rho, options);
      const absl::StatusOr<engine::DcLawFit> slice_fit =
          fit.ok() ? engine::FitDcLaw(slice, fit->model.d)
                   : absl::StatusOr<engine::DcLawFit>(absl::FailedPreconditionError(
                         absl::StrCat("no all-rho fit to take d from: ", fit.status().message())));
      rows->push_back(DcRow(ref, j, rho, options.dc_scale, slice, slice_fit));
    }
  }
}

}  // namespace

absl::StatusOr<std::vector<v1::FitRow>> BuildFitTable(const std::vector<StoredPoint>& points,
                                                      const FitTableOptions& options) {
  std::vector<v1::FitRow> rows;
  for (const StoredPoint& p : points) AddFractionalRows(p, &rows);

  // A law is about one arm (its size too) under one resolver (its
  // parameter too) at one w0.
  std::map<std::tuple<int, double, int, double, double, double>, DcGroup> groups;
  for (const StoredPoint& p : points) {
    groups[{p.ref.robot_index, p.ref.link_scale, p.ref.resolver, AxisIdentity(p.ref, kDlsLambda),
            AxisIdentity(p.ref, kGpGain), p.ref.w0}]
        .points.push_back(&p);
  }
  for (const auto& [key, group] : groups) AddDcRows(group, options, &rows);
  return rows;
}

std::vector<SurfaceMetric> SurfaceMetrics() {
  std::vector<SurfaceMetric> out;
  for (const Metric& m : kMetrics) {
    out.push_back({std::string(m.name), m.joint != nullptr || m.spectrum, m.spectrum});
  }
  return out;
}

}  // namespace clpsweep::server
