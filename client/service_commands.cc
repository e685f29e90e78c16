// The commands that talk to a coordinator: submit, list, stats, status, watch,
// cancel, surface, table, point, export, plot, refine (run, which starts one
// in process, is in run_command.cc). The ones that only read results (list,
// status, surface, table, point, export, plot) read a database file instead
// with --db FILE.
#include <unistd.h>

#include <filesystem>
#include <limits>
#include <map>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "client/boundaries.h"
#include "client/commands.h"
#include "client/connection.h"
#include "client/figures.h"
#include "client/formats.h"
#include "client/local_results.h"
#include "client/plot.h"
#include "client/point_text.h"
#include "client/presets.h"
#include "client/progress.h"
#include "client/queries.h"
#include "client/refine.h"
#include "client/result_json.h"
#include "common/file.h"
#include "proto/convert.h"

namespace clpsweep::client {
namespace {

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
  std::string db;  // --db: read this file instead of a coordinator
  int64_t sweep_id = 0;
  int64_t index = 0;
  std::string spec_file;
  bool json = false, wait = false, full = false;
  std::string metric, x_axis, y_axis, format = "table", out_file;
  int joint = 1;
  std::vector<std::string> where;
  int limit = 100;
  std::string preset;
  bool quick = false;
  // refine
  double tolerance = 0.05;
  int max_rounds = 12;
  bool log = false;
  double r_min = -1, r_max = -1;
  // plot
  PlotOptions plot;
};

absl::StatusOr<std::unique_ptr<Connection>> Connect(const ServiceFlags& f) {
  return Connection::Open(f.connection);
}

// Where a query command reads: the --db file, in process, or else the
// coordinator (then `coordinator` is it too).
struct Results {
  std::unique_ptr<ResultsSource> source;
  Connection* coordinator = nullptr;
};

absl::StatusOr<Results> OpenResults(const ServiceFlags& f) {
  Results results;
  if (!f.db.empty()) {
    if (!f.connection.server.empty()) {
      return absl::InvalidArgumentError(
          "--db reads a file without a coordinator: give --db or --server, not both");
    }
    absl::StatusOr<std::unique_ptr<ResultsSource>> file = OpenDatabase(f.db);
    if (!file.ok()) return file.status();
    results.source = *std::move(file);
    return results;
  }
  absl::StatusOr<std::unique_ptr<Connection>> c = Connect(f);
  if (!c.ok()) return c.status();
  results.coordinator = c->get();
  results.source = *std::move(c);
  return results;
}

absl::Status Submit(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<v1::SweepSpec> spec = LoadSweepSpec(f.spec_file, f.preset, f.quick);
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
  } else if (response.status().points_to_write() > 0) {
    // Its points are stored after the answer, and found cached as they are.
    out << absl::StrFormat(
        "sweep %d accepted: %d points, being stored (`clpsweep status %d` shows how far)\n",
        response.sweep_id(), response.status().points_total(), response.sweep_id());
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
  absl::StatusOr<Results> c = OpenResults(f);
  if (!c.ok()) return c.status();
  v1::ListSweepsRequest request;
  request.set_limit(f.limit);
  v1::ListSweepsResponse response;
  if (absl::Status s = c->source->ListSweeps(request, &response); !s.ok()) return s;
  if (f.json) {
    nlohmann::json all = nlohmann::json::array();
    for (const v1::SweepStatus& s : response.sweeps()) all.push_back(StatusJson(s));
    out << all.dump() << "\n";
    return absl::OkStatus();
  }
  out << absl::StrFormat("%6s  %-10s  %9s  %9s  %9s  %8s  %8s  %7s  %11s  %7s  %s\n", "id",
                         "state", "points", "done", "ok", "singular", "diverged", "failed",
                         "unreachable", "cached", "name");
  for (const v1::SweepStatus& s : response.sweeps()) {
    out << absl::StrFormat("%6d  %-10s  %9d  %9d  %9d  %8d  %8d  %7d  %11d  %7d  %s\n",
                           s.sweep_id(), StateName(s.state()), s.points_total(), s.points_done(),
                           CountsOf(s).ok, s.points_singular(), s.points_diverged(),
                           s.points_failed(), s.points_unreachable(), s.points_cached(), s.name());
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
  absl::StatusOr<Results> c = OpenResults(f);
  if (!c.ok()) return c.status();
  absl::StatusOr<v1::SweepStatus> s = GetStatus(*c->source, f.sweep_id, nullptr);
  if (!s.ok()) return s.status();
  if (f.json) {
    out << StatusJson(*s).dump() << "\n";
  } else {
    out << absl::StrFormat(
        "sweep %d '%s': %s\n  points %d total, %d done (%s; %d cached)\n  jobs %d total, "
        "%d done, %d cancelled\n",
        s->sweep_id(), s->name(), StateName(s->state()), s->points_total(), s->points_done(),
        CountsText(CountsOf(*s)), s->points_cached(), s->jobs_total(), s->jobs_done(),
        s->jobs_cancelled());
    if (s->points_to_write() > 0 && s->state() != v1::SWEEP_STATE_CANCELLED) {
      out << absl::StrFormat("  storing its points: %d of %d written; jobs follow them\n",
                             s->points_total() - s->points_to_write(), s->points_total());
    }
    if (!Final(s->state()) && c->coordinator != nullptr) {
      // A sweep waits without a word when no worker runs: say so.
      v1::GetStatsResponse stats;
      if (c->coordinator->GetStats(&stats).ok() && stats.workers_active() == 0) {
        out << absl::StrFormat(
            "  no worker has asked for work in the last %.0f s: start one with\n"
            "    clpsweep-worker --coordinator %s --token-file worker.token\n",
            stats.window_s(), c->coordinator->server());
      }
    }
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

absl::Status Surface(const ServiceFlags& f, std::ostream& out) {
  if (absl::Status s = CheckFormat(f.format, {"table", "csv", "json"}); !s.ok()) return s;
  absl::StatusOr<std::map<std::string, std::string>> where = ParseWhere(f.where);
  if (!where.ok()) return where.status();
  absl::StatusOr<Results> c = OpenResults(f);
  if (!c.ok()) return c.status();
  absl::StatusOr<v1::Surface> surface = GetSurface(
      *c->source, f.sweep_id, {f.metric, f.x_axis, f.y_axis, f.joint, *std::move(where)});
  if (!surface.ok()) return surface.status();
  return Emit(out, FormatSurface(*surface, f.format), f.out_file);
}

absl::Status Table(const ServiceFlags& f, std::ostream& out) {
  if (absl::Status s = CheckFormat(f.format, {"table", "csv", "json"}); !s.ok()) return s;
  absl::StatusOr<Results> c = OpenResults(f);
  if (!c.ok()) return c.status();
  absl::StatusOr<std::vector<v1::FitRow>> rows = GetFitTable(*c->source, f.sweep_id);
  if (!rows.ok()) return rows.status();
  return Emit(out, FormatFitTable(*rows, f.format), f.out_file);
}

absl::Status Point(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<Results> c = OpenResults(f);
  if (!c.ok()) return c.status();
  v1::SweepSpec spec;
  absl::StatusOr<v1::SweepStatus> s = GetStatus(*c->source, f.sweep_id, &spec);
  if (!s.ok()) return s.status();
  v1::GetPointRequest request;
  request.set_sweep_id(f.sweep_id);
  request.set_index(f.index);
  v1::GetPointResponse response;
  if (absl::Status got = c->source->GetPoint(request, &response); !got.ok()) return got;
  absl::StatusOr<engine::PointSpec> point = wire::PointSpecFromProto(spec, response.coordinates());
  if (!point.ok()) return point.status();
  if (response.result().status() == v1::POINT_STATUS_PENDING) {
    out << (f.json ? "{\"status\":\"PENDING\"}\n" : "PENDING: not computed yet\n");
    return absl::OkStatus();
  }
  absl::StatusOr<engine::PointResult> result = wire::PointResultFromProto(response.result());
  if (!result.ok()) return result.status();
  nlohmann::json j = PointResultToJson(*point, *result, /*full=*/f.json);
  j["index"] = f.index;
  j["key"] = response.result().key();
  out << (f.json ? j.dump() + "\n" : PointText(j));
  return absl::OkStatus();
}

// export's format: --format when given, else the suffix of --out (.csv or
// .json, any case).
absl::StatusOr<std::string> ExportFormat(const std::string& format, const std::string& out_file) {
  if (format != "table") {  // given
    if (absl::Status s = CheckFormat(format, {"csv", "json"}); !s.ok()) return s;
    return format;
  }
  const std::string suffix = absl::AsciiStrToLower(std::filesystem::path(out_file).extension().string());
  if (suffix == ".csv" || suffix == ".json") return suffix.substr(1);
  return absl::InvalidArgumentError(
      out_file.empty() ? "export needs --format csv or json (or --out FILE.csv / FILE.json)"
                       : absl::StrCat("--out ", out_file,
                                      ": cannot tell the format from the suffix; give --format "
                                      "csv or json"));
}

absl::Status Export(const ServiceFlags& f, std::ostream& out) {
  absl::StatusOr<std::string> format = ExportFormat(f.format, f.out_file);
  if (!format.ok()) return format.status();
  absl::StatusOr<Results> c = OpenResults(f);
  if (!c.ok()) return c.status();
  v1::SweepSpec spec;
  absl::StatusOr<v1::SweepStatus> s = GetStatus(*c->source, f.sweep_id, &spec);
  if (!s.ok()) return s.status();
  absl::StatusOr<std::vector<ExportedPoint>> points = ExportAll(*c->source, f.sweep_id);
  if (!points.ok()) return points.status();
  if (*format == "csv") return Emit(out, ExportCsv(*points), f.out_file);
  absl::StatusOr<std::string> json = ExportJson(spec, *points);
  if (!json.ok()) return json.status();
  return Emit(out, *json, f.out_file);
}

absl::Status PlotCommand(const ServiceFlags& f, std::ostream& out) {
  if (f.out_file.empty()) return absl::InvalidArgumentError("plot needs --out FILE");
  absl::StatusOr<std::map<std::string, std::string>> where = ParseWhere(f.where);
  if (!where.ok()) return where.status();
  PlotOptions options = f.plot;
  options.where = *std::move(where);
  absl::StatusOr<Results> c = OpenResults(f);
  if (!c.ok()) return c.status();
  if (absl::Status s = RenderPlot(*c->source, f.sweep_id, options, f.out_file); !s.ok()) return s;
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

void AddConnectionFlags(CLI::App* sub, ConnectionOptions* connection) {
  sub->add_option("--server", connection->server,
                  "Coordinator address host:port (default $CLPSWEEP_SERVER or 127.0.0.1:7461)");
  sub->add_option("--token-file", connection->token_file,
                  "File holding the client token (default: $CLPSWEEP_CLIENT_TOKEN, which holds "
                  "the token itself; make one with `openssl rand -hex 32 > client.token`)");
  sub->add_option("--tls-ca", connection->tls_ca_file,
                  "PEM CA certificate: connect with TLS and verify the server");
  sub->add_option("--tls-server-name", connection->tls_server_name,
                  "Name to check in the server certificate");
}

void AddSweepSpecOptions(CLI::App* sub, std::string* spec_file, std::string* preset, bool* quick,
                         const std::string& preset_note) {
  sub->add_option("spec", *spec_file, "Sweep spec file (docs/SWEEP-FORMAT.md)");
  sub->add_option("--preset", *preset,
                  absl::StrCat("A shipped preset instead of a file: ",
                               absl::StrJoin(PresetNames(), ", "), preset_note));
  sub->add_flag("--quick", *quick, "The preset's quick variant (fewer cycles and points)");
}

void AddServiceCommands(CLI::App& app, Action* action, std::ostream& out) {
  auto f = std::make_shared<ServiceFlags>();
  auto connection_options = [f](CLI::App* sub) { AddConnectionFlags(sub, &f->connection); };
  // The commands that only read results: a coordinator's, or a file's.
  auto results_options = [f, connection_options](CLI::App* sub) {
    sub->add_option("--db", f->db,
                    "Read this database file instead of a coordinator (a `clpsweep run` "
                    "folder's clpsweep.db): read-only and in process, no server or token");
    connection_options(sub);
  };
  auto bind = [action, f, &out](CLI::App* sub,
                                absl::Status (*run)(const ServiceFlags&, std::ostream&)) {
    sub->callback([action, f, run, &out] { *action = [f, run, &out] { return run(*f, out); }; });
  };

  // The connection may also be given before the command, for every command
  // that talks to a coordinator: `clpsweep --server HOST:7461 list`.
  connection_options(&app);

  CLI::App* submit = app.add_subcommand("submit", "Submit a sweep spec (JSON) to a coordinator");
  AddSweepSpecOptions(submit, &f->spec_file, &f->preset, &f->quick, "");
  submit->add_flag("--wait", f->wait, "Follow the sweep to its end");
  submit->add_flag("--json", f->json, "Print the accepted sweep's status as JSON");
  connection_options(submit);
  bind(submit, Submit);

  CLI::App* list = app.add_subcommand("list", "List sweeps, newest first");
  list->add_option("--limit", f->limit, "At most this many")->capture_default_str();
  list->add_flag("--json", f->json, "Print JSON");
  results_options(list);
  bind(list, List);

  CLI::App* stats =
      app.add_subcommand("stats", "Show the coordinator's job counts, ingest rate and workers");
  stats->add_flag("--json", f->json, "Print JSON (the fields of clpsweep.v1.GetStatsResponse)");
  connection_options(stats);
  bind(stats, Stats);

  CLI::App* status = app.add_subcommand("status", "Show a sweep's state and counts");
  AddSweepId(status, f.get());
  status->add_flag("--json", f->json,
                   "Print JSON: state, points_total, points_done, points_ok, points_singular, "
                   "points_diverged, points_failed, points_unreachable, points_cached");
  results_options(status);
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
  surface
      ->add_option(
          "--x", f->x_axis,
          "Axis across: robot, resolver, r, rho, w0, link_scale, dls_lambda, gp_gain (w_over_w0)")
      ->required();
  surface->add_option("--y", f->y_axis, "Second axis (w_over_w0 for spectrum)");
  surface->add_option("--where", f->where,
                      "Fix an axis: AXIS=VALUE (repeatable); robot=3 (or 3R) is the arms of 3 "
                      "joints, robot=#1 the second robot of the sweep file (from 0)");
  surface->add_option("--format", f->format, "table, csv or json")->capture_default_str();
  surface->add_option("--out", f->out_file, "Write to this file instead of stdout");
  results_options(surface);
  bind(surface, Surface);

  CLI::App* table =
      app.add_subcommand("table", "The fits of a sweep: (21) per point, (22) per robot");
  AddSweepId(table, f.get());
  table->add_option("--format", f->format, "table, csv or json")->capture_default_str();
  table->add_option("--out", f->out_file, "Write to this file instead of stdout");
  results_options(table);
  bind(table, Table);

  CLI::App* point =
      app.add_subcommand("point", "One point of a sweep, with spectrum and phase plane");
  AddSweepId(point, f.get());
  point->add_option("index", f->index, "Point index in the sweep")->required()->check(Int64Text(0));
  point->add_flag("--json", f->json,
                  "Everything as one line of JSON: spectra, phase planes and responses too "
                  "(default: a readable summary)");
  results_options(point);
  bind(point, Point);

  CLI::App* exp = app.add_subcommand("export", "Every point of a sweep as CSV or JSON");
  AddSweepId(exp, f.get());
  exp->add_option("--format", f->format, "csv or json (default: from the --out suffix)");
  exp->add_option("--out", f->out_file, "Write to this file instead of stdout");
  results_options(exp);
  bind(exp, Export);

  CLI::App* plot_command =
      app.add_subcommand("plot", "Draw a figure or table of a sweep (gnuplot)");
  AddSweepId(plot_command, f.get());
  plot_command
      ->add_option("--kind", f->plot.kind,
                   "phase (Fig. 3), dims (Fig. 4), lyapunov (lambda_1 against r), bode "
                   "(Figs. 5-8), spectrum or spectrum3d "
                   "(Figs. 9-10), fractional-table (Tables I-IV), dclaw-table (Table V), map "
                   "(a regime map, rebuilt from the points stored)")
      ->required();
  plot_command->add_option("--out", f->out_file, "Output: .png or .svg (tables: .md or .csv)")
      ->required();
  plot_command->add_option("--index", f->plot.index, "phase: the point's index (from 0)")
      ->capture_default_str();
  plot_command->add_option("--robot", f->plot.robot,
                           "dims: the robots drawn (default every one); bode, spectrum, map: the "
                           "robot (default the first). By joints (3 or 3R) or by place in the "
                           "sweep's robots from 0 (#1)");
  plot_command
      ->add_option("--joint", f->plot.joint,
                   "dims: one joint (default every joint); spectrum, map: the joint (default "
                   "1). Joints count from 1, at the base")
      ->check(CLI::Range(0, 4096));
  plot_command->add_option("--where", f->where,
                           "dims, spectrum: fix an axis, AXIS=VALUE (repeatable), e.g. rho=0.1");
  plot_command->add_option("--x", f->plot.map_x, "map: the axis across")->capture_default_str();
  plot_command->add_option("--y", f->plot.map_y, "map: the axis up")->capture_default_str();
  plot_command->add_option("--metric", f->plot.map_metric, "map: the metric")
      ->capture_default_str();
  plot_command->add_flag("--chaotic", f->plot.map_chaotic,
                         "map: CHAOTIC against PERIODIC and UNSETTLED together");
  results_options(plot_command);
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
}

}  // namespace clpsweep::client
