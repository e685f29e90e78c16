#include "server/store_rows.h"

#include <bit>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace clpsweep::server {

namespace {

// Little-endian, whatever the host's order.
uint64_t ReadU64(const char* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= uint64_t{static_cast<unsigned char>(p[i])} << (8 * i);
  return v;
}

}  // namespace

std::string EncodeF64(absl::Span<const double> values) {
  std::string out;
  EncodeF64(values, &out);
  return out;
}

absl::string_view EncodeF64(absl::Span<const double> values, std::string* out) {
  const auto value = [](double v) { return v; };
  return EncodeEachF64(values, value, out);
}

std::string EncodeI64(absl::Span<const int64_t> values) {
  const auto value = [](int64_t v) { return v; };
  std::string out;
  EncodeEachI64(values, value, &out);
  return out;
}

absl::StatusOr<std::vector<double>> DecodeF64(absl::string_view bytes, absl::string_view column) {
  if (bytes.size() % 8 != 0) {
    return absl::DataLossError(absl::StrCat(column, ": ", bytes.size(), " bytes, not float64s"));
  }
  std::vector<double> out(bytes.size() / 8);
  for (size_t i = 0; i < out.size(); ++i) out[i] = std::bit_cast<double>(ReadU64(&bytes[8 * i]));
  return out;
}

absl::StatusOr<std::vector<int64_t>> DecodeI64(absl::string_view bytes, absl::string_view column) {
  if (bytes.size() % 8 != 0) {
    return absl::DataLossError(absl::StrCat(column, ": ", bytes.size(), " bytes, not int64s"));
  }
  std::vector<int64_t> out(bytes.size() / 8);
  for (size_t i = 0; i < out.size(); ++i) out[i] = static_cast<int64_t>(ReadU64(&bytes[8 * i]));
  return out;
}

absl::StatusOr<engine::PointStatus> ParsePointStatus(absl::string_view name) {
  for (engine::PointStatus s : {engine::PointStatus::kOk, engine::PointStatus::kSingular,
                                engine::PointStatus::kDiverged, engine::PointStatus::kFailed}) {
    if (engine::PointStatusName(s) == name) return s;
  }
  return absl::DataLossError(absl::StrCat("results.status: unknown status '", name, "'"));
}

bool IsKnownStatus(engine::PointStatus s) {
  switch (s) {
    case engine::PointStatus::kOk:
    case engine::PointStatus::kSingular:
    case engine::PointStatus::kDiverged:
    case engine::PointStatus::kFailed:
      return true;
    case engine::PointStatus::kUnreachable:  // a hole: in sweep_points, never a results row
      return false;
  }
  return false;
}

absl::Status ValidateResult(absl::string_view key, const engine::PointResult& r) {
  auto bad = [&](absl::string_view what) {
    return absl::InvalidArgumentError(absl::StrCat("result for point ", key, ": ", what));
  };
  if (!IsKnownStatus(r.status)) return bad("unknown status");
  const std::pair<const char*, double> scalars[] = {
      {"stop_time", r.stop_time},     {"tracking_error_max", r.tracking_error_max},
      {"mu_min", r.mu_min},           {"mu_mean", r.mu_mean},
      {"mu_max", r.mu_max},           {"drift_norm", r.drift_norm},
      {"lambda1", r.lambda1},         {"lambda2", r.lambda2},
      {"dim_l", r.dim_l.value_or(0)}, {"settle_step", r.settle_step.value_or(0)}};
  for (const auto& [name, v] : scalars) {
    if (std::isnan(v)) return bad(absl::StrCat(name, " is NaN"));
  }
  if (r.transient_cycles < 0) return bad("negative transient cycles");
  if (r.settled != (r.regime == engine::Regime::kPeriodic)) {
    return bad("settled must be exactly regime PERIODIC");
  }
  if (r.dim_l_blocks) {
    for (double v : {r.dim_l_blocks->min, r.dim_l_blocks->max, r.dim_l_blocks->std}) {
      if (std::isnan(v)) return bad("a dim_L spread is NaN");
    }
  }
  for (size_t i = 0; i < r.joints.size(); ++i) {
    const engine::JointMetrics& j = r.joints[i];
    std::vector<std::pair<const char*, double>> values = {{"drift", j.drift}, {"dc", j.dc}};
    if (j.dim_c) {
      values.push_back({"dim_c", j.dim_c->dim});
      values.push_back({"dim_c r2", j.dim_c->r2});
      values.push_back({"dim_c stderr", j.dim_c->stderr_dim.value_or(0)});
    }
    if (j.spectrum) {
      values.push_back({"spectrum dc", j.spectrum->dc});
      if (j.spectrum->ratio.size() != j.spectrum->magnitude.size()) {
        return bad(absl::StrCat("joint ", i, ": spectrum ratio and magnitude differ in length"));
      }
    }
    if (j.phase_plane && j.phase_plane->q.size() != j.phase_plane->qd.size()) {
      return bad(absl::StrCat("joint ", i, ": phase plane q and qd differ in length"));
    }
    if (j.response && j.response->fit) {
      const engine::FractionalFit& f = *j.response->fit;
      values.push_back({"fit k", f.model.k});
      values.push_back({"fit a", f.model.a});
      values.push_back({"fit b", f.model.b});
      values.push_back({"fit alpha", f.model.alpha});
      values.push_back({"fit rms_db", f.rms_db});
    }
    for (const auto& [name, v] : values) {
      if (std::isnan(v)) return bad(absl::StrCat("joint ", i, ": ", name, " is NaN"));
    }
  }
  return absl::OkStatus();
}

// The columns of a point and its result, read by ReadPointRef and
// ReadResultRow (the positions they rely on follow it); the joints come from kSelectJoints*.
#define CLPSWEEP_POINT_COLUMNS                                                                \
  "sp.idx, sp.robot, sp.resolver, sp.joints, sp.resolver_kind, sp.r, sp.rho, sp.w0, "         \
  "sp.point_key, r.status, r.error, r.stop_time, r.tracking_error_max, r.mu_min, r.mu_mean, " \
  "r.mu_max, r.drift_norm, r.drift_cycles, r.lambda1, r.lambda2, r.dim_l, r.dim_l_reason, "   \
  "r.joints, r.q0, r.transient_cycles, r.settled, r.regime, r.settle_step, r.dim_l_min, "     \
  "r.dim_l_max, r.dim_l_std, r.dim_l_blocks, r.settle_steps, sp.unreachable, sp.link_scale, " \
  "sp.dls_lambda, sp.gp_gain, sp.point_id"
// Positions in CLPSWEEP_POINT_COLUMNS (kPointAxesColumn, in the header, is
// the third).
constexpr int kResultColumn = 9;        // r.status, the first of the result's
constexpr int kUnreachableColumn = 33;  // sp.unreachable
constexpr int kPointIdColumn = 37;      // sp.point_id
#define CLPSWEEP_JOINT_SCALARS                                                            \
  "joint, drift, dc, dim_c, dim_c_r2, has_spectrum, spectrum_dc, has_phase_plane, "       \
  "has_response, fit_k, fit_a, fit_b, fit_alpha, fit_rms_db, fit_error, box_j, box_eps, " \
  "box_counts, dim_c_stderr"

const char kSelectSweepPoints[] =
    "SELECT " CLPSWEEP_POINT_COLUMNS
    " FROM sweep_points sp LEFT JOIN results r ON r.point_id = sp.point_id"
    " WHERE sp.sweep_id = ?1 ORDER BY sp.idx";
const char kSelectSweepPointsPage[] =
    "SELECT " CLPSWEEP_POINT_COLUMNS
    " FROM sweep_points sp LEFT JOIN results r ON r.point_id = sp.point_id"
    " WHERE sp.sweep_id = ?1 AND sp.idx > ?2 ORDER BY sp.idx LIMIT ?3";
const char kSelectSweepPointsByPlace[] =
    "SELECT " CLPSWEEP_POINT_COLUMNS
    " FROM sweep_points sp INDEXED BY sweep_points_by_place"
    " LEFT JOIN results r ON r.point_id = sp.point_id WHERE sp.sweep_id = ?1";
const char kSelectSweepPoint[] =
    "SELECT " CLPSWEEP_POINT_COLUMNS
    " FROM sweep_points sp LEFT JOIN results r ON r.point_id = sp.point_id"
    " WHERE sp.sweep_id = ?1 AND sp.idx = ?2";
const char kSelectJointsWithArrays[] =
    "SELECT " CLPSWEEP_JOINT_SCALARS
    ", spectrum_ratio, spectrum_magnitude, phase_q, phase_qd, response_w, response_re,"
    " response_im, response_bins FROM result_joints WHERE point_id = ?1 ORDER BY joint";
const char kSelectJointsScalars[] =
    "SELECT " CLPSWEEP_JOINT_SCALARS " FROM result_joints WHERE point_id = ?1 ORDER BY joint";
#undef CLPSWEEP_POINT_COLUMNS
#undef CLPSWEEP_JOINT_SCALARS

absl::StatusOr<PointRef> ReadPointRef(const Statement& s, int axes_column) {
  PointRef ref;
  ref.index = s.Int(0);
  ref.robot_index = static_cast<int>(s.Int(1));
  ref.resolver = static_cast<int>(s.Int(2));
  ref.joints = static_cast<int>(s.Int(3));
  absl::StatusOr<engine::ResolverKind> kind = engine::ParseResolver(s.Text(4));
  if (!kind.ok())
    return absl::DataLossError(absl::StrCat("sweep_points: ", kind.status().message()));
  ref.resolver_kind = *kind;
  ref.r = s.Real(5);
  ref.rho = s.Real(6);
  ref.w0 = s.Real(7);
  ref.key = s.Text(8);
  ref.link_scale = s.Real(axes_column);
  if (!s.IsNull(axes_column + 1)) ref.dls_lambda = s.Real(axes_column + 1);
  if (!s.IsNull(axes_column + 2)) ref.gp_gain = s.Real(axes_column + 2);
  return ref;
}

absl::StatusOr<engine::JointMetrics> ReadJoint(const Statement& s, bool with_arrays) {
  engine::JointMetrics j;
  j.drift = s.Real(1);
  j.dc = s.Real(2);
  if (!s.IsNull(3)) {
    engine::BoxDimension d;
    d.dim = s.Real(3);
    d.r2 = s.Real(4);
    d.stderr_dim = s.OptReal(18);
    CLPSWEEP_ASSIGN_OR_RETURN(std::vector<int64_t> level, DecodeI64(s.Bytes(15), "box_j"));
    CLPSWEEP_ASSIGN_OR_RETURN(std::vector<double> eps, DecodeF64(s.Bytes(16), "box_eps"));
    CLPSWEEP_ASSIGN_OR_RETURN(std::vector<int64_t> count, DecodeI64(s.Bytes(17), "box_counts"));
    if (eps.size() != level.size() || count.size() != level.size()) {
      return absl::DataLossError("result_joints: box_j, box_eps and box_counts differ in length");
    }
    d.counts.resize(level.size());
    for (size_t i = 0; i < level.size(); ++i) {
      d.counts[i] = {static_cast<int>(level[i]), eps[i], count[i]};
    }
    j.dim_c = std::move(d);
  }
  if (s.Int(5) != 0) {
    engine::Spectrum sp;
    sp.dc = s.Real(6);
    if (with_arrays) {
      CLPSWEEP_ASSIGN_OR_RETURN(sp.ratio, DecodeF64(s.Bytes(19), "spectrum_ratio"));
      CLPSWEEP_ASSIGN_OR_RETURN(sp.magnitude, DecodeF64(s.Bytes(20), "spectrum_magnitude"));
    }
    j.spectrum = std::move(sp);
  }
  if (s.Int(7) != 0) {
    engine::PhasePlane pp;
    if (with_arrays) {
      CLPSWEEP_ASSIGN_OR_RETURN(pp.q, DecodeF64(s.Bytes(21), "phase_q"));
      CLPSWEEP_ASSIGN_OR_RETURN(pp.qd, DecodeF64(s.Bytes(22), "phase_qd"));
    }
    j.phase_plane = std::move(pp);
  }
  if (s.Int(8) != 0) {
    engine::JointResponse response;
    response.fit_error = s.Text(14);
    if (!s.IsNull(9)) {
      engine::FractionalFit fit;
      fit.model.k = s.Real(9);
      fit.model.a = s.Real(10);
      fit.model.b = s.Real(11);
      fit.model.alpha = s.Real(12);
      fit.rms_db = s.Real(13);
      response.fit = fit;
    }
    if (with_arrays) {
      CLPSWEEP_ASSIGN_OR_RETURN(std::vector<double> w, DecodeF64(s.Bytes(23), "response_w"));
      CLPSWEEP_ASSIGN_OR_RETURN(std::vector<double> re, DecodeF64(s.Bytes(24), "response_re"));
      CLPSWEEP_ASSIGN_OR_RETURN(std::vector<double> im, DecodeF64(s.Bytes(25), "response_im"));
      CLPSWEEP_ASSIGN_OR_RETURN(std::vector<int64_t> bins, DecodeI64(s.Bytes(26), "response_bins"));
      if (re.size() != w.size() || im.size() != w.size() || bins.size() != w.size()) {
        return absl::DataLossError("result_joints: response arrays differ in length");
      }
      response.bands.resize(w.size());
      for (size_t i = 0; i < w.size(); ++i) {
        response.bands[i] = {w[i], {re[i], im[i]}, static_cast<int>(bins[i])};
      }
    }
    j.response = std::move(response);
  }
  return j;
}

bool RowHasResult(const Statement& s) { return !s.IsNull(kResultColumn); }

int64_t RowPointId(const Statement& s) { return s.Int(kPointIdColumn); }

std::string RowUnreachable(const Statement& s) { return s.Text(kUnreachableColumn); }

absl::StatusOr<ResultRow> ReadResultRow(const Statement& s, bool with_arrays) {
  const int c = kResultColumn;
  ResultRow row;
  engine::PointResult& r = row.result;
  CLPSWEEP_ASSIGN_OR_RETURN(r.status, ParsePointStatus(s.Text(c)));
  r.error = s.Text(c + 1);
  r.stop_time = s.Real(c + 2);
  r.tracking_error_max = s.Real(c + 3);
  r.mu_min = s.Real(c + 4);
  r.mu_mean = s.Real(c + 5);
  r.mu_max = s.Real(c + 6);
  r.drift_norm = s.Real(c + 7);
  r.drift_cycles = static_cast<int>(s.Int(c + 8));
  r.lambda1 = s.Real(c + 9);
  r.lambda2 = s.Real(c + 10);
  r.dim_l = s.OptReal(c + 11);
  r.dim_l_reason = s.Text(c + 12);
  row.joints = s.Int(c + 13);
  CLPSWEEP_ASSIGN_OR_RETURN(r.q0, DecodeF64(s.Bytes(c + 14), "results.q0"));
  r.transient_cycles = static_cast<int>(s.Int(c + 15));
  r.settled = s.Int(c + 16) != 0;
  absl::StatusOr<engine::Regime> regime = engine::ParseRegime(s.Text(c + 17));
  if (!regime.ok())
    return absl::DataLossError(absl::StrCat("results: ", regime.status().message()));
  r.regime = *regime;
  r.settle_step = s.OptReal(c + 18);
  if (!s.IsNull(c + 22)) {
    engine::BlockSpread blocks;
    blocks.min = s.Real(c + 19);
    blocks.max = s.Real(c + 20);
    blocks.std = s.Real(c + 21);
    CLPSWEEP_ASSIGN_OR_RETURN(blocks.values, DecodeF64(s.Bytes(c + 22), "results.dim_l_blocks"));
    r.dim_l_blocks = std::move(blocks);
  }
  if (with_arrays) {
    CLPSWEEP_ASSIGN_OR_RETURN(r.settle_steps, DecodeF64(s.Bytes(c + 23), "results.settle_steps"));
  }
  return row;
}

int64_t ArrayBytes(const engine::PointResult& r) {
  int64_t values = static_cast<int64_t>(r.q0.size());
  for (const engine::JointMetrics& j : r.joints) {
    if (j.dim_c) values += 3 * static_cast<int64_t>(j.dim_c->counts.size());
    if (j.spectrum) values += 2 * static_cast<int64_t>(j.spectrum->ratio.size());
    if (j.phase_plane) values += 2 * static_cast<int64_t>(j.phase_plane->q.size());
    if (j.response) values += 4 * static_cast<int64_t>(j.response->bands.size());
  }
  return 8 * values;
}

}  // namespace clpsweep::server
