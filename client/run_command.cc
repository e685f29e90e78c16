// `clpsweep run`: a whole sweep on this machine. The one command that links
// the coordinator (and with it SQLite and the HTTP server) and the worker;
// every other command only talks to a coordinator.
#include <signal.h>
#include <unistd.h>

#include <filesystem>
#include <memory>
#include <optional>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/boundaries.h"
#include "client/commands.h"
#include "client/connection.h"
#include "client/figures.h"
#include "client/formats.h"
#include "client/interrupt.h"
#include "client/map_sweep.h"
#include "client/presets.h"
#include "client/progress.h"
#include "client/queries.h"
#include "client/run_ui.h"
#include "common/file.h"
#include "common/log.h"
#include "common/secrets.h"
#include "engine/sweep.h"
#include "proto/convert.h"
#include "server/embedded.h"
#include "worker/worker.h"

namespace clpsweep::client {
namespace {

struct RunFlags {
  std::string spec_file, preset;
  bool quick = false, no_plots = false;
  std::string db, out_dir = "clpsweep-out";
  int threads = 0;
  std::string lockstep = "auto";  // worker::ParseLockstepFlag
  bool ui = false;  // run --ui: the dashboard on loopback (client/run_ui.h)
  int ui_port = 0;
};

// A whole sweep on this machine: an embedded coordinator on a loopback port
// with fresh tokens, a local worker on every core, and the same RPCs as the
// distributed service.
absl::Status Run(const RunFlags& f, std::ostream& out) {
  worker::WorkerOptions worker_options;
  if (absl::Status s = worker::ParseLockstepFlag(f.lockstep, &worker_options); !s.ok()) return s;
  absl::StatusOr<v1::SweepSpec> spec = LoadSweepSpec(f.spec_file, f.preset, f.quick);
  if (!spec.ok()) return spec.status();
  // What the coordinator would refuse is refused before the folder and the
  // database are made, so that a refused sweep leaves nothing behind.
  if (absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(*spec); !sweep.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("invalid sweep: ", sweep.status().message()));
  } else if (absl::Status expanded =
                 engine::ExpandSweep(*sweep, server::CoordinatorOptions().limits).status();
             !expanded.ok()) {
    return expanded;
  }
  std::error_code error;
  std::filesystem::create_directories(f.out_dir, error);
  if (error) {
    return absl::PermissionDeniedError(
        absl::StrCat("cannot create ", f.out_dir, ": ", error.message()));
  }
  const std::string db =
      f.db.empty() ? (std::filesystem::path(f.out_dir) / "clpsweep.db").string() : f.db;
  SetLogOptions("clpsweep run", /*verbose=*/false);
  if (f.ui) {
    // The dashboard takes SIGINT and SIGTERM (client/run_ui.h): blocked
    // before the coordinator's threads start, so that every thread inherits
    // the mask and the dashboard's watcher is the one that sees them.
    sigset_t signals;
    sigemptyset(&signals);
    sigaddset(&signals, SIGINT);
    sigaddset(&signals, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  } else {
    ExitOnInterrupt(db);
  }
  server::EmbeddedOptions options;
  options.db = db;
  options.coordinator.lease_ttl_s = 60;
  // One local worker and no network: jobs of 8 points where the sweep does
  // not say, leased a job per thread at a time, halve the service's share of
  // a run's CPU (2% -> 1% of a fig4 run by perf, against jobs of 2 leased
  // four per thread) and keep about as many points in hand.
  options.coordinator.default_points_per_job = 8;
  options.server.listen = "127.0.0.1:0";
  options.server.client_token = RandomToken();
  options.server.worker_token = RandomToken();
  absl::StatusOr<std::unique_ptr<server::EmbeddedCoordinator>> running =
      server::EmbeddedCoordinator::Start(options);
  if (!running.ok()) return running.status();
  const std::string address = (*running)->loopback_address();
  std::unique_ptr<RunDashboard> ui;
  if (f.ui) {
    absl::StatusOr<std::unique_ptr<RunDashboard>> started =
        RunDashboard::Start(&(*running)->coordinator(), &(*running)->clock(),
                            options.server.client_token, f.ui_port, out);
    if (!started.ok()) return started.status();
    ui = *std::move(started);
  }

  ConnectionOptions connection;
  connection.server = address;
  connection.token = options.server.client_token;
  absl::StatusOr<std::unique_ptr<Connection>> c = Connection::Open(connection);
  if (!c.ok()) return c.status();
  v1::SubmitSweepRequest request;
  *request.mutable_spec() = *spec;
  v1::SubmitSweepResponse response;
  grpc::Status submitted = (*c)->stub().SubmitSweep((*c)->Context().get(), request, &response);
  if (!submitted.ok()) return CallError(submitted, address);
  const int64_t id = response.sweep_id();
  if (response.status().points_to_write() > 0) {
    out << absl::StrFormat("sweep %d '%s': %d points (being stored), database %s\n", id,
                           spec->name(), response.status().points_total(), db);
  } else {
    out << absl::StrFormat("sweep %d '%s': %d points (%d cached), database %s\n", id,
                           spec->name(), response.status().points_total(),
                           response.status().points_cached(), db);
  }

  worker_options.coordinator = address;
  worker_options.token = options.server.worker_token;
  worker_options.threads = f.threads;
  // Two jobs a thread: its lanes take the next job's points while the last
  // points of one finish (a lone local worker starves no other).
  worker_options.jobs_per_thread = 2;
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
  // A preset's map adds points too (the regime-map preset).
  std::optional<SweepMapQuery> map_query;
  std::vector<RobotMap> maps;
  if (last.ok() && !f.preset.empty()) map_query = PresetMap(f.preset, f.quick);
  if (map_query) {
    out << "mapping the " << map_query->metric << " over " << map_query->x_axis << " and "
        << map_query->y_axis << " (to " << map_query->x_resolution << " m)\n";
    absl::StatusOr<std::vector<RobotMap>> learned = MapSweep(**c, id, *map_query, true);
    if (!learned.ok()) {
      last = learned.status();
    } else {
      maps = *std::move(learned);
      for (const RobotMap& m : maps) out << "  " << FormatRobotMap(m, *map_query) << "\n";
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
  std::vector<std::string> pictures, skipped;
  if (!f.preset.empty() && !f.no_plots) {
    if (absl::Status s = RenderPreset(**c, id, f.preset, f.out_dir, &pictures); !s.ok()) return s;
  } else if (!f.no_plots) {
    RenderSweep(**c, id, *spec, f.out_dir, &pictures, &skipped);
  }
  if (map_query) {
    if (absl::Status s = WriteMaps(maps, *map_query, f.out_dir, !f.no_plots, &pictures); !s.ok()) {
      return s;
    }
  }
  if (ui) ui->ServeUntilInterrupted(out);
  (*running)->Shutdown(1.0);
  out << absl::StrFormat("sweep %d %s: %d points done (%s)\n  results  %s\n  database %s\n", id,
                         StateName(last->state()), last->points_done(),
                         CountsText(CountsOf(*last)), csv, db);
  for (const std::string& picture : pictures) out << "  output   " << picture << "\n";
  for (const std::string& reason : skipped) out << "  skipped  " << reason << "\n";
  return absl::OkStatus();
}

}  // namespace

void AddRunCommand(CLI::App& app, Action* action, std::ostream& out) {
  auto f = std::make_shared<RunFlags>();
  CLI::App* run = app.add_subcommand(
      "run", "Run a whole sweep on this machine (embedded coordinator, local worker)");
  AddSweepSpecOptions(run, &f->spec_file, &f->preset, &f->quick, " (draws its plots)");
  run->add_flag("--no-plots", f->no_plots,
                "Skip the pictures and tables (a preset's, or those that fit the sweep's axes "
                "and analyses)");
  run->add_option("--db", f->db, "SQLite file (default OUT/clpsweep.db)");
  run->add_option("--out", f->out_dir, "Output folder")->capture_default_str();
  run->add_option("--threads", f->threads, "Worker threads (0: every core)")
      ->capture_default_str()
      ->check(CLI::Range(0, 4096));
  run->add_option("--lockstep", f->lockstep,
                  "How each worker thread runs its points: auto (in the lanes of the lockstep "
                  "kernel, the widest path this CPU runs), baseline, avx2 or avx512, off (one at "
                  "a time); the same bits every way")
      ->capture_default_str();
  run->add_flag("--ui", f->ui,
                "Serve the web dashboard on loopback while the sweep runs, and after it until "
                "Ctrl-C; prints an address that opens it signed in");
  run->add_option("--ui-port", f->ui_port, "With --ui: the dashboard's port (0: a free one)")
      ->capture_default_str()
      ->check(CLI::Range(0, 65535));
  run->callback([action, f, &out] { *action = [f, &out] { return Run(*f, out); }; });
}

}  // namespace clpsweep::client
