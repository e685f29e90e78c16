// The coordinator's durable state: sweeps, their points, jobs, leases and
// results, behind an interface so tests can use an in-memory database and a
// fake clock (every time is passed in as `now`, Unix seconds).
//
// Contract shared by every implementation:
// - Each method is atomic: it takes effect whole or not at all, and a crash
//   at any moment leaves the state of before or after the call.
// - A point's result is stored once, under its key; a second result for the
//   same key is ignored, so it lands exactly once whatever workers retry.
// - A lease is identified by its fencing token, unique and increasing over
//   the store's whole life, and held by the worker it was leased to; a call
//   carrying a token that is not the job's current lease, or from another
//   worker, is refused with FAILED_PRECONDITION and changes nothing.
// - Errors: NOT_FOUND for an unknown sweep, job or point; FAILED_PRECONDITION
//   for a stale lease; UNAVAILABLE / DATA_LOSS / INTERNAL from the database.
// Thread safety: any thread may call any method. Implementations serialise
// writes; reads need not wait for writes, nor for each other.
#ifndef CLPSWEEP_SERVER_STORE_H_
#define CLPSWEEP_SERVER_STORE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "engine/point.h"
#include "engine/sweep.h"

namespace clpsweep::server {

enum class SweepState { kPending, kRunning, kDone, kCancelled, kFailed };
absl::string_view SweepStateName(SweepState state);  // "PENDING", "RUNNING", ...

struct SweepInfo {
  int64_t id = 0;
  std::string name;
  SweepState state = SweepState::kPending;
  int64_t points_total = 0;        // the grid's, those still to write included
  int64_t points_to_write = 0;     // not written yet (Store::AppendPoints): in no job yet
  int64_t points_done = 0;         // with a stored result (cached included)
  int64_t points_failed = 0;       // FAILED among the done
  int64_t points_singular = 0;     // SINGULAR among the done
  int64_t points_diverged = 0;     // DIVERGED among the done
  int64_t points_unreachable = 0;  // UNREACHABLE among the done (holes, never run)
  int64_t points_cached = 0;       // already stored when the sweep was created
  int64_t jobs_total = 0;
  int64_t jobs_done = 0;       // finished or failed
  int64_t jobs_cancelled = 0;  // cancelled before they finished
  double created_at = 0;
  double updated_at = 0;
};

// What a sweep is made of when it is created.
struct NewSweep {
  std::string name;
  // The submitted spec, opaque to the store (the coordinator keeps the wire
  // message clpsweep.v1.SweepSpec here, returned verbatim to workers).
  std::string spec;
  std::vector<engine::SweepPoint> points;  // validated, with keys
  int points_per_job = 4;                  // >= 1
  // > 0: the sweep is created without points (`points` empty), and this
  // many, its grid's, are written afterwards by AppendPoints, a piece at a
  // time: a sweep too large to write in one transaction. They count in its
  // points_total from the start, so it is not done before they are written.
  int64_t points_to_write = 0;
};

// A sweep with points still to write, and how many.
struct SweepToWrite {
  int64_t sweep_id = 0;
  int64_t points = 0;
};

// A point as stored in a sweep: its place in the grid and its key.
struct PointRef {
  int64_t index = 0;
  int robot_index = 0;  // into the sweep's robots (its joints: `joints`)
  int resolver = 0;     // index into the sweep's resolvers
  int joints = 0;
  engine::ResolverKind resolver_kind = engine::ResolverKind::kClp;
  double r = 0, rho = 0, w0 = 0;
  double link_scale = 1;  // the robot's links times this
  // The resolver's parameter at the point: set for a DLS (GP) point stored
  // by a build of schema 4 on; unset, the resolver's own in the spec.
  std::optional<double> dls_lambda, gp_gain;
  std::string key;

  // Where the point is, for engine::SweepPointSpec.
  engine::PointPlace Place() const {
    return {.r = r,
            .rho = rho,
            .w0 = w0,
            .link_scale = link_scale,
            .dls_lambda = dls_lambda,
            .gp_gain = gp_gain};
  }
};

struct LeasedJob {
  int64_t job_id = 0;
  int64_t lease_token = 0;
  std::string worker_id;  // the worker it was leased to
  int64_t sweep_id = 0;
  std::string spec;  // NewSweep::spec of its sweep
  std::vector<PointRef> points;
  int attempt = 0;  // 1 for the first lease
};

struct JobLease {
  int64_t job_id = 0;
  int64_t lease_token = 0;
};

struct KeyedResult {
  std::string key;
  engine::PointResult result;
};

// One job's results, as CompleteJob takes them.
struct JobResults {
  int64_t job_id = 0;
  int64_t lease_token = 0;
  std::string worker_id;
  std::vector<KeyedResult> results;
};

// A point of a sweep with its result, if it has one yet.
struct StoredPoint {
  PointRef ref;
  std::optional<engine::PointResult> result;
};

struct StoreOptions {
  int max_attempts = 3;  // leases of a job before its points are stored FAILED
  // At open, SQLite's integrity_check (every index against its table too:
  // minutes for a large file) instead of its quick_check.
  bool full_check = false;
  // Connections of their own for the calls that only read (a file database
  // in WAL mode serves them beside the writer), so that a long read waits
  // for no commit and holds up no write. 0: every call on one connection
  // (always so for ":memory:").
  int read_connections = 4;
  // WAL pages past which a thread of the store's copies the WAL into the
  // file (a checkpoint), beside the commits rather than in one of them; a
  // commit checkpoints itself past four times as many, should that thread
  // fall behind. 8192 pages (32 MiB) rather than SQLite's 1000: a page that
  // many commits rewrite in between (a sweep's row, the jobs' indexes) is
  // copied once. Must be >= 1.
  int checkpoint_pages = 8192;
  // Told, before a file of an older schema is migrated, its version and
  // the one it is migrated to (a large file takes a while: 30-50 s for
  // 1,000,000 points from version 8 to 9). Unset: nothing is told.
  std::function<void(int64_t from, int64_t to)> on_migrate;
};

// The values a sweep's points take on the axes a surface reads them by.
struct SweepAxes {
  std::vector<std::pair<int, int>> robots;  // (robot index, its joints), ascending
  std::vector<std::pair<int, engine::ResolverKind>> resolvers;  // (resolver index, its kind)
  std::vector<double> r, rho, w0;                               // each ascending, without repeats
};

// Which of a sweep's points to read: those at one of the values listed for
// each of r, rho and w0 (values as SweepAxes holds them, compared exactly);
// an axis without a list takes any value.
struct PointSelection {
  std::optional<std::vector<double>> r, rho, w0;
};
using PointSelector = std::function<PointSelection(const SweepAxes&)>;

// Counts for operators.
struct StoreStats {
  int64_t jobs_queued = 0, jobs_leased = 0, jobs_done = 0, jobs_failed = 0;
  int64_t leases_expired = 0;  // over the store's life
  int64_t results = 0;         // stored point results
};

class Store {
 public:
  virtual ~Store() = default;

  // Creates the sweep with its points, splitting those without a stored
  // result (FAILED results do not count as stored) into jobs of
  // points_per_job, in index order. REQUIRES: !sweep.points.empty().
  virtual absl::StatusOr<SweepInfo> CreateSweep(const NewSweep& sweep, double now) = 0;
  // CreateSweep for a sweep made in pieces, so that its points are never
  // all held at once: points(sink) hands them to sink a chunk at a time,
  // in increasing index order (sweep.points is not read). Created whole or
  // not at all: an error from points, or a point out of order, leaves
  // nothing. points may be called more than once. This default gathers the
  // chunks and calls CreateSweep.
  using PointChunkSink = std::function<absl::Status(std::vector<engine::SweepPoint>& chunk)>;
  using PointSource = std::function<absl::Status(const PointChunkSink& sink)>;
  virtual absl::StatusOr<SweepInfo> CreateSweepFrom(const NewSweep& sweep,
                                                    const PointSource& points, double now);
  // Adds points to an existing sweep, queueing jobs (of the sweep's
  // points_per_job) for those without a stored result. Points whose key or
  // index the sweep already holds are skipped, so a retried call adds
  // nothing twice. FAILED_PRECONDITION for a cancelled sweep, or one with
  // points still to write.
  virtual absl::StatusOr<SweepInfo> AddPoints(int64_t sweep_id,
                                              const std::vector<engine::SweepPoint>& points,
                                              double now) = 0;
  // Writes some of the points a sweep was created without
  // (NewSweep::points_to_write), queueing jobs for those without a stored
  // result as CreateSweep does. `points` are the sweep's next ones: numbered
  // on from its last point without a gap, and no more than it has to write.
  // It writes them up to the end of the last whole job among them (all of
  // them when they are the sweep's last), so that each call starts a job of
  // its own and the jobs are those of the sweep written at once; returns how
  // many it wrote: 0 when they end no job (give them again with more).
  // FAILED_PRECONDITION for a cancelled sweep, points out of turn, or more
  // than are to write.
  virtual absl::StatusOr<int64_t> AppendPoints(int64_t sweep_id,
                                               const std::vector<engine::SweepPoint>& points,
                                               double now) = 0;
  // The sweeps not cancelled with points still to write, oldest first.
  virtual absl::StatusOr<std::vector<SweepToWrite>> SweepsToWrite() = 0;
  virtual absl::StatusOr<SweepInfo> GetSweep(int64_t sweep_id) = 0;
  virtual absl::StatusOr<std::string> GetSweepSpec(int64_t sweep_id) = 0;
  // Newest first, at most `limit`.
  virtual absl::StatusOr<std::vector<SweepInfo>> ListSweeps(int limit) = 0;
  // Cancels every job of the sweep not yet done (leased ones too: their
  // results will be refused). Cancelling a finished sweep changes nothing.
  virtual absl::StatusOr<SweepInfo> CancelSweep(int64_t sweep_id, double now) = 0;

  // First requeues every lease expired at `now` (an attempt used; at
  // max_attempts its points are stored FAILED with the reason), then leases
  // up to max_jobs queued jobs, oldest sweep first, each with a fresh fencing
  // token valid until now + ttl. max_points > 0 stops adding jobs once the
  // points leased reach it (at least one job is leased if any is queued).
  virtual absl::StatusOr<std::vector<LeasedJob>> LeaseJobs(const std::string& worker_id,
                                                           int max_jobs, int max_points, double now,
                                                           double ttl) = 0;
  // Extends each lease still current and held by worker_id to now + ttl;
  // returns the others (expired and re-leased, done, cancelled, or another
  // worker's).
  virtual absl::StatusOr<std::vector<JobLease>> Heartbeat(const std::string& worker_id,
                                                          const std::vector<JobLease>& leases,
                                                          double now, double ttl) = 0;
  // Stores the job's results and marks it done, if `token` is its current,
  // unexpired lease; FAILED_PRECONDITION otherwise. A repeat of the call
  // that completed the job (same token) returns OK and changes nothing, so
  // a worker may retry an upload whose reply it never saw. Results for keys outside
  // the job, or two for one key, are refused with INVALID_ARGUMENT, and a
  // job's every point must have a result.
  virtual absl::Status CompleteJob(int64_t job_id, int64_t lease_token,
                                   const std::string& worker_id,
                                   const std::vector<KeyedResult>& results, double now) = 0;
  // CompleteJob for each job, its status in the job's place: each stored
  // or refused on its own, as alone. A store may commit them together.
  virtual std::vector<absl::Status> CompleteJobs(const std::vector<JobResults>& jobs, double now) {
    std::vector<absl::Status> statuses;
    statuses.reserve(jobs.size());
    for (const JobResults& job : jobs) {
      statuses.push_back(CompleteJob(job.job_id, job.lease_token, job.worker_id, job.results, now));
    }
    return statuses;
  }
  // Gives the job back. release: unrun (the worker is shutting down), no
  // attempt used; otherwise an attempt is used and at max_attempts its
  // points are stored FAILED with `error`.
  virtual absl::Status FailJob(int64_t job_id, int64_t lease_token, const std::string& worker_id,
                               const std::string& error, bool release, double now) = 0;
  // The job as its latest lease handed it out (lease_token and worker_id of
  // that lease, 0 and "" before the first; attempt the attempts used), in
  // whatever state it is now. NOT_FOUND for an unknown job.
  virtual absl::StatusOr<LeasedJob> GetJob(int64_t job_id) = 0;

  // Every point of the sweep in index order; with_arrays false leaves the
  // spectra, phase planes and response bands out (cheap surfaces).
  virtual absl::StatusOr<std::vector<StoredPoint>> GetSweepPoints(int64_t sweep_id,
                                                                  bool with_arrays) = 0;
  // A page of an export: the sweep's points of index > after_index, in
  // index order, with their arrays, at most max_points of them and no more
  // once those read hold max_bytes of arrays (at least one, when any is
  // left). Empty past the sweep's last point; NOT_FOUND for an unknown sweep.
  virtual absl::StatusOr<std::vector<StoredPoint>> GetSweepPointsPage(int64_t sweep_id,
                                                                      int64_t after_index,
                                                                      int max_points,
                                                                      int64_t max_bytes) = 0;
  // The sweep's points at the values select(axes) picks from its axes, in
  // index order, and those axes in *axes, both from one snapshot: a read
  // that costs in proportion to the points selected (a surface's), not to
  // the sweep. This default reads every point (GetSweepPoints).
  virtual absl::StatusOr<std::vector<StoredPoint>> GetSweepPointsAt(int64_t sweep_id,
                                                                    const PointSelector& select,
                                                                    bool with_arrays,
                                                                    SweepAxes* axes);
  virtual absl::StatusOr<StoredPoint> GetPoint(int64_t sweep_id, int64_t index) = 0;
  // One past the largest index of the sweep's points (0 when it has none):
  // where the points an extension adds are numbered from. NOT_FOUND for an
  // unknown sweep. This default reads every point (GetSweepPoints).
  virtual absl::StatusOr<int64_t> NextPointIndex(int64_t sweep_id);
  virtual absl::StatusOr<StoreStats> Stats() = 0;
};

// Opens (creating if needed) the SQLite database at `path` (":memory:" for
// tests) in WAL mode, creating or checking the schema. FAILED_PRECONDITION
// for a database of another schema version.
absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStore(const std::string& path,
                                                       const StoreOptions& options);

// Opens an existing database file to read it without a coordinator
// (`clpsweep --db FILE`): SQLITE_OPEN_READONLY, so nothing is ever written
// to it, not even a migration, and no lock is taken. NOT_FOUND for a
// missing file (none is created); FAILED_PRECONDITION for a file that is not
// a clpsweep database, or of another schema version (an older one says to
// open it once with `clpsweep run` or clpsweep-server, which migrate it);
// DATA_LOSS for a schema or pages not the store's. The write methods fail.
absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStoreReadOnly(const std::string& path);

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_STORE_H_
