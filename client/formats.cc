#include "client/formats.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/csv.h"
#include "client/progress.h"
#include "client/result_json.h"
#include "common/number.h"
#include "engine/simulate.h"
#include "proto/convert.h"

namespace clpsweep::client {
namespace {

std::string Number(double v) { return std::isfinite(v) ? RoundTrip(v) : std::string(); }

std::string PointStatusName(v1::PointStatus status) {
  return v1::PointStatus_Name(status).substr(std::string("POINT_STATUS_").size());
}

// The engine's name of a point's resolver ("clp"); empty for a value this
// build does not know.
std::string ResolverField(v1::Resolver r) {
  absl::StatusOr<engine::ResolverKind> kind = wire::ResolverFromProto(r);
  return kind.ok() ? std::string(engine::ResolverName(*kind)) : std::string();
}

}  // namespace

std::string StateName(v1::SweepState state) {
  std::string name = v1::SweepState_Name(state);
  return name.substr(std::string("SWEEP_STATE_").size());
}

bool Final(v1::SweepState state) {
  return state == v1::SWEEP_STATE_DONE || state == v1::SWEEP_STATE_CANCELLED ||
         state == v1::SWEEP_STATE_FAILED;
}

nlohmann::json StatusJson(const v1::SweepStatus& s) {
  return {{"sweep_id", s.sweep_id()},           {"name", s.name()},
          {"state", StateName(s.state())},      {"points_total", s.points_total()},
          {"points_done", s.points_done()},     {"points_failed", s.points_failed()},
          {"points_ok", CountsOf(s).ok},        {"points_singular", s.points_singular()},
          {"points_diverged", s.points_diverged()},
          {"points_unreachable", s.points_unreachable()},
          {"points_cached", s.points_cached()}, {"points_to_write", s.points_to_write()},
          {"jobs_total", s.jobs_total()},
          {"jobs_done", s.jobs_done()},         {"jobs_cancelled", s.jobs_cancelled()},
          {"created_at", s.created_at()},       {"updated_at", s.updated_at()}};
}

// One row per point; the axis columns, status, then the metrics with one
// column per joint up to the largest robot of the sweep.
std::string ExportCsv(const std::vector<ExportedPoint>& points) {
  int joints = 0;
  for (const ExportedPoint& p : points) joints = std::max(joints, p.first.robot());
  std::vector<std::string> header = {"index", "robot", "resolver", "r", "rho", "w0", "status"};
  for (const char* metric : {"dim_c", "dim_c_stderr", "dc", "drift"}) {
    for (int j = 1; j <= joints; ++j) header.push_back(absl::StrCat(metric, "_", j));
  }
  for (const char* metric : {"dim_l", "dim_l_min", "dim_l_max", "dim_l_std", "lambda1", "lambda2",
                             "drift_norm", "tracking_error_max", "mu_min", "mu_mean", "mu_max",
                             "regime", "settled", "transient_cycles", "settle_step", "error"}) {
    header.push_back(metric);
  }
  // LYAPUNOV's columns, last and only when a point has it, so that other
  // exports keep their columns: the exponents per second, their spreads per
  // second, the Kaplan-Yorke dimension.
  const bool lyapunov = std::any_of(points.begin(), points.end(), [](const ExportedPoint& p) {
    return p.second.has_lyapunov();
  });
  if (lyapunov) {
    for (const char* metric : {"lyap", "lyap_std"}) {
      for (int j = 1; j <= joints; ++j) header.push_back(absl::StrCat(metric, "_", j));
    }
    header.push_back("kaplan_yorke");
  }
  // The optional axes' columns, last and each only when a point has a value
  // on it (link_scale off 1, a DLS point's lambda, a GP point's gain).
  bool has_axis[3] = {false, false, false};
  for (const ExportedPoint& p : points) {
    has_axis[0] |= p.first.has_link_scale();
    has_axis[1] |= p.first.has_dls_lambda();
    has_axis[2] |= p.first.has_gp_gain();
  }
  const char* axis_names[] = {"link_scale", "dls_lambda", "gp_gain"};
  for (int a = 0; a < 3; ++a) {
    if (has_axis[a]) header.push_back(axis_names[a]);
  }
  std::string csv = CsvRow(header);
  for (const ExportedPoint& p : points) {
    const v1::PointResult& r = p.second;
    const bool ok = r.status() == v1::POINT_STATUS_OK;
    std::vector<std::string> row = {absl::StrCat(p.first.index()),
                                    absl::StrCat(p.first.robot()),
                                    ResolverField(p.first.resolver()),
                                    Number(p.first.r()),
                                    Number(p.first.rho()),
                                    Number(p.first.w0()),
                                    PointStatusName(r.status())};
    for (int metric = 0; metric < 4; ++metric) {
      for (int j = 0; j < joints; ++j) {
        if (!ok || j >= r.joints_size()) {
          row.push_back("");
          continue;
        }
        const v1::JointResult& joint = r.joints(j);
        if (metric == 0) row.push_back(joint.has_dim_c() ? Number(joint.dim_c()) : "");
        if (metric == 1)
          row.push_back(joint.has_dim_c_stderr() ? Number(joint.dim_c_stderr()) : "");
        if (metric == 2) row.push_back(Number(joint.dc()));
        if (metric == 3) row.push_back(Number(joint.drift()));
      }
    }
    auto scalar = [&](double v) { return ok ? Number(v) : std::string(); };
    auto optional = [&](bool has, double v) { return ok && has ? Number(v) : std::string(); };
    row.push_back(optional(r.has_dim_l(), r.dim_l()));
    row.push_back(optional(r.has_dim_l_min(), r.dim_l_min()));
    row.push_back(optional(r.has_dim_l_max(), r.dim_l_max()));
    row.push_back(optional(r.has_dim_l_std(), r.dim_l_std()));
    for (double v : {r.lambda1(), r.lambda2(), r.drift_norm(), r.tracking_error_max(), r.mu_min(),
                     r.mu_mean(), r.mu_max()}) {
      row.push_back(scalar(v));
    }
    row.push_back(ok ? v1::Regime_Name(r.regime()).substr(std::string("REGIME_").size())
                     : std::string());
    row.push_back(ok ? absl::StrCat(r.settled() ? 1 : 0) : std::string());
    row.push_back(ok ? absl::StrCat(r.transient_cycles()) : std::string());
    row.push_back(optional(r.has_settle_step(), r.settle_step()));
    row.push_back(r.error());
    if (lyapunov) {
      const v1::LyapunovSpectrum& l = r.lyapunov();
      const bool has = ok && r.has_lyapunov() && l.step_seconds() > 0;
      for (const auto* values : {&l.exponents(), &l.block_std()}) {
        for (int j = 0; j < joints; ++j) {
          row.push_back(has && j < values->size() ? Number((*values)[j] / l.step_seconds()) : "");
        }
      }
      row.push_back(has ? Number(l.kaplan_yorke()) : "");
    }
    if (has_axis[0]) row.push_back(Number(p.first.has_link_scale() ? p.first.link_scale() : 1.0));
    if (has_axis[1]) row.push_back(p.first.has_dls_lambda() ? Number(p.first.dls_lambda()) : "");
    if (has_axis[2]) row.push_back(p.first.has_gp_gain() ? Number(p.first.gp_gain()) : "");
    csv += CsvRow(row);
  }
  return csv;
}

absl::StatusOr<std::string> ExportJson(const v1::SweepSpec& spec,
                                       const std::vector<ExportedPoint>& points) {
  absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec);
  if (!sweep.ok()) return sweep.status();
  nlohmann::json all = nlohmann::json::array();
  for (const ExportedPoint& p : points) {
    absl::StatusOr<engine::PointSpec> point = wire::PointSpecAt(*sweep, p.first);
    if (!point.ok()) return point.status();
    nlohmann::json j;
    if (p.second.status() == v1::POINT_STATUS_PENDING) {
      j = {{"status", "PENDING"}};
    } else {
      absl::StatusOr<engine::PointResult> result = wire::PointResultFromProto(p.second);
      if (!result.ok()) return result.status();
      j = PointResultToJson(*point, *result, /*full=*/false);
    }
    j["index"] = p.first.index();
    j["key"] = p.second.key();
    if (p.first.has_link_scale()) j["link_scale"] = p.first.link_scale();
    if (p.first.has_dls_lambda()) j["dls_lambda"] = p.first.dls_lambda();
    if (p.first.has_gp_gain()) j["gp_gain"] = p.first.gp_gain();
    all.push_back(j);
  }
  return all.dump() + "\n";
}

std::string FormatSurface(const v1::Surface& surface, const std::string& format) {
  if (format == "json") {
    nlohmann::json series = nlohmann::json::array();
    for (const v1::Series& s : surface.series()) {
      nlohmann::json values = nlohmann::json::array();
      for (int i = 0; i < s.values_size(); ++i) {
        values.push_back(s.done(i) ? nlohmann::json(s.values(i)) : nlohmann::json(nullptr));
      }
      std::map<std::string, std::string> labels(s.labels().begin(), s.labels().end());
      series.push_back({{"labels", labels},
                        {"x", std::vector<double>(s.x().begin(), s.x().end())},
                        {"y", std::vector<double>(s.y().begin(), s.y().end())},
                        {"values", values}});
    }
    return nlohmann::json{{"metric", surface.metric()},
                          {"x_axis", surface.x_axis()},
                          {"y_axis", surface.y_axis()},
                          {"series", series}}
               .dump() +
           "\n";
  }
  const bool csv = format == "csv";
  std::string out;
  if (csv) {
    std::set<std::string> keys;
    for (const v1::Series& s : surface.series()) {
      for (const auto& [k, v] : s.labels()) keys.insert(k);
    }
    std::vector<std::string> header(keys.begin(), keys.end());
    header.push_back(surface.x_axis());
    if (!surface.y_axis().empty()) header.push_back(surface.y_axis());
    header.push_back(surface.metric());
    out = CsvRow(header);
    for (const v1::Series& s : surface.series()) {
      const int nx = s.x_size(), ny = std::max(1, s.y_size());
      for (int iy = 0; iy < ny; ++iy) {
        for (int ix = 0; ix < nx; ++ix) {
          std::vector<std::string> row;
          for (const std::string& k : keys) {
            auto it = s.labels().find(k);
            row.push_back(it == s.labels().end() ? "" : it->second);
          }
          row.push_back(Number(s.x(ix)));
          if (s.y_size() > 0) row.push_back(Number(s.y(iy)));
          const int cell = iy * nx + ix;
          row.push_back(s.done(cell) ? Number(s.values(cell)) : "");
          out += CsvRow(row);
        }
      }
    }
    return out;
  }
  for (const v1::Series& s : surface.series()) {
    std::vector<std::string> labels;
    std::map<std::string, std::string> sorted(s.labels().begin(), s.labels().end());
    for (const auto& [k, v] : sorted) labels.push_back(absl::StrCat(k, "=", v));
    absl::StrAppend(&out, surface.metric(), labels.empty() ? "" : "  ", absl::StrJoin(labels, "  "),
                    "\n");
    const int nx = s.x_size();
    if (s.y_size() == 0) {
      absl::StrAppend(&out, absl::StrFormat("  %12s  %14s\n", surface.x_axis(), surface.metric()));
      for (int ix = 0; ix < nx; ++ix) {
        // Axis values whole (the shortest form that reads back): a value
        // typed back into --where must name the same point.
        absl::StrAppend(&out, absl::StrFormat("  %12s  %14s\n", Number(s.x(ix)),
                                              s.done(ix) ? absl::StrFormat("%.6g", s.values(ix))
                                                         : std::string("-")));
      }
    } else {
      absl::StrAppend(&out, absl::StrFormat("  %10s\\%-10s", surface.y_axis(), surface.x_axis()));
      for (int ix = 0; ix < nx; ++ix) absl::StrAppend(&out, absl::StrFormat(" %10s", Number(s.x(ix))));
      out += "\n";
      for (int iy = 0; iy < s.y_size(); ++iy) {
        absl::StrAppend(&out, absl::StrFormat("  %21s", Number(s.y(iy))));
        for (int ix = 0; ix < nx; ++ix) {
          const int cell = iy * nx + ix;
          absl::StrAppend(
              &out, absl::StrFormat(" %10s", s.done(cell) ? absl::StrFormat("%.4g", s.values(cell))
                                                          : std::string("-")));
        }
        out += "\n";
      }
    }
  }
  return out;
}

std::string FormatFitTable(const std::vector<v1::FitRow>& rows, const std::string& format) {
  std::set<std::string> params;
  for (const v1::FitRow& row : rows) {
    for (const auto& [k, v] : row.params()) params.insert(k);
  }
  if (format == "json") {
    nlohmann::json all = nlohmann::json::array();
    for (const v1::FitRow& row : rows) {
      std::map<std::string, double> p(row.params().begin(), row.params().end());
      all.push_back({{"kind", row.kind()},
                     {"robot", row.robot()},
                     {"joint", row.joint()},
                     {"r", row.r()},
                     {"rho", row.rho()},
                     {"params", p},
                     {"error", row.error()}});
    }
    return all.dump() + "\n";
  }
  const bool csv = format == "csv";
  std::vector<std::string> header = {"kind", "robot", "joint", "r", "rho"};
  header.insert(header.end(), params.begin(), params.end());
  header.push_back("error");
  std::string out;
  if (csv) {
    out = CsvRow(header);
  } else {
    for (const std::string& h : header) absl::StrAppend(&out, absl::StrFormat("%-11s ", h));
    out += "\n";
  }
  for (const v1::FitRow& row : rows) {
    std::vector<std::string> cells = {row.kind(), absl::StrCat(row.robot()),
                                      absl::StrCat(row.joint()), Number(row.r()),
                                      Number(row.rho())};
    for (const std::string& p : params) {
      auto it = row.params().find(p);
      cells.push_back(it == row.params().end() ? ""
                      : csv                    ? Number(it->second)
                                               : absl::StrFormat("%.4g", it->second));
    }
    cells.push_back(row.error());
    if (csv) {
      out += CsvRow(cells);
    } else {
      if (cells[3].size() > 10) cells[3] = absl::StrFormat("%.4g", row.r());
      if (cells[4].size() > 10) cells[4] = absl::StrFormat("%.4g", row.rho());
      for (const std::string& cell : cells) absl::StrAppend(&out, absl::StrFormat("%-11s ", cell));
      out += "\n";
    }
  }
  return out;
}

}  // namespace clpsweep::client
