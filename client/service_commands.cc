// The commands that talk to a coordinator: submit, list, stats, status, watch,
// cancel, surface, table, point, export; and run, which starts one in
// process.
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <set>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/boundaries.h"
#include "client/commands.h"
#include "client/connection.h"
#include "client/csv.h"
#include "client/figures.h"
#include "client/plot.h"
#include "client/presets.h"
#include "client/progress.h"
#include "client/queries.h"
#include "client/refine.h"
#include "client/result_json.h"
#include "client/run_ui.h"
#include "client/sweep_file.h"
#include "common/log.h"
#include "common/number.h"
#include "common/secrets.h"
#include "proto/convert.h"
#include "server/coordinator.h"
#include "server/service.h"
#include "server/store.h"
#include "worker/worker.h"

namespace clpsweep::client {
namespace {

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
          {"points_cached", s.points_cached()}, {"jobs_total", s.jobs_total()},
          {"jobs_done", s.jobs_done()},         {"jobs_cancelled", s.jobs_cancelled()},
          {"created_at", s.created_at()},       {"updated_at", s.updated_at()}};
}

std::string Number(double v) { return std::isfinite(v) ? RoundTrip(v) : std::string(); }

// Follows a sweep to its end, drawing a progress bar with rate and ETA on
// a terminal, printing a line per change otherwise.
absl::StatusOr<v1::SweepStatus> Watch(Connection& c, int64_t id, std::ostream& out, bool tty) {
  v1::WatchSweepRequest request;
  request.set_sweep_id(id);
  auto context = c.Context(/*streaming=*/true);
  auto reader = c.stub().WatchSweep(context.get(), request);
  v1::WatchSweepResponse response;
  v1::SweepStatus last;
  const auto start = std::chrono::steady_clock::now();
  int64_t first_done = -1;
  int64_t printed_done = -1;
  v1::SweepState printed_state = v1::SWEEP_STATE_UNSPECIFIED;
  while (reader->Read(&response)) {
    last = response.status();
    if (first_done < 0) first_done = last.points_done();
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const int64_t total = std::max<int64_t>(1, last.points_total());
    const double fraction = static_cast<double>(last.points_done()) / total;
    const std::string pace =
        Pace(first_done, last.points_done(), last.points_total(), elapsed, Final(last.state()));
    if (tty) {
      const int width = 30;
      const int filled = static_cast<int>(fraction * width);
      out << absl::StrFormat("\r[%s%s] %d/%d points  %s  %s   ", std::string(filled, '#'),
                             std::string(width - filled, '.'), last.points_done(),
                             last.points_total(), pace, StateName(last.state()))
          << std::flush;
    } else if (last.points_done() != printed_done || last.state() != printed_state) {
      printed_done = last.points_done();
      printed_state = last.state();
      out << absl::StrFormat("sweep %d: %s %d/%d points (%d failed, %d cached) %s\n", id,
                             StateName(last.state()), last.points_done(), last.points_total(),
                             last.points_failed(), last.points_cached(), pace)
          << std::flush;
    }
    if (Final(last.state())) break;
  }
  if (tty) out << "\n";
  if (!Final(last.state())) {
    context->TryCancel();
    grpc::Status status = reader->Finish();
    return CallError(status.ok() ? grpc::Status(grpc::StatusCode::UNAVAILABLE,
                                                "the watch ended before the sweep")
                                 : status,
                     c.server());
  }
  context->TryCancel();
  reader->Finish();
  return last;
}

std::string PointStatusName(v1::PointStatus status) {
  return v1::PointStatus_Name(status).substr(std::string("POINT_STATUS_").size());
}

std::string ResolverName(v1::Resolver r) {
  std::string name = v1::Resolver_Name(r).substr(std::string("RESOLVER_").size());
  for (char& ch : name) ch = static_cast<char>(std::tolower(ch));
  return name;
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
  std::string csv = absl::StrJoin(header, ",") + "\n";
  for (const ExportedPoint& p : points) {
    const v1::PointResult& r = p.second;
    const bool ok = r.status() == v1::POINT_STATUS_OK;
    std::vector<std::string> row = {absl::StrCat(p.first.index()),
                                    absl::StrCat(p.first.robot()),
                                    ResolverName(p.first.resolver()),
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
    std::string error = r.error();
    for (char& ch : error) {
      if (ch == ',' || ch == '\n' || ch == '"') ch = ' ';
    }
    row.push_back(error);
    csv += absl::StrJoin(row, ",") + "\n";
  }
  return csv;
}

absl::StatusOr<std::string> ExportJson(const v1::SweepSpec& spec,
                                       const std::vector<ExportedPoint>& points) {
  nlohmann::json all = nlohmann::json::array();
  for (const ExportedPoint& p : points) {
    absl::StatusOr<engine::PointSpec> point = wire::PointSpecFromProto(spec, p.first);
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
    out = absl::StrJoin(header, ",") + "\n";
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
          out += absl::StrJoin(row, ",") + "\n";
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
        absl::StrAppend(&out, absl::StrFormat("  %12.6g  %14s\n", s.x(ix),
                                              s.done(ix) ? absl::StrFormat("%.6g", s.values(ix))
                                                         : std::string("-")));
      }
    } else {
      absl::StrAppend(&out, absl::StrFormat("  %10s\\%-10s", surface.y_axis(), surface.x_axis()));
      for (int ix = 0; ix < nx; ++ix) absl::StrAppend(&out, absl::StrFormat(" %10.4g", s.x(ix)));
      out += "\n";
      for (int iy = 0; iy < s.y_size(); ++iy) {
        absl::StrAppend(&out, absl::StrFormat("  %21.6g", s.y(iy)));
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
    out = absl::StrJoin(header, ",") + "\n";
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
      out += absl::StrJoin(cells, ",") + "\n";
    } else {
      if (cells[3].size() > 10) cells[3] = absl::StrFormat("%.4g", row.r());
      if (cells[4].size() > 10) cells[4] = absl::StrFormat("%.4g", row.rho());
      for (const std::string& cell : cells) absl::StrAppend(&out, absl::StrFormat("%-11s ", cell));
      out += "\n";
    }
  }
  return out;
}

absl::Status CheckFormat(const std::string& format, std::initializer_list<const char*> allowed) {
  for (const char* a : allowed) {
    if (format == a) return absl::OkStatus();
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown format '", format, "' (expected ", absl::StrJoin(allowed, ", "), ")"));
}

absl::Status Emit(std::ostream& out, const std::string& text, const std::string& path) {
  if (path.empty()) {
    out << text;
    return absl::OkStatus();
  }
  return WriteFileAtomically(path, text);
}

struct ServiceFlags {
  ConnectionOptions connection;
  int64_t sweep_id = 0;
  int64_t index = 0;
  std::string spec_file;
  bool json = false, wait = false, full = false;
  std::string metric, x_axis, y_axis, format = "table", out_file;
  int joint = 1;
  std::vector<std::string> where;
  int limit = 100;
  // run
  std::string db, out_dir = "clpsweep-out";
  int threads = 0;
  std::string preset;
  bool quick = false, no_plots = false;
  bool ui = false;  // run --ui: the dashboard on loopback (client/run_ui.h)
  int ui_port = 0;
  // refine
  double tolerance = 0.05;
  int max_rounds = 12;
  bool log = false;
  double r_min = -1, r_max = -1;
  // plot
  PlotOptions plot;
};

// The sweep to submit: a spec file, or a preset.
absl::StatusOr<v1::SweepSpec> LoadSpec(const ServiceFlags& f) {
  if (f.preset.empty() == f.spec_file.empty()) {
    return absl::InvalidArgumentError("give either a spec file or --preset NAME");
  }
  if (f.quick && f.preset.empty()) return absl::InvalidArgumentError("--quick needs --preset");
  if (f.spec_file.empty()) {
    absl::StatusOr<std::string> text = PresetSpec(f.preset, f.quick);
    if (!text.ok()) return text.status();
    return ParseSweepJson(*text);
  }
  return ReadSweepFile(f.spec_file);
}

absl::StatusOr<std::unique_ptr<Connection>> Connect(const ServiceFlags& f) {
  return Connection::Open(f.connection);
}

absl::Status Submit(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<v1::SweepSpec> spec = LoadSpec(f);
  if (!spec.ok()) return spec.status();
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  v1::SubmitSweepRequest request;
  *request.mutable_spec() = *spec;
  v1::SubmitSweepResponse response;
  grpc::Status status = (*c)->stub().SubmitSweep((*c)->Context().get(), request, &response);
  if (!status.ok()) return CallError(status, (*c)->server());
  if (f.json) {
    out << StatusJson(response.status()).dump() << "\n";
  } else {
    out << absl::StrFormat("sweep %d accepted: %d points, %d cached\n", response.sweep_id(),
                           response.status().points_total(), response.status().points_cached());
  }
  if (f.wait) {
    absl::StatusOr<v1::SweepStatus> last = Watch(**c, response.sweep_id(), out, isatty(1));
    if (!last.ok()) return last.status();
  }
  return absl::OkStatus();
}

absl::Status List(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  v1::ListSweepsRequest request;
  request.set_limit(f.limit);
  v1::ListSweepsResponse response;
  grpc::Status status = (*c)->stub().ListSweeps((*c)->Context().get(), request, &response);
  if (!status.ok()) return CallError(status, (*c)->server());
  if (f.json) {
    nlohmann::json all = nlohmann::json::array();
    for (const v1::SweepStatus& s : response.sweeps()) all.push_back(StatusJson(s));
    out << all.dump() << "\n";
    return absl::OkStatus();
  }
  out << absl::StrFormat("%6s  %-10s  %9s  %9s  %7s  %7s  %s\n", "id", "state", "points", "done",
                         "failed", "cached", "name");
  for (const v1::SweepStatus& s : response.sweeps()) {
    out << absl::StrFormat("%6d  %-10s  %9d  %9d  %7d  %7d  %s\n", s.sweep_id(),
                           StateName(s.state()), s.points_total(), s.points_done(),
                           s.points_failed(), s.points_cached(), s.name());
  }
  return absl::OkStatus();
}

std::string Duration(double seconds) {
  const auto s = static_cast<int64_t>(seconds);
  if (s < 3600) return absl::StrFormat("%dm%02ds", s / 60, s % 60);
  return absl::StrFormat("%dh%02dm", s / 3600, (s % 3600) / 60);
}

// Every field of a flat message as JSON, under its proto name, with
// numbers as numbers (proto3's JSON mapping would quote the int64s).
nlohmann::json FlatJson(const google::protobuf::Message& message) {
  nlohmann::json out = nlohmann::json::object();
  const google::protobuf::Descriptor* d = message.GetDescriptor();
  const google::protobuf::Reflection* r = message.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const google::protobuf::FieldDescriptor* field = d->field(i);
    switch (field->cpp_type()) {
      case google::protobuf::FieldDescriptor::CPPTYPE_INT64:
        out[field->name()] = r->GetInt64(message, field);
        break;
      case google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE:
        out[field->name()] = r->GetDouble(message, field);
        break;
      case google::protobuf::FieldDescriptor::CPPTYPE_STRING:
        out[field->name()] = r->GetString(message, field);
        break;
      default:
        break;  // none in the messages printed this way
    }
  }
  return out;
}

absl::Status Stats(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  v1::GetStatsResponse s;
  grpc::Status status = (*c)->stub().GetStats((*c)->Context().get(), v1::GetStatsRequest(), &s);
  if (!status.ok()) return CallError(status, (*c)->server());
  if (f.json) {
    out << FlatJson(s).dump() << "\n";
    return absl::OkStatus();
  }
  out << absl::StrFormat("coordinator  %s, engine %s, up %s\n", (*c)->server(), s.engine_version(),
                         Duration(s.uptime_s()));
  out << absl::StrFormat("jobs         %d queued, %d leased, %d done, %d failed\n", s.jobs_queued(),
                         s.jobs_leased(), s.jobs_done(), s.jobs_failed());
  out << absl::StrFormat("leases       %d expired (over the database's life)\n",
                         s.leases_expired());
  out << absl::StrFormat("results      %d stored; since start %d ingested, %d refused\n",
                         s.results_stored(), s.results_ingested(), s.results_refused());
  out << absl::StrFormat("rate         %.1f results/s, %.2f jobs/s (last %.0f s)\n",
                         s.results_per_s(), s.jobs_per_s(), s.window_s());
  out << absl::StrFormat("workers      %d active (last %.0f s), %d seen since start\n",
                         s.workers_active(), s.window_s(), s.workers_seen());
  return absl::OkStatus();
}

absl::Status Status(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  absl::StatusOr<v1::SweepStatus> s = GetStatus(**c, f.sweep_id, nullptr);
  if (!s.ok()) return s.status();
  if (f.json) {
    out << StatusJson(*s).dump() << "\n";
  } else {
    out << absl::StrFormat(
        "sweep %d '%s': %s\n  points %d total, %d done (%d failed, %d cached)\n  jobs %d total, "
        "%d done, %d cancelled\n",
        s->sweep_id(), s->name(), StateName(s->state()), s->points_total(), s->points_done(),
        s->points_failed(), s->points_cached(), s->jobs_total(), s->jobs_done(),
        s->jobs_cancelled());
  }
  return absl::OkStatus();
}

absl::Status WatchCommand(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  absl::StatusOr<v1::SweepStatus> last = Watch(**c, f.sweep_id, out, isatty(1));
  if (!last.ok()) return last.status();
  if (last->state() != v1::SWEEP_STATE_DONE) {
    return absl::AbortedError(
        absl::StrCat("sweep ", f.sweep_id, " ended ", StateName(last->state())));
  }
  return absl::OkStatus();
}

absl::Status Cancel(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  v1::CancelSweepRequest request;
  request.set_sweep_id(f.sweep_id);
  v1::CancelSweepResponse response;
  grpc::Status status = (*c)->stub().CancelSweep((*c)->Context().get(), request, &response);
  if (!status.ok()) return CallError(status, (*c)->server());
  out << absl::StrFormat("sweep %d: %s, %d of %d points done\n", f.sweep_id,
                         StateName(response.status().state()), response.status().points_done(),
                         response.status().points_total());
  return absl::OkStatus();
}

// --where AXIS=VALUE filters, as a map.
absl::StatusOr<std::map<std::string, std::string>> ParseWhere(
    const std::vector<std::string>& filters) {
  std::map<std::string, std::string> where;
  for (const std::string& w : filters) {
    std::vector<std::string> parts = absl::StrSplit(w, absl::MaxSplits('=', 1));
    if (parts.size() != 2 || parts[0].empty() || parts[1].empty()) {
      return absl::InvalidArgumentError(absl::StrCat("--where needs AXIS=VALUE, got '", w, "'"));
    }
    where[parts[0]] = parts[1];
  }
  return where;
}

absl::Status Surface(const ServiceFlags& f, std::ostream& out) {
  if (absl::Status s = CheckFormat(f.format, {"table", "csv", "json"}); !s.ok()) return s;
  absl::StatusOr<std::map<std::string, std::string>> where = ParseWhere(f.where);
  if (!where.ok()) return where.status();
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  absl::StatusOr<v1::Surface> surface =
      GetSurface(**c, f.sweep_id, {f.metric, f.x_axis, f.y_axis, f.joint, *std::move(where)});
  if (!surface.ok()) return surface.status();
  return Emit(out, FormatSurface(*surface, f.format), f.out_file);
}

absl::Status Table(const ServiceFlags& f, std::ostream& out) {
  if (absl::Status s = CheckFormat(f.format, {"table", "csv", "json"}); !s.ok()) return s;
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  v1::GetFitTableRequest request;
  request.set_sweep_id(f.sweep_id);
  v1::GetFitTableResponse response;
  grpc::Status status = (*c)->stub().GetFitTable((*c)->Context().get(), request, &response);
  if (!status.ok()) return CallError(status, (*c)->server());
  std::vector<v1::FitRow> rows(response.rows().begin(), response.rows().end());
  return Emit(out, FormatFitTable(rows, f.format), f.out_file);
}

absl::Status Point(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  v1::SweepSpec spec;
  absl::StatusOr<v1::SweepStatus> s = GetStatus(**c, f.sweep_id, &spec);
  if (!s.ok()) return s.status();
  v1::GetPointRequest request;
  request.set_sweep_id(f.sweep_id);
  request.set_index(f.index);
  v1::GetPointResponse response;
  grpc::Status status = (*c)->stub().GetPoint((*c)->Context().get(), request, &response);
  if (!status.ok()) return CallError(status, (*c)->server());
  absl::StatusOr<engine::PointSpec> point = wire::PointSpecFromProto(spec, response.coordinates());
  if (!point.ok()) return point.status();
  if (response.result().status() == v1::POINT_STATUS_PENDING) {
    out << (f.json ? "{\"status\":\"PENDING\"}\n" : "PENDING: not computed yet\n");
    return absl::OkStatus();
  }
  absl::StatusOr<engine::PointResult> result = wire::PointResultFromProto(response.result());
  if (!result.ok()) return result.status();
  nlohmann::json j = PointResultToJson(*point, *result, f.full || !f.json);
  j["index"] = f.index;
  j["key"] = response.result().key();
  out << (f.json ? j.dump() : j.dump(2)) << "\n";
  return absl::OkStatus();
}

absl::Status Export(const ServiceFlags& f, std::ostream& out) {
  if (absl::Status s = CheckFormat(f.format, {"csv", "json"}); !s.ok()) return s;
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  v1::SweepSpec spec;
  absl::StatusOr<v1::SweepStatus> s = GetStatus(**c, f.sweep_id, &spec);
  if (!s.ok()) return s.status();
  absl::StatusOr<std::vector<ExportedPoint>> points = ExportAll(**c, f.sweep_id);
  if (!points.ok()) return points.status();
  if (f.format == "csv") return Emit(out, ExportCsv(*points), f.out_file);
  absl::StatusOr<std::string> json = ExportJson(spec, *points);
  if (!json.ok()) return json.status();
  return Emit(out, *json, f.out_file);
}

absl::Status PlotCommand(const ServiceFlags& f, std::ostream& out) {
  if (f.out_file.empty()) return absl::InvalidArgumentError("plot needs --out FILE");
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  if (absl::Status s = RenderPlot(**c, f.sweep_id, f.plot, f.out_file); !s.ok()) return s;
  out << f.out_file << "\n";
  return absl::OkStatus();
}

absl::StatusOr<BoundaryQuery> ToBoundaryQuery(const ServiceFlags& f) {
  absl::StatusOr<std::map<std::string, std::string>> where = ParseWhere(f.where);
  if (!where.ok()) return where.status();
  return BoundaryQuery{f.metric, f.joint, *std::move(where), f.r_min, f.r_max, f.log};
}

// The r_s finder: for each robot of the sweep, adds points along r where
// the metric changes most until the boundary is bracketed within the
// tolerance.
absl::Status Refine(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<BoundaryQuery> query = ToBoundaryQuery(f);
  if (!query.ok()) return query.status();
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  absl::StatusOr<std::vector<RobotBoundary>> boundaries =
      RefineBoundaries(**c, f.sweep_id, *query, f.tolerance, f.max_rounds);
  if (!boundaries.ok()) return boundaries.status();
  for (const RobotBoundary& b : *boundaries) out << FormatBoundary(b, f.metric) << "\n";
  return absl::OkStatus();
}

// A whole sweep on this machine: an embedded coordinator on a loopback port
// with fresh tokens, a local worker on every core, and the same RPCs as the
// distributed service.
absl::Status Run(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<v1::SweepSpec> spec = LoadSpec(f);
  if (!spec.ok()) return spec.status();
  std::error_code error;
  std::filesystem::create_directories(f.out_dir, error);
  if (error) {
    return absl::PermissionDeniedError(
        absl::StrCat("cannot create ", f.out_dir, ": ", error.message()));
  }
  const std::string db =
      f.db.empty() ? (std::filesystem::path(f.out_dir) / "clpsweep.db").string() : f.db;
  SetLogOptions("clpsweep run", /*verbose=*/false);
  absl::StatusOr<std::unique_ptr<server::Store>> store = server::OpenSqliteStore(db, {});
  if (!store.ok()) return store.status();
  server::SystemClock clock;
  server::CoordinatorOptions coordinator_options;
  coordinator_options.lease_ttl_s = 60;
  // One local worker and no network: jobs of 8 points where the sweep does
  // not say, leased a job per thread at a time, halve the service's share of
  // a run's CPU (2% -> 1% of a fig4 run by perf, against jobs of 2 leased
  // four per thread) and keep about as many points in hand.
  coordinator_options.default_points_per_job = 8;
  server::Coordinator coordinator(store->get(), &clock, coordinator_options);
  server::ServerOptions server_options;
  server_options.listen = "127.0.0.1:0";
  server_options.client_token = RandomToken();
  std::unique_ptr<RunDashboard> ui;  // before any thread starts (it takes the signals)
  if (f.ui) {
    absl::StatusOr<std::unique_ptr<RunDashboard>> started =
        RunDashboard::Start(&coordinator, &clock, server_options.client_token, f.ui_port, out);
    if (!started.ok()) return started.status();
    ui = *std::move(started);
  }
  server_options.worker_token = RandomToken();
  absl::StatusOr<std::unique_ptr<server::RunningServer>> running =
      server::StartServer(&coordinator, server_options);
  if (!running.ok()) return running.status();
  const std::string address = absl::StrCat("127.0.0.1:", (*running)->port());

  ConnectionOptions connection;
  connection.server = address;
  connection.token = server_options.client_token;
  absl::StatusOr<std::unique_ptr<Connection>> c = Connection::Open(connection);
  if (!c.ok()) return c.status();
  v1::SubmitSweepRequest request;
  *request.mutable_spec() = *spec;
  v1::SubmitSweepResponse response;
  grpc::Status submitted = (*c)->stub().SubmitSweep((*c)->Context().get(), request, &response);
  if (!submitted.ok()) return CallError(submitted, address);
  const int64_t id = response.sweep_id();
  out << absl::StrFormat("sweep %d '%s': %d points (%d cached), database %s\n", id, spec->name(),
                         response.status().points_total(), response.status().points_cached(), db);

  worker::WorkerOptions worker_options;
  worker_options.coordinator = address;
  worker_options.token = server_options.worker_token;
  worker_options.threads = f.threads;
  worker_options.jobs_per_thread = 1;
  worker_options.worker_id = "local";
  // Polling a coordinator in the same process costs nothing, and a refinement
  // waits on each point it adds.
  worker_options.idle_poll_s = 0.05;
  worker::Worker local(worker_options);
  absl::Status worker_status;
  std::thread worker_thread([&] { worker_status = local.Run(); });
  absl::StatusOr<v1::SweepStatus> last = Watch(**c, id, out, isatty(1));
  // A preset's refinement adds points, which the local worker computes.
  std::optional<PresetRefinement> refinement;
  if (last.ok() && !f.preset.empty()) refinement = RefinementOf(f.preset);
  if (refinement) {
    out << "refining r_s from the " << refinement->query.metric << " (to " << refinement->tolerance
        << " m)\n";
    absl::StatusOr<std::vector<RobotBoundary>> boundaries =
        RefineBoundaries(**c, id, refinement->query, refinement->tolerance, refinement->max_rounds);
    if (!boundaries.ok()) {
      last = boundaries.status();
    } else {
      for (const RobotBoundary& b : *boundaries) {
        out << "  " << FormatBoundary(b, refinement->query.metric) << "\n";
      }
      last = GetStatus(**c, id, nullptr);
    }
  }
  local.Stop();
  worker_thread.join();
  if (!last.ok()) return last.status();
  if (!worker_status.ok()) return worker_status;

  absl::StatusOr<std::vector<ExportedPoint>> points = ExportAll(**c, id);
  if (!points.ok()) return points.status();
  const std::string csv = (std::filesystem::path(f.out_dir) / "results.csv").string();
  if (absl::Status s = WriteFileAtomically(csv, ExportCsv(*points)); !s.ok()) return s;
  std::vector<std::string> pictures;
  if (!f.preset.empty() && !f.no_plots) {
    if (absl::Status s = RenderPreset(**c, id, f.preset, f.out_dir, &pictures); !s.ok()) return s;
  }
  if (ui) ui->ServeUntilInterrupted(out);
  (*running)->Shutdown(1.0);
  out << absl::StrFormat("sweep %d %s: %d points done, %d failed\n  results  %s\n  database %s\n",
                         id, StateName(last->state()), last->points_done(), last->points_failed(),
                         csv, db);
  for (const std::string& picture : pictures) out << "  output   " << picture << "\n";
  return absl::OkStatus();
}

}  // namespace

// An integer option read from its text: CLI11 2.1 reads an int64 with
// strtoll, which clamps a value past the range to 2^63 - 1 without a word,
// and would ask for another sweep than the one named. Refused instead, as
// is a value below `min`.
CLI::Validator Int64Text(int64_t min) {
  return CLI::Validator(
      [min](std::string& text) -> std::string {
        int64_t value = 0;
        if (!absl::SimpleAtoi(text, &value)) {
          return absl::StrCat("'", text, "' is not an integer from ",
                              std::numeric_limits<int64_t>::min(), " to ",
                              std::numeric_limits<int64_t>::max());
        }
        if (value < min) return absl::StrCat(text, " is below ", min);
        return "";
      },
      "INT64");
}

void AddSweepId(CLI::App* sub, ServiceFlags* f) {
  sub->add_option("id", f->sweep_id, "Sweep id")->required()->check(Int64Text(1));
}

void AddServiceCommands(CLI::App& app, Action* action, std::ostream& out) {
  auto f = std::make_shared<ServiceFlags>();
  auto connection_options = [f](CLI::App* sub) {
    sub->add_option("--server", f->connection.server,
                    "Coordinator address host:port (default $CLPSWEEP_SERVER or 127.0.0.1:7461)");
    sub->add_option("--token-file", f->connection.token_file,
                    "File holding the client token (default $CLPSWEEP_CLIENT_TOKEN)");
    sub->add_option("--tls-ca", f->connection.tls_ca_file,
                    "PEM CA certificate: connect with TLS and verify the server");
    sub->add_option("--tls-server-name", f->connection.tls_server_name,
                    "Name to check in the server certificate");
  };
  auto bind = [action, f, &out](CLI::App* sub,
                                absl::Status (*run)(const ServiceFlags&, std::ostream&)) {
    sub->callback([action, f, run, &out] { *action = [f, run, &out] { return run(*f, out); }; });
  };

  CLI::App* submit = app.add_subcommand("submit", "Submit a sweep spec (JSON) to a coordinator");
  submit->add_option("spec", f->spec_file, "Sweep spec file (docs/SWEEP-FORMAT.md)");
  submit->add_option("--preset", f->preset,
                     "A shipped preset instead of a file: fig3, fig4, "
                     "doublet, noise, spectra, dclaw, dclaw-transient");
  submit->add_flag("--quick", f->quick, "The preset's quick variant (fewer cycles and points)");
  submit->add_flag("--wait", f->wait, "Follow the sweep to its end");
  submit->add_flag("--json", f->json, "Print the accepted sweep's status as JSON");
  connection_options(submit);
  bind(submit, Submit);

  CLI::App* list = app.add_subcommand("list", "List sweeps, newest first");
  list->add_option("--limit", f->limit, "At most this many")->capture_default_str();
  list->add_flag("--json", f->json, "Print JSON");
  connection_options(list);
  bind(list, List);

  CLI::App* stats =
      app.add_subcommand("stats", "Show the coordinator's job counts, ingest rate and workers");
  stats->add_flag("--json", f->json, "Print JSON (the fields of clpsweep.v1.GetStatsResponse)");
  connection_options(stats);
  bind(stats, Stats);

  CLI::App* status = app.add_subcommand("status", "Show a sweep's state and counts");
  AddSweepId(status, f.get());
  status->add_flag("--json", f->json,
                   "Print JSON: state, points_total, points_done, points_failed, points_cached");
  connection_options(status);
  bind(status, Status);

  CLI::App* watch = app.add_subcommand("watch", "Follow a sweep until it ends");
  AddSweepId(watch, f.get());
  connection_options(watch);
  bind(watch, WatchCommand);

  CLI::App* cancel = app.add_subcommand("cancel", "Cancel a sweep (stored results stay)");
  AddSweepId(cancel, f.get());
  connection_options(cancel);
  bind(cancel, Cancel);

  CLI::App* surface = app.add_subcommand("surface", "A metric over one or two axes of a sweep");
  AddSweepId(surface, f.get());
  surface
      ->add_option("--metric", f->metric,
                   "dim_c, dim_c_r2, dim_l, lambda1, lambda2, drift, drift_norm, dc, "
                   "tracking_error_max, mu_min, mu_mean, mu_max or spectrum")
      ->required();
  surface->add_option("--joint", f->joint, "Joint of per-joint metrics (1-based)")
      ->capture_default_str();
  surface->add_option("--x", f->x_axis, "Axis across: robot, resolver, r, rho, w0 (w_over_w0)")
      ->required();
  surface->add_option("--y", f->y_axis, "Second axis (w_over_w0 for spectrum)");
  surface->add_option("--where", f->where, "Fix an axis: AXIS=VALUE (repeatable)");
  surface->add_option("--format", f->format, "table, csv or json")->capture_default_str();
  surface->add_option("--out", f->out_file, "Write to this file instead of stdout");
  connection_options(surface);
  bind(surface, Surface);

  CLI::App* table =
      app.add_subcommand("table", "The fits of a sweep: (21) per point, (22) per robot");
  AddSweepId(table, f.get());
  table->add_option("--format", f->format, "table, csv or json")->capture_default_str();
  table->add_option("--out", f->out_file, "Write to this file instead of stdout");
  connection_options(table);
  bind(table, Table);

  CLI::App* point =
      app.add_subcommand("point", "One point of a sweep, with spectrum and phase plane");
  AddSweepId(point, f.get());
  point->add_option("index", f->index, "Point index in the sweep")->required()->check(Int64Text(0));
  point->add_flag("--json", f->json, "One line of JSON (scalar metrics unless --full)");
  point->add_flag("--full", f->full, "With --json: spectra, phase planes and responses too");
  connection_options(point);
  bind(point, Point);

  CLI::App* exp = app.add_subcommand("export", "Every point of a sweep as CSV or JSON");
  AddSweepId(exp, f.get());
  exp->add_option("--format", f->format, "csv or json")->required();
  exp->add_option("--out", f->out_file, "Write to this file instead of stdout");
  connection_options(exp);
  bind(exp, Export);

  CLI::App* plot_command =
      app.add_subcommand("plot", "Draw a figure or table of a sweep (gnuplot)");
  AddSweepId(plot_command, f.get());
  plot_command
      ->add_option("--kind", f->plot.kind,
                   "phase (Fig. 3), dims (Fig. 4), bode (Figs. 5-8), spectrum or spectrum3d "
                   "(Figs. 9-10), fractional-table (Tables I-IV), dclaw-table (Table V)")
      ->required();
  plot_command->add_option("--out", f->out_file, "Output: .png or .svg (tables: .md or .csv)")
      ->required();
  plot_command->add_option("--index", f->plot.index, "phase: the point's index")
      ->capture_default_str();
  plot_command
      ->add_option("--robot", f->plot.robot, "bode, spectrum: the robot's index in the sweep")
      ->capture_default_str();
  plot_command->add_option("--joint", f->plot.joint, "dims, spectrum: the joint (1-based)")
      ->capture_default_str();
  connection_options(plot_command);
  bind(plot_command, PlotCommand);

  CLI::App* refine = app.add_subcommand(
      "refine", "Locate the regime boundary r_s along r by adding points where the metric jumps");
  AddSweepId(refine, f.get());
  refine
      ->add_option("--metric", f->metric,
                   "Metric along r: regime (CHAOTIC against PERIODIC or UNSETTLED), or any "
                   "surface metric (dim_c, drift, settle_step, ...)")
      ->required();
  refine->add_flag("--log", f->log,
                   "Split on the metric's log10 (for drift or settle_step, which span decades)");
  refine->add_option("--joint", f->joint, "Joint of per-joint metrics")->capture_default_str();
  refine->add_option("--tolerance", f->tolerance, "Width of the final bracket, m")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  refine->add_option("--max-rounds", f->max_rounds, "Points added per robot at most")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  refine->add_option("--where", f->where, "Fix another axis: AXIS=VALUE (repeatable)");
  refine->add_option("--r-min", f->r_min, "Search only r >= this, m");
  refine->add_option("--r-max", f->r_max, "Search only r <= this, m");
  connection_options(refine);
  bind(refine, Refine);

  CLI::App* run = app.add_subcommand(
      "run", "Run a whole sweep on this machine (embedded coordinator, local worker)");
  run->add_option("spec", f->spec_file, "Sweep spec file (docs/SWEEP-FORMAT.md)");
  run->add_option("--preset", f->preset,
                  "A shipped preset instead of a file: fig3, fig4, "
                  "doublet, noise, spectra, dclaw, dclaw-transient (draws its plots)");
  run->add_flag("--quick", f->quick, "The preset's quick variant (fewer cycles and points)");
  run->add_flag("--no-plots", f->no_plots, "With --preset: skip the plots and tables");
  run->add_option("--db", f->db, "SQLite file (default OUT/clpsweep.db)");
  run->add_option("--out", f->out_dir, "Output folder")->capture_default_str();
  run->add_option("--threads", f->threads, "Worker threads (0: every core)")
      ->capture_default_str()
      ->check(CLI::Range(0, 4096));
  run->add_flag("--ui", f->ui,
                "Serve the web dashboard on loopback while the sweep runs, and after it until "
                "Ctrl-C; prints an address that opens it signed in");
  run->add_option("--ui-port", f->ui_port, "With --ui: the dashboard's port (0: a free one)")
      ->capture_default_str()
      ->check(CLI::Range(0, 65535));
  bind(run, Run);
}

}  // namespace clpsweep::client
