// The Store of store.h on SQLite: one connection in WAL mode for writes,
// guarded by a mutex, and a few more for reads (a file database only), each
// lent to one read call at a time, so that reads wait neither for commits
// nor for each other. A method that only reads is one transaction of its
// own on a read connection: a snapshot of what was committed when it
// began. Methods that write share transactions (group_commit.h): each is
// atomic, and durable once it returns OK (synchronous = FULL syncs the WAL
// at each commit), while concurrent writers, workers uploading results,
// share one commit and one sync.
//
// The pieces: sqlite_db.h (statements, SQLite's codes as status codes),
// sqlite_schema.h (the schema, from schema/*.sql, and its check),
// store_rows.h (BLOB arrays, result validation, reading a result's row) and
// group_commit.h. server/SCHEMA.md describes the schema for those who read
// the file directly: keep it in step with schema/, and add a migration
// (schema/to-vN.sql) for any change a reader of the old version would
// misread.
//
// Three choices keep results bit exact:
// - every float64 column is declared without a type. A REAL column has REAL
//   affinity, which stores a double with no fractional part as an integer
//   and so reads -0.0 back as +0.0; a column without a type stores the
//   double as given.
// - NaN is refused on the way in (SQLite would turn it into NULL); an absent
//   optional value is NULL.
// - arrays are BLOBs of little-endian float64 or int64, written and read
//   byte by byte, whatever the host's byte order.
//
// Derived state. A point of a sweep is settled when it has a result that no
// open (QUEUED or LEASED) job of that sweep may still replace: a non-FAILED
// result, or a FAILED one whose point is in no open job of the sweep (a
// FAILED result from an earlier sweep is retried by the new sweep's job, and
// the point is not done for that sweep until the retry ends). points_done
// and points_failed count settled points, and the sweep is DONE (FAILED when
// every settled result is FAILED) once every point is settled.
#include <fcntl.h>
#include <sqlite3.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/string_view.h"
#include "absl/synchronization/mutex.h"
#include "absl/types/span.h"
#include "common/file.h"
#include "common/status_macros.h"
#include "engine/point.h"
#include "engine/simulate.h"
#include "engine/sweep.h"
#include "server/group_commit.h"
#include "server/sqlite_db.h"
#include "server/sqlite_schema.h"
#include "server/store.h"
#include "server/store_rows.h"
#include "server/sweep_recount.h"

// The condition "sweep_points.point_key is `param`", written so that SQLite
// finds the rows through sweep_points_by_key, which indexes the key's first
// 16 hex digits (schema 7) rather than all 64: an index a quarter the size,
// which a sweep of a million points fills in random order. The + keeps
// SQLite from putting `param` for point_key into the first term, which
// would then no longer name the index's expression (a scan of every point).
#define CLPSWEEP_POINT_KEY_IS(param) \
  "substr(point_key, 1, 16) = substr(" param ", 1, 16) AND +point_key = " param

// The points of job ?1 (sp), in index order, each with its result (r), if
// any: the rows of its sweep in the job's range that name the job.
#define CLPSWEEP_FROM_JOB_POINTS                                                        \
  " FROM jobs j CROSS JOIN sweep_points sp ON sp.sweep_id = j.sweep_id"                 \
  " AND sp.idx BETWEEN j.first_idx AND j.last_idx"                                      \
  " LEFT JOIN results r ON r.point_id = sp.point_id WHERE j.id = ?1 AND sp.job_id = ?1" \
  " ORDER BY sp.idx"

namespace clpsweep::server {

absl::string_view SweepStateName(SweepState state) {
  switch (state) {
    case SweepState::kPending:
      return "PENDING";
    case SweepState::kRunning:
      return "RUNNING";
    case SweepState::kDone:
      return "DONE";
    case SweepState::kCancelled:
      return "CANCELLED";
    case SweepState::kFailed:
      return "FAILED";
  }
  return "UNKNOWN";
}

absl::StatusOr<SweepInfo> Store::CreateSweepFrom(const NewSweep& sweep, const PointSource& points,
                                                 double now) {
  NewSweep whole = sweep;
  whole.points.clear();
  absl::Status s = points([&](std::vector<engine::SweepPoint>& chunk) {
    for (engine::SweepPoint& p : chunk) whole.points.push_back(std::move(p));
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return CreateSweep(whole, now);
}

absl::StatusOr<int64_t> Store::NextPointIndex(int64_t sweep_id) {
  absl::StatusOr<std::vector<StoredPoint>> all = GetSweepPoints(sweep_id, false);
  if (!all.ok()) return all.status();
  int64_t next = 0;
  for (const StoredPoint& p : *all) next = std::max(next, p.ref.index + 1);
  return next;
}

absl::StatusOr<std::vector<StoredPoint>> Store::GetSweepPointsAt(int64_t sweep_id,
                                                                 const PointSelector& select,
                                                                 bool with_arrays,
                                                                 SweepAxes* axes) {
  absl::StatusOr<std::vector<StoredPoint>> all = GetSweepPoints(sweep_id, with_arrays);
  if (!all.ok()) return all.status();
  std::set<std::pair<int, int>> robots;
  std::set<std::pair<int, engine::ResolverKind>> resolvers;
  std::set<double> r, rho, w0;
  for (const StoredPoint& p : *all) {
    robots.insert({p.ref.robot_index, p.ref.joints});
    resolvers.insert({p.ref.resolver, p.ref.resolver_kind});
    r.insert(p.ref.r);
    rho.insert(p.ref.rho);
    w0.insert(p.ref.w0);
  }
  *axes = {.robots = {robots.begin(), robots.end()},
           .resolvers = {resolvers.begin(), resolvers.end()},
           .r = {r.begin(), r.end()},
           .rho = {rho.begin(), rho.end()},
           .w0 = {w0.begin(), w0.end()}};
  const PointSelection selection = select(*axes);
  const auto in = [](const std::optional<std::vector<double>>& chosen, double v) {
    return !chosen || std::find(chosen->begin(), chosen->end(), v) != chosen->end();
  };
  std::vector<StoredPoint> points;
  for (StoredPoint& p : *all) {
    if (in(selection.r, p.ref.r) && in(selection.rho, p.ref.rho) && in(selection.w0, p.ref.w0)) {
      points.push_back(std::move(p));
    }
  }
  return points;
}

namespace {

constexpr int kBusyTimeoutMs = 5000;
// How far past StoreOptions::checkpoint_pages the WAL grows before the
// writer checkpoints in its own commit, as SQLite would, should the
// checkpoint thread fall behind or fail.
constexpr int kInlineCheckpointFactor = 4;
// The most calls one group commit holds, so the first of them waits at most
// for this many others.
constexpr size_t kMaxGroupCalls = 64;

engine::PointResult FailedResult(const std::string& error) {
  engine::PointResult result;
  result.status = engine::PointStatus::kFailed;
  result.error = error;
  return result;
}

bool IsFinite(double v) { return std::isfinite(v); }

absl::Status CheckNow(double now) {
  if (!IsFinite(now)) return absl::InvalidArgumentError("now is not finite");
  return absl::OkStatus();
}

// Sweep state from the settled counts (see the file comment).
SweepState DeriveState(bool cancelled, int64_t total, int64_t done, int64_t failed,
                       bool any_leased) {
  if (cancelled) return SweepState::kCancelled;
  if (done == total) return failed == total ? SweepState::kFailed : SweepState::kDone;
  if (done > 0 || any_leased) return SweepState::kRunning;
  return SweepState::kPending;
}

// points_done and points_failed from the counts of sweep_counts (or of a
// recount): settled are the points with a result no open job of the sweep
// may still replace, those whose job failed for good without a result, and
// the unreachable ones, which have no results row and are done from the
// start.
void SettleCounts(int64_t with_result, int64_t failed, int64_t failed_open,
                  int64_t failed_no_result, SweepInfo* info) {
  info->points_done = with_result - failed_open + failed_no_result + info->points_unreachable;
  info->points_failed = failed - failed_open + failed_no_result;
}

// A change to a sweep's row of sweep_counts (its columns, in order).
struct CountDelta {
  int64_t points = 0, cached = 0, unreachable = 0, with_result = 0, failed = 0, singular = 0,
          diverged = 0, failed_open = 0, failed_no_result = 0, jobs = 0, jobs_leased = 0,
          jobs_closed = 0, jobs_cancelled = 0;
};

// Counts that several writes of one call change, written with one UPDATE a
// sweep (AddCounts) when the call is done writing rather than one a write.
struct CountBatch {
  std::map<int64_t, CountDelta> deltas;  // by sweep id
  // Whether a sweep had points without a result in a FAILED job, as read
  // before the batch began. The batch's writes only lower that count, so a
  // stale true costs a needless look at a point's job, never a wrong count.
  std::map<int64_t, bool> had_failed_no_result;
};

// CountDelta's fields in the order of sweep_counts' columns, as AddCounts
// binds them.
constexpr int64_t CountDelta::*kCountFields[] = {
    &CountDelta::points,      &CountDelta::cached,         &CountDelta::unreachable,
    &CountDelta::with_result, &CountDelta::failed,         &CountDelta::singular,
    &CountDelta::diverged,    &CountDelta::failed_open,    &CountDelta::failed_no_result,
    &CountDelta::jobs,        &CountDelta::jobs_leased,    &CountDelta::jobs_closed,
    &CountDelta::jobs_cancelled};

void AddDelta(const CountDelta& d, CountDelta* into) {
  for (int64_t CountDelta::*field : kCountFields) into->*field += d.*field;
}

// n points of a sweep gaining (n < 0: losing) a result of this status.
void CountResult(absl::string_view status, int64_t n, CountDelta* d) {
  d->with_result += n;
  if (status == "FAILED") d->failed += n;
  if (status == "SINGULAR") d->singular += n;
  if (status == "DIVERGED") d->diverged += n;
}

// What WritePoints has written of a sweep's new points and FinishPoints is
// still to turn into jobs, counts and axes.
struct PointsWritten {
  // The job being filled: its id (ids are given in order from the table's
  // next, so that its points can name it before its row is written), its
  // first and last point and how many it has; none while `open` is 0.
  int64_t next_job_id = 0;  // 0: not read yet
  int64_t job_first = 0, job_last = 0;
  int open = 0;
  CountDelta counts;
  std::set<std::pair<int, int>> robots;             // index, joints
  std::set<std::pair<int, std::string>> resolvers;  // index, kind
  std::set<double> r, rho, w0;
};

// What the store holds under a point's key (StoredKeys): the point id of
// the sweep_points rows holding it (0: none yet) and the status of its
// result, if any.
struct StoredKey {
  int64_t point_id = 0;
  std::optional<std::string> status;
};

// A sweep as the writes that add points to it read it.
struct SweepTakingPoints {
  int points_per_job = 1;
  int64_t points_to_write = 0;
};

// A point as CreateSweep and AddPoints take it: keyed, at finite places.
absl::Status CheckNewPoint(const engine::SweepPoint& p) {
  if (p.key.empty())
    return absl::InvalidArgumentError(absl::StrCat("point ", p.index, " has no key"));
  if (!IsFinite(p.r) || !IsFinite(p.rho) || !IsFinite(p.w0) || !IsFinite(p.link_scale) ||
      !IsFinite(p.dls_lambda.value_or(0)) || !IsFinite(p.gp_gain.value_or(0))) {
    return absl::InvalidArgumentError(absl::StrCat(
        "point ", p.index, ": r, rho, w0, link_scale, dls_lambda or gp_gain not finite"));
  }
  return absl::OkStatus();
}

// Whether a new point goes into a job: it runs (is reachable) and its key
// has no stored result, or a FAILED one to retry (`status`: the stored
// result's).
bool Queued(const engine::SweepPoint& p, const std::optional<std::string>& status) {
  return p.unreachable.empty() && !(status && *status != "FAILED");
}

bool IsOpen(absl::string_view job_state) { return job_state == "QUEUED" || job_state == "LEASED"; }

// A statement prepared for one use on `db`, finalized after it.
absl::StatusOr<Statement> PrepareOnce(sqlite3* db, const std::string& sql) {
  sqlite3_stmt* stmt = nullptr;
  const int rc = sqlite3_prepare_v2(db, sql.c_str(), static_cast<int>(sql.size()), &stmt, nullptr);
  if (rc != SQLITE_OK) {
    sqlite3_finalize(stmt);
    return SqliteStatus(rc, db, absl::StrCat("prepare ", absl::string_view(sql).substr(0, 72)));
  }
  return Statement(stmt, nullptr);
}

// A job's current lease, as read for a lease check.
struct JobRow {
  int64_t sweep_id = 0;
  std::string state;
  int64_t attempts = 0;
  std::optional<int64_t> lease_token;
  std::string worker_id;  // of the latest lease
  double lease_expires_at = 0;
};

// A point of a job and whether a result is stored for it.
struct JobPoint {
  PointRef ref;
  int64_t point_id = 0;           // sweep_points.point_id: its result's key in the store
  bool has_result = false;        // any result, FAILED included
  bool has_final_result = false;  // a non-FAILED result, which nothing replaces
};

// --- The store ------------------------------------------------------------

class SqliteStore : public Store {
 public:
  // lock_fd: the file's flock, released (closed) after the connection, or -1.
  SqliteStore(sqlite3* db, int lock_fd, const StoreOptions& options)
      : conn_(db), lock_fd_(lock_fd), options_(options), group_(&conn_, &mu_, kMaxGroupCalls) {}
  ~SqliteStore() override {
    StopCheckpoints();
    readers_.clear();
    conn_.Close();
    // Closing any descriptor of the file drops this process's POSIX locks
    // on it, SQLite's included: only once SQLite is done with it.
    if (lock_fd_ >= 0) ::close(lock_fd_);
  }

  // Opens options_.read_connections connections of their own on the file at
  // `path` for the read calls. REQUIRES: Init has succeeded on a file.
  absl::Status OpenReaders(const std::string& path);
  // Sets a read connection up: read-only, SQLite's waits, its own cache.
  absl::Status InitReader();
  // Moves the WAL's checkpoints off the commits: a thread of the store's
  // with a connection of its own on the file at `path` checkpoints once a
  // commit leaves the WAL past options_.checkpoint_pages. REQUIRES: Init has
  // succeeded on a file.
  absl::Status StartCheckpoints(const std::string& path);

  // Sets the connection up and creates or checks the schema.
  absl::Status Init(bool in_memory);
  // Sets a read-only connection up (OpenSqliteStoreReadOnly) and checks
  // the file's schema without changing anything.
  absl::Status InitReadOnly();

  absl::StatusOr<SweepInfo> CreateSweep(const NewSweep& sweep, double now) override;
  absl::StatusOr<SweepInfo> CreateSweepFrom(const NewSweep& sweep, const PointSource& points,
                                            double now) override;
  absl::StatusOr<SweepInfo> AddPoints(int64_t sweep_id,
                                      const std::vector<engine::SweepPoint>& points,
                                      double now) override;
  absl::StatusOr<int64_t> AppendPoints(int64_t sweep_id,
                                       const std::vector<engine::SweepPoint>& points,
                                       double now) override;
  absl::StatusOr<std::vector<SweepToWrite>> SweepsToWrite() override;
  absl::StatusOr<SweepInfo> GetSweep(int64_t sweep_id) override;
  absl::StatusOr<std::string> GetSweepSpec(int64_t sweep_id) override;
  absl::StatusOr<std::vector<SweepInfo>> ListSweeps(int limit) override;
  absl::StatusOr<SweepInfo> CancelSweep(int64_t sweep_id, double now) override;
  absl::StatusOr<std::vector<LeasedJob>> LeaseJobs(const std::string& worker_id, int max_jobs,
                                                   int max_points, double now, double ttl) override;
  absl::StatusOr<std::vector<JobLease>> Heartbeat(const std::string& worker_id,
                                                  const std::vector<JobLease>& leases, double now,
                                                  double ttl) override;
  absl::Status CompleteJob(int64_t job_id, int64_t lease_token, const std::string& worker_id,
                           const std::vector<KeyedResult>& results, double now) override;
  // Each job a call of its own, all queued at once: one commit for them.
  std::vector<absl::Status> CompleteJobs(const std::vector<JobResults>& jobs, double now) override;
  absl::Status FailJob(int64_t job_id, int64_t lease_token, const std::string& worker_id,
                       const std::string& error, bool release, double now) override;
  absl::StatusOr<LeasedJob> GetJob(int64_t job_id) override;
  absl::StatusOr<std::vector<StoredPoint>> GetSweepPoints(int64_t sweep_id,
                                                          bool with_arrays) override;
  absl::StatusOr<std::vector<StoredPoint>> GetSweepPointsPage(int64_t sweep_id, int64_t after_index,
                                                              int max_points,
                                                              int64_t max_bytes) override;
  absl::StatusOr<std::vector<StoredPoint>> GetSweepPointsAt(int64_t sweep_id,
                                                            const PointSelector& select,
                                                            bool with_arrays,
                                                            SweepAxes* axes) override;
  absl::StatusOr<StoredPoint> GetPoint(int64_t sweep_id, int64_t index) override;
  absl::StatusOr<int64_t> NextPointIndex(int64_t sweep_id) override;
  absl::StatusOr<StoreStats> Stats() override;

 private:
  // Runs body, which writes, in a group transaction (group_commit.h) and
  // returns what it returned once that transaction has committed; the
  // commit's error instead if the commit failed. body runs with mu_ held,
  // and may run more than once, so it must touch nothing but the database
  // and its own result.
  template <typename Body>
  auto Write(Body body) -> decltype(body());

  // Runs read(reader) on a free read connection, waiting for one when all
  // are lent; read(this) when the store has none.
  template <typename Read>
  auto OnReader(Read read) -> decltype(read(this));

  // Everything below runs with mu_ held.
  absl::Status Exec(const char* sql) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return conn_.Exec(sql); }
  absl::StatusOr<Statement> Prepare(const char* sql) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return conn_.Prepare(sql);
  }
  // Runs body in a transaction (BEGIN IMMEDIATE when write), committing when
  // it returns OK and rolling back otherwise.
  template <typename Body>
  auto Transact(bool write, Body body) -> decltype(body());

  // Creates the schema in an empty database (*created), or checks the
  // version of an existing one.
  absl::Status EnsureSchema(bool* created);
  // An existing file's schema against the store's, then SQLite's check of
  // the file (options_.full_check: integrity_check, else quick_check).
  // DATA_LOSS naming what is wrong.
  absl::Status CheckFile();
  absl::StatusOr<int64_t> Counter(const char* name);
  absl::Status AddToCounter(const char* name, int64_t delta);

  absl::StatusOr<SweepInfo> LoadSweepInfo(int64_t sweep_id);
  absl::StatusOr<std::string> GetSpecLocked(int64_t sweep_id);
  // NOT_FOUND for a sweep the store does not hold.
  absl::Status CheckSweepExists(int64_t sweep_id);
  // Inserts the points into the sweep and queues jobs of points_per_job for
  // those without a stored result. REQUIRES: points sorted by index, valid.
  absl::Status InsertPoints(int64_t sweep_id, const std::vector<const engine::SweepPoint*>& points,
                            int points_per_job, double now);
  // What the store holds under each point's key: its point id and result.
  absl::StatusOr<std::vector<StoredKey>> StoredKeys(
      const std::vector<const engine::SweepPoint*>& points);
  // InsertPoints in pieces: WritePoints for each piece, in index order,
  // then FinishPoints once. stored: StoredKeys(points), read after the
  // pieces before.
  absl::Status WritePoints(int64_t sweep_id, const std::vector<const engine::SweepPoint*>& points,
                           const std::vector<StoredKey>& stored, int points_per_job, double now,
                           PointsWritten* written);
  absl::Status FinishPoints(int64_t sweep_id, double now, PointsWritten* written);
  // The sweep that points are added to; NOT_FOUND for an unknown one,
  // FAILED_PRECONDITION for a cancelled one ("sweep N is cancelled; " then
  // `refused`).
  absl::StatusOr<SweepTakingPoints> LoadSweepTakingPoints(int64_t sweep_id,
                                                          absl::string_view refused);
  // NextPointIndex within the transaction under way.
  absl::StatusOr<int64_t> NextIndexLocked(int64_t sweep_id);
  // Inserts the sweep's row and its counts; its id.
  absl::StatusOr<int64_t> InsertSweep(const NewSweep& sweep, double now);
  // Writes the row of the job being filled, if any, and closes it.
  absl::Status InsertOpenJob(int64_t sweep_id, double now, PointsWritten* written);
  absl::StatusOr<JobRow> LoadJob(int64_t job_id);
  absl::Status CheckLease(int64_t job_id, const JobRow& job, int64_t token,
                          const std::string& worker_id, double now);
  absl::StatusOr<std::vector<JobPoint>> LoadJobPoints(int64_t job_id);
  // The same points with only their keys of their refs: what a completion
  // checks its results against.
  absl::StatusOr<std::vector<JobPoint>> LoadJobKeys(int64_t job_id);
  absl::Status TouchSweep(int64_t sweep_id, double now);
  absl::Status SetJobState(int64_t job_id, absl::string_view state, absl::string_view error,
                           double now);
  // Adds d to the sweep's row of sweep_counts.
  absl::Status AddCounts(int64_t sweep_id, const CountDelta& d);
  // Writes a batch's counts, one UPDATE a sweep, and empties it.
  absl::Status FlushCounts(CountBatch* batch);
  // What a closing job's points hold, rows of sweep_points each: with a
  // FAILED result, and with none.
  struct JobTally {
    int64_t failed = 0;
    int64_t without_result = 0;
  };
  // SetJobState from state `from` to `to`, and the sweep's counts with it
  // (into `batch` when given, for the caller to flush). A job that closes
  // reads its points' results for them, unless the caller knows them
  // (`tally`, as read in this transaction).
  // REQUIRES: the job is in `from` (QUEUED or LEASED).
  absl::Status MoveJob(int64_t job_id, int64_t sweep_id, absl::string_view from,
                       absl::string_view to, absl::string_view error, double now,
                       CountBatch* batch = nullptr, const JobTally* tally = nullptr);
  // The state of the job of sweep_id holding its point idx; empty for none.
  absl::StatusOr<std::string> JobStateOfPoint(int64_t sweep_id, int64_t idx);
  // What the store holds under a key, when the caller has read it in the
  // same transaction (LoadJobPoints), so StoreResult need not look again.
  enum class Held { kUnknown, kNothing, kFailed, kFinal };
  // Stores the result under the key's point id unless one is there (a
  // FAILED one gives way to a non-FAILED one); true when it wrote. Every
  // sweep holding the key has changed: their ids go into `touched` when
  // given (the caller touches each once), and are touched here otherwise.
  // The counts it changes go into `batch` when given (the caller flushes
  // it), and are written before it returns otherwise.
  absl::StatusOr<bool> StoreResult(int64_t point_id, const std::string& key,
                                   const engine::PointResult& result, double now,
                                   Held held = Held::kUnknown, std::set<int64_t>* touched = nullptr,
                                   CountBatch* batch = nullptr);
  // CompleteJob's write, in the transaction under way. REQUIRES: results
  // validated (ValidateResult).
  absl::Status CompleteJobLocked(int64_t job_id, int64_t lease_token, const std::string& worker_id,
                                 const std::vector<KeyedResult>& results, double now)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Marks the job FAILED with `error`, storing a FAILED result with it for
  // each of its points without a result.
  absl::Status FailJobForGood(int64_t job_id, int64_t sweep_id, const std::string& error,
                              double now);
  absl::Status ExpireLeases(double now);
  // key: the point's, for the messages.
  absl::StatusOr<std::vector<engine::JointMetrics>> LoadJoints(int64_t point_id,
                                                               const std::string& key,
                                                               int64_t count, bool with_arrays);
  // LYAPUNOV's row of a result (schema 3), if any; without the arrays, no
  // convergence curve.
  absl::Status StoreLyapunov(int64_t point_id, const engine::LyapunovResult& lyapunov);
  absl::StatusOr<std::optional<engine::LyapunovResult>> LoadLyapunov(int64_t point_id,
                                                                     const std::string& key,
                                                                     size_t joints,
                                                                     bool with_arrays);
  // The point of the current row of a kSelectSweepPoint* statement.
  absl::StatusOr<StoredPoint> ReadStoredPoint(const Statement& s, bool with_arrays);

  // The writer's WAL hook, after each commit: wakes the checkpoint thread.
  static int OnWalCommit(void* store, sqlite3* db, const char* name, int pages);
  void CheckpointLoop();
  void StopCheckpoints();

  absl::Mutex mu_;  // serialises every use of the connection
  SqliteConnection conn_ ABSL_GUARDED_BY(mu_);
  // Where StoreResult encodes a row's arrays (one a column of a row), kept
  // from row to row so that a row allocates nothing once they have grown.
  std::array<std::string, 11> row_blobs_ ABSL_GUARDED_BY(mu_);
  const int lock_fd_;
  const StoreOptions options_;
  GroupCommit group_;  // runs Write's bodies on conn_, under mu_

  // The read connections (each a SqliteStore without readers of its own),
  // and those not lent.
  std::vector<std::unique_ptr<SqliteStore>> readers_;
  absl::Mutex readers_mu_;
  absl::CondVar readers_cv_;
  std::vector<SqliteStore*> free_readers_ ABSL_GUARDED_BY(readers_mu_);

  // The checkpoint thread and its connection (none for ":memory:").
  sqlite3* checkpoint_db_ = nullptr;
  std::thread checkpointer_;
  absl::Mutex checkpoint_mu_;  // never held while taking mu_
  absl::CondVar checkpoint_cv_;
  bool checkpoint_due_ ABSL_GUARDED_BY(checkpoint_mu_) = false;
  bool stopping_ ABSL_GUARDED_BY(checkpoint_mu_) = false;
};

template <typename Read>
auto SqliteStore::OnReader(Read read) -> decltype(read(this)) {
  if (readers_.empty()) return read(this);
  SqliteStore* reader = nullptr;
  {
    absl::MutexLock lock(&readers_mu_);
    while (free_readers_.empty()) readers_cv_.Wait(&readers_mu_);
    reader = free_readers_.back();
    free_readers_.pop_back();
  }
  auto result = read(reader);
  {
    absl::MutexLock lock(&readers_mu_);
    free_readers_.push_back(reader);
  }
  readers_cv_.Signal();
  return result;
}

absl::Status SqliteStore::OpenReaders(const std::string& path) {
  for (int i = 0; i < options_.read_connections; ++i) {
    sqlite3* db = nullptr;
    const int rc =
        sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX, nullptr);
    auto reader = std::make_unique<SqliteStore>(db, /*lock_fd=*/-1, options_);
    if (rc != SQLITE_OK) return SqliteStatus(rc, db, absl::StrCat("open ", path, " to read"));
    CLPSWEEP_RETURN_IF_ERROR(reader->InitReader());
    free_readers_.push_back(reader.get());
    readers_.push_back(std::move(reader));
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::StartCheckpoints(const std::string& path) {
  const int rc = sqlite3_open_v2(path.c_str(), &checkpoint_db_,
                                 SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX, nullptr);
  if (rc != SQLITE_OK) return SqliteStatus(rc, checkpoint_db_, absl::StrCat("open ", path));
  sqlite3_busy_timeout(checkpoint_db_, kBusyTimeoutMs);
  // FULL: the WAL is synced before its pages are copied, the database after.
  if (const int set =
          sqlite3_exec(checkpoint_db_, "PRAGMA synchronous = FULL", nullptr, nullptr, nullptr);
      set != SQLITE_OK) {
    return SqliteStatus(set, checkpoint_db_, "set the checkpoint connection up");
  }
  checkpointer_ = std::thread([this] { CheckpointLoop(); });
  absl::MutexLock lock(&mu_);
  // Replaces SQLite's own checkpoint in the commit (wal_autocheckpoint).
  sqlite3_wal_hook(conn_.db(), &SqliteStore::OnWalCommit, this);
  return absl::OkStatus();
}

int SqliteStore::OnWalCommit(void* arg, sqlite3* db, const char* name, int pages) {
  auto* store = static_cast<SqliteStore*>(arg);
  const int due = store->options_.checkpoint_pages;
  if (pages / kInlineCheckpointFactor >= due) {
    // The thread has not kept up (or its checkpoints fail): this commit
    // checkpoints, as SQLite's wal_autocheckpoint does, so the WAL stays
    // bounded. An error here is no error of the commit, which is durable.
    sqlite3_wal_checkpoint_v2(db, name, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
    return SQLITE_OK;
  }
  if (pages >= due) {
    absl::MutexLock lock(&store->checkpoint_mu_);
    store->checkpoint_due_ = true;
    store->checkpoint_cv_.Signal();
  }
  return SQLITE_OK;
}

void SqliteStore::CheckpointLoop() {
  while (true) {
    {
      absl::MutexLock lock(&checkpoint_mu_);
      while (!checkpoint_due_ && !stopping_) checkpoint_cv_.Wait(&checkpoint_mu_);
      if (stopping_) return;
      checkpoint_due_ = false;
    }
    // Beside the writer: it commits meanwhile. A passive checkpoint waits
    // for nobody; what it cannot copy yet (pages a reader's snapshot still
    // needs) waits for the next one. Its errors are left to the next one,
    // or to the writer's own once the WAL is past kInlineCheckpointFactor
    // times checkpoint_pages.
    sqlite3_wal_checkpoint_v2(checkpoint_db_, nullptr, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
    // SQLite syncs the file only after a checkpoint that reaches the WAL's
    // end, which one beside a busy writer seldom does; the next one, with
    // the writer held, would then sync everything this one copied (some
    // 32 MiB at the default threshold: 35-65 ms of a stalled writer). The
    // file is synced here instead, beside the writer. An error is the next
    // sync's to meet.
    sqlite3_file* file = nullptr;
    if (sqlite3_file_control(checkpoint_db_, "main", SQLITE_FCNTL_FILE_POINTER, &file) ==
            SQLITE_OK &&
        file != nullptr && file->pMethods != nullptr) {
      file->pMethods->xSync(file, SQLITE_SYNC_NORMAL);
    }
    // Then what was committed meanwhile, with the writer held, so that the
    // WAL is copied whole and the next write starts it over from its first
    // page instead of growing it.
    absl::MutexLock writer(&mu_);
    sqlite3_wal_checkpoint_v2(checkpoint_db_, nullptr, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
    // What commits asked for meanwhile, they asked of a WAL that is now
    // copied whole: the next write starts it over.
    absl::MutexLock lock(&checkpoint_mu_);
    checkpoint_due_ = false;
  }
}

void SqliteStore::StopCheckpoints() {
  if (!checkpointer_.joinable()) {
    if (checkpoint_db_ != nullptr) sqlite3_close(checkpoint_db_);
    checkpoint_db_ = nullptr;
    return;
  }
  {
    absl::MutexLock lock(&mu_);
    sqlite3_wal_hook(conn_.db(), nullptr, nullptr);
  }
  {
    absl::MutexLock lock(&checkpoint_mu_);
    stopping_ = true;
    checkpoint_cv_.Signal();
  }
  checkpointer_.join();
  sqlite3_close(checkpoint_db_);
  checkpoint_db_ = nullptr;
}

absl::Status SqliteStore::InitReader() {
  absl::MutexLock lock(&mu_);
  sqlite3_busy_timeout(conn_.db(), kBusyTimeoutMs);
  // A read connection never writes, whatever a bug might ask of it.
  CLPSWEEP_RETURN_IF_ERROR(Exec("PRAGMA query_only = 1"));
  CLPSWEEP_RETURN_IF_ERROR(Exec("PRAGMA cache_size = -16384"));
  return Exec("PRAGMA temp_store = MEMORY");
}

template <typename Body>
auto SqliteStore::Transact(bool write, Body body) -> decltype(body()) {
  CLPSWEEP_RETURN_IF_ERROR(Exec(write ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED"));
  auto result = body();
  if (result.ok()) {
    absl::Status commit = Exec("COMMIT");
    if (commit.ok()) return result;
    result = decltype(body())(commit);
  }
  // SQLite may have rolled back already (on SQLITE_FULL, for one).
  if (conn_.InTransaction()) Exec("ROLLBACK").IgnoreError();
  return result;
}

absl::Status StatusOf(const absl::Status& status) { return status; }
template <typename T>
absl::Status StatusOf(const absl::StatusOr<T>& result) {
  return result.status();
}

template <typename Body>
auto SqliteStore::Write(Body body) -> decltype(body()) {
  std::optional<decltype(body())> result;
  auto run = [&]() -> absl::Status {
    result.emplace(body());
    return StatusOf(*result);
  };
  if (absl::Status status = group_.Run(run); !status.ok()) return status;
  return *std::move(result);
}

absl::Status SqliteStore::Init(bool in_memory) {
  absl::MutexLock lock(&mu_);
  sqlite3_busy_timeout(conn_.db(), kBusyTimeoutMs);
  {
    CLPSWEEP_ASSIGN_OR_RETURN(Statement wal, Prepare("PRAGMA journal_mode = WAL"));
    CLPSWEEP_ASSIGN_OR_RETURN(const bool row, wal.Step());
    const std::string mode = row ? wal.Text(0) : "";
    // An in-memory database has no journal file to put in WAL mode.
    if (!in_memory && mode != "wal") {
      return absl::FailedPreconditionError(
          absl::StrCat("sqlite: cannot use WAL mode (journal mode is '", mode, "')"));
    }
  }
  // FULL: each commit syncs the WAL, so a committed result survives power loss.
  CLPSWEEP_RETURN_IF_ERROR(Exec("PRAGMA synchronous = FULL"));
  CLPSWEEP_RETURN_IF_ERROR(Exec("PRAGMA foreign_keys = ON"));
  // Point keys are hashes, so a sweep's points land at random leaves of
  // sweep_points_by_key, which submissions and extensions seek; with
  // SQLite's default 2 MiB of cache most of those leaves are read back from
  // the file. 64 MiB keeps the indexes of a few hundred thousand points.
  CLPSWEEP_RETURN_IF_ERROR(Exec("PRAGMA cache_size = -65536"));
  // Checkpoints (copying the WAL into the database, syncing both) run on a
  // thread of their own (StartCheckpoints) once the file is open; until
  // then, SQLite's in the commit that takes the WAL past checkpoint_pages.
  CLPSWEEP_RETURN_IF_ERROR(
      Exec(absl::StrCat("PRAGMA wal_autocheckpoint = ", options_.checkpoint_pages).c_str()));
  // Statement journals in memory. SQLite keeps one for a statement that
  // writes inside a transaction, to undo that statement alone should it
  // fail; in a file, that was an open, writes and an unlink in /var/tmp
  // every few results, and 40% of the store's write calls.
  CLPSWEEP_RETURN_IF_ERROR(Exec("PRAGMA temp_store = MEMORY"));
  bool created = false;
  CLPSWEEP_RETURN_IF_ERROR(Transact(true, [&] { return EnsureSchema(&created); }));
  if (created) return absl::OkStatus();
  return CheckFile();
}

absl::Status SqliteStore::InitReadOnly() {
  {
    absl::MutexLock lock(&mu_);
    // The first read of the file is where SQLite finds it is not a database.
    if (!QueryText(conn_.db(), "SELECT count(*) FROM sqlite_master").ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat("not a SQLite database (", sqlite3_errmsg(conn_.db()), ")"));
    }
  }
  CLPSWEEP_RETURN_IF_ERROR(InitReader());
  absl::MutexLock lock(&mu_);
  CLPSWEEP_ASSIGN_OR_RETURN(
      const auto meta,
      QueryText(conn_.db(), "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = ?1",
                "schema_meta"));
  if (meta.empty() || meta[0].empty() || meta[0][0] != "1") {
    return absl::FailedPreconditionError(
        "a SQLite database but not a clpsweep one (it has no schema_meta table)");
  }
  CLPSWEEP_ASSIGN_OR_RETURN(
      const auto version,
      QueryText(conn_.db(), "SELECT value FROM schema_meta WHERE key = 'schema_version'"));
  int64_t found = 0;
  if (version.empty() || version[0].empty() || !absl::SimpleAtoi(version[0][0], &found)) {
    return absl::FailedPreconditionError("schema_meta has no schema_version");
  }
  const int64_t latest = SchemaVersion();
  if (found < latest) {
    return absl::FailedPreconditionError(absl::StrCat(
        "schema version ", found, ", older than this build's ", latest,
        "; it is read without changing it, so migrate it first by opening it once with "
        "`clpsweep run` (the same --db) or clpsweep-server"));
  }
  if (found > latest) {
    return absl::FailedPreconditionError(absl::StrCat("schema version ", found,
                                                      ", newer than this build's ", latest,
                                                      ": read it with a newer clpsweep"));
  }
  return CheckFile();
}

absl::Status SqliteStore::CheckFile() {
  CLPSWEEP_ASSIGN_OR_RETURN(const SchemaShape want, ExpectedSchemaShape());
  CLPSWEEP_ASSIGN_OR_RETURN(const SchemaShape have, ReadSchemaShape(conn_.db()));
  if (std::vector<std::string> differences = SchemaDifferences(want, have); !differences.empty()) {
    if (differences.size() > 10) {
      const size_t more = differences.size() - 10;
      differences.resize(10);
      differences.push_back(absl::StrCat("and ", more, " more"));
    }
    return absl::DataLossError(
        absl::StrCat("the schema is not the store's: ", absl::StrJoin(differences, "; ")));
  }
  // SQLite's own check of every page; integrity_check also holds each
  // index against its table. At most 10 problems are listed.
  const char* check = options_.full_check ? "PRAGMA integrity_check(10)" : "PRAGMA quick_check(10)";
  CLPSWEEP_ASSIGN_OR_RETURN(const auto rows, QueryText(conn_.db(), check));
  std::vector<std::string> problems;
  for (const std::vector<std::string>& row : rows) {
    if (row.empty() || row[0] != "ok") problems.push_back(row.empty() ? "?" : row[0]);
  }
  if (!problems.empty()) {
    return absl::DataLossError(absl::StrCat(options_.full_check ? "integrity_check" : "quick_check",
                                            ": ", absl::StrJoin(problems, "; ")));
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::EnsureSchema(bool* created) {
  int64_t table_count = 0;
  bool has_meta = false;
  {
    // Done with before the migrations: a statement still reading
    // sqlite_master would keep them from dropping a table.
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement tables,
        Prepare("SELECT count(*), coalesce(sum(name = 'schema_meta'), 0) FROM sqlite_master"
                " WHERE type = 'table' AND name NOT LIKE 'sqlite_%'"));
    CLPSWEEP_RETURN_IF_ERROR(tables.Step().status());
    table_count = tables.Int(0);
    has_meta = tables.Int(1) != 0;
  }
  if (!has_meta) {
    if (table_count > 0) {
      return absl::FailedPreconditionError(
          "sqlite: the database has tables but no schema_meta: not a clpsweep store");
    }
    *created = true;
    CLPSWEEP_RETURN_IF_ERROR(Exec(SchemaSql()));
  }
  int64_t found = 0;
  {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement version, Prepare("SELECT value FROM schema_meta WHERE key = 'schema_version'"));
    CLPSWEEP_ASSIGN_OR_RETURN(const bool row, version.Step());
    if (!row) return absl::FailedPreconditionError("sqlite: schema_meta has no schema_version");
    found = version.Int(0);
  }
  const int64_t latest = SchemaVersion();
  if (found < 1 || found > latest) {
    return absl::FailedPreconditionError(absl::StrCat("sqlite: the database has schema version ",
                                                      found, "; this build reads versions 1 to ",
                                                      latest));
  }
  // (A new file is made at version 1 and migrated too, unannounced.)
  if (!*created && found < latest && options_.on_migrate) options_.on_migrate(found, latest);
  for (int64_t v = found; v < latest; ++v) {
    if (absl::Status s = Exec(MigrationSql(v)); !s.ok()) {
      return absl::Status(s.code(), absl::StrCat("migrating the schema from version ", v, " to ",
                                                 v + 1, ": ", s.message()));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<int64_t> SqliteStore::Counter(const char* name) {
  CLPSWEEP_ASSIGN_OR_RETURN(Statement s, Prepare("SELECT value FROM counters WHERE name = ?1"));
  s.BindText(1, name);
  CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
  if (!row) return absl::DataLossError(absl::StrCat("counters: no '", name, "'"));
  return s.Int(0);
}

absl::Status SqliteStore::AddToCounter(const char* name, int64_t delta) {
  CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                            Prepare("UPDATE counters SET value = value + ?2 WHERE name = ?1"));
  return s.BindText(1, name).BindInt(2, delta).Run();
}

absl::StatusOr<SweepInfo> SqliteStore::LoadSweepInfo(int64_t sweep_id) {
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("SELECT s.name, s.cancelled, s.created_at, s.updated_at, c.points, c.cached,"
              " c.unreachable, c.with_result, c.failed, c.singular, c.diverged, c.failed_open,"
              " c.failed_no_result, c.jobs, c.jobs_leased, c.jobs_closed, c.jobs_cancelled,"
              " s.points_to_write"
              " FROM sweeps s LEFT JOIN sweep_counts c ON c.sweep_id = s.id WHERE s.id = ?1"));
  CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
  if (!row) return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " not found"));
  if (s.IsNull(4)) return absl::DataLossError(absl::StrCat("sweep ", sweep_id, " has no counts"));
  SweepInfo info;
  info.id = sweep_id;
  info.name = s.Text(0);
  const bool cancelled = s.Int(1) != 0;
  info.created_at = s.Real(2);
  info.updated_at = s.Real(3);
  info.points_to_write = s.Int(17);
  info.points_total = s.Int(4) + info.points_to_write;
  info.points_cached = s.Int(5);
  info.points_unreachable = s.Int(6);
  const int64_t with_result = s.Int(7), failed = s.Int(8);
  info.points_singular = s.Int(9);
  info.points_diverged = s.Int(10);
  const int64_t failed_open = s.Int(11), failed_no_result = s.Int(12);
  info.jobs_total = s.Int(13);
  const bool any_leased = s.Int(14) > 0;
  info.jobs_done = s.Int(15);
  info.jobs_cancelled = s.Int(16);
  SettleCounts(with_result, failed, failed_open, failed_no_result, &info);
  info.state =
      DeriveState(cancelled, info.points_total, info.points_done, info.points_failed, any_leased);
  return info;
}

absl::StatusOr<JobRow> SqliteStore::LoadJob(int64_t job_id) {
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("SELECT sweep_id, state, attempts, lease_token, lease_expires_at, worker_id"
              " FROM jobs WHERE id = ?1"));
  CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, job_id).Step());
  if (!row) return absl::NotFoundError(absl::StrCat("job ", job_id, " not found"));
  JobRow job;
  job.sweep_id = s.Int(0);
  job.state = s.Text(1);
  job.attempts = s.Int(2);
  if (!s.IsNull(3)) job.lease_token = s.Int(3);
  job.lease_expires_at = s.Real(4);
  job.worker_id = s.Text(5);
  return job;
}

// A lease is current while the job is LEASED under that token and now is
// before its expiry (a lease is valid on [leased, expires_at)); only the
// worker it was leased to may use it.
absl::Status SqliteStore::CheckLease(int64_t job_id, const JobRow& job, int64_t token,
                                     const std::string& worker_id, double now) {
  if (job.lease_token == token && job.worker_id != worker_id) {
    // Ids come from peers: bounded before they are named.
    return absl::FailedPreconditionError(
        absl::StrCat("job ", job_id, ": lease ", token, " is held by worker '",
                     absl::string_view(job.worker_id).substr(0, 256), "', not '",
                     absl::string_view(worker_id).substr(0, 256), "'"));
  }
  if (job.state != "LEASED" || job.lease_token != token) {
    return absl::FailedPreconditionError(absl::StrCat(
        "job ", job_id, ": lease ", token, " is not current (job is ", job.state,
        job.lease_token ? absl::StrCat(", latest lease ", *job.lease_token) : "", ")"));
  }
  if (!(now < job.lease_expires_at)) {
    return absl::FailedPreconditionError(absl::StrCat("job ", job_id, ": lease ", token,
                                                      " expired at ",
                                                      absl::StrFormat("%.3f", job.lease_expires_at),
                                                      " (now ", absl::StrFormat("%.3f", now), ")"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<JobPoint>> SqliteStore::LoadJobPoints(int64_t job_id) {
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("SELECT sp.idx, sp.robot, sp.resolver, sp.joints, sp.resolver_kind, sp.r, sp.rho,"
              " sp.w0, sp.point_key, r.status, sp.link_scale, sp.dls_lambda, sp.gp_gain,"
              " sp.point_id" CLPSWEEP_FROM_JOB_POINTS));
  s.BindInt(1, job_id);
  std::vector<JobPoint> points;
  while (true) {
    CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row) break;
    JobPoint point;
    CLPSWEEP_ASSIGN_OR_RETURN(point.ref, ReadPointRef(s, /*axes_column=*/10));
    point.point_id = s.Int(13);
    point.has_result = !s.IsNull(9);
    point.has_final_result = point.has_result && s.Text(9) != "FAILED";
    points.push_back(std::move(point));
  }
  return points;
}

absl::StatusOr<std::vector<JobPoint>> SqliteStore::LoadJobKeys(int64_t job_id) {
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s, Prepare("SELECT sp.point_key, sp.point_id, r.status" CLPSWEEP_FROM_JOB_POINTS));
  s.BindInt(1, job_id);
  std::vector<JobPoint> points;
  while (true) {
    CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row) break;
    JobPoint& point = points.emplace_back();
    point.ref.key = s.Text(0);
    point.point_id = s.Int(1);
    point.has_result = !s.IsNull(2);
    point.has_final_result = point.has_result && s.Bytes(2) != "FAILED";
  }
  return points;
}

absl::Status SqliteStore::TouchSweep(int64_t sweep_id, double now) {
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s, Prepare("UPDATE sweeps SET updated_at = max(updated_at, ?2) WHERE id = ?1"));
  return s.BindInt(1, sweep_id).BindReal(2, now).Run();
}

absl::Status SqliteStore::SetJobState(int64_t job_id, absl::string_view state,
                                      absl::string_view error, double now) {
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("UPDATE jobs SET state = ?2, last_error = ?3, updated_at = ?4 WHERE id = ?1"));
  return s.BindInt(1, job_id).BindText(2, state).BindText(3, error).BindReal(4, now).Run();
}

absl::Status SqliteStore::AddCounts(int64_t sweep_id, const CountDelta& d) {
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("UPDATE sweep_counts SET points = points + ?2, cached = cached + ?3,"
              " unreachable = unreachable + ?4, with_result = with_result + ?5,"
              " failed = failed + ?6, singular = singular + ?7, diverged = diverged + ?8,"
              " failed_open = failed_open + ?9, failed_no_result = failed_no_result + ?10,"
              " jobs = jobs + ?11, jobs_leased = jobs_leased + ?12,"
              " jobs_closed = jobs_closed + ?13, jobs_cancelled = jobs_cancelled + ?14"
              " WHERE sweep_id = ?1"));
  s.BindInt(1, sweep_id);
  int param = 2;
  for (int64_t CountDelta::*field : kCountFields) s.BindInt(param++, d.*field);
  CLPSWEEP_RETURN_IF_ERROR(s.Run());
  if (sqlite3_changes(conn_.db()) != 1) {
    return absl::DataLossError(absl::StrCat("sweep ", sweep_id, " has no counts"));
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::FlushCounts(CountBatch* batch) {
  for (const auto& [sweep_id, d] : batch->deltas) CLPSWEEP_RETURN_IF_ERROR(AddCounts(sweep_id, d));
  batch->deltas.clear();
  return absl::OkStatus();
}

absl::Status SqliteStore::MoveJob(int64_t job_id, int64_t sweep_id, absl::string_view from,
                                  absl::string_view to, absl::string_view error, double now,
                                  CountBatch* batch, const JobTally* tally) {
  CountDelta d;
  if (from == "LEASED") --d.jobs_leased;
  if (to == "LEASED") ++d.jobs_leased;
  if (IsOpen(from) && !IsOpen(to)) {
    // Its points' FAILED results are settled now, and those without a
    // result count as failed when it fails for good.
    JobTally read;
    if (tally == nullptr) {
      CLPSWEEP_ASSIGN_OR_RETURN(
          Statement s, Prepare("SELECT coalesce(sum(r.status = 'FAILED'), 0),"
                               " coalesce(sum(r.point_id IS NULL), 0)"
                               " FROM jobs j CROSS JOIN sweep_points sp ON sp.sweep_id = ?2"
                               " AND sp.idx BETWEEN j.first_idx AND j.last_idx"
                               " LEFT JOIN results r ON r.point_id = sp.point_id"
                               " WHERE j.id = ?1 AND sp.job_id = ?1"));
      CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, job_id).BindInt(2, sweep_id).Step().status());
      read = {.failed = s.Int(0), .without_result = s.Int(1)};
      tally = &read;
    }
    d.failed_open -= tally->failed;
    if (to == "FAILED") d.failed_no_result += tally->without_result;
    if (to == "CANCELLED") {
      ++d.jobs_cancelled;
    } else {
      ++d.jobs_closed;
    }
  }
  CLPSWEEP_RETURN_IF_ERROR(SetJobState(job_id, to, error, now));
  if (batch != nullptr) {
    AddDelta(d, &batch->deltas[sweep_id]);
    return absl::OkStatus();
  }
  return AddCounts(sweep_id, d);
}

absl::StatusOr<std::string> SqliteStore::JobStateOfPoint(int64_t sweep_id, int64_t idx) {
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("SELECT j.state FROM sweep_points sp CROSS JOIN jobs j ON j.id = sp.job_id"
              " WHERE sp.sweep_id = ?1 AND sp.idx = ?2"));
  CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).BindInt(2, idx).Step());
  return row ? s.Text(0) : std::string();
}

absl::StatusOr<bool> SqliteStore::StoreResult(int64_t point_id, const std::string& key,
                                              const engine::PointResult& result, double now,
                                              Held held, std::set<int64_t>* touched,
                                              CountBatch* batch) {
  if (held == Held::kUnknown) {
    CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                              Prepare("SELECT status FROM results WHERE point_id = ?1"));
    CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, point_id).Step());
    held = !row ? Held::kNothing : s.Text(0) == "FAILED" ? Held::kFailed : Held::kFinal;
  }
  if (held != Held::kNothing) {
    if (held == Held::kFinal || result.status == engine::PointStatus::kFailed) return false;
    CLPSWEEP_ASSIGN_OR_RETURN(Statement joints,
                              Prepare("DELETE FROM result_joints WHERE point_id = ?1"));
    CLPSWEEP_RETURN_IF_ERROR(joints.BindInt(1, point_id).Run());
    CLPSWEEP_ASSIGN_OR_RETURN(Statement lyapunov,
                              Prepare("DELETE FROM result_lyapunov WHERE point_id = ?1"));
    CLPSWEEP_RETURN_IF_ERROR(lyapunov.BindInt(1, point_id).Run());
    CLPSWEEP_ASSIGN_OR_RETURN(Statement old, Prepare("DELETE FROM results WHERE point_id = ?1"));
    CLPSWEEP_RETURN_IF_ERROR(old.BindInt(1, point_id).Run());
  }
  // The rows' texts and arrays are bound where they are, not copied: the
  // arrays are encoded into the writer's buffers, which outlive each
  // statement's run.
  std::array<std::string, 11>& blobs = row_blobs_;
  {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("INSERT INTO results (point_key, status, error, stop_time, tracking_error_max,"
                " mu_min, mu_mean, mu_max, drift_norm, drift_cycles, lambda1, lambda2, dim_l,"
                " dim_l_reason, joints, computed_at, q0, transient_cycles, settled, regime,"
                " settle_step, dim_l_min, dim_l_max, dim_l_std, dim_l_blocks, settle_steps,"
                " point_id) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14,"
                " ?15, ?16, ?17, ?18, ?19, ?20, ?21, ?22, ?23, ?24, ?25, ?26, ?27)"));
    s.BindBorrowedText(1, key)
        .BindInt(27, point_id)
        .BindBorrowedText(2, engine::PointStatusName(result.status))
        .BindBorrowedText(3, result.error)
        .BindReal(4, result.stop_time)
        .BindReal(5, result.tracking_error_max)
        .BindReal(6, result.mu_min)
        .BindReal(7, result.mu_mean)
        .BindReal(8, result.mu_max)
        .BindReal(9, result.drift_norm)
        .BindInt(10, result.drift_cycles)
        .BindReal(11, result.lambda1)
        .BindReal(12, result.lambda2)
        .BindOptReal(13, result.dim_l)
        .BindBorrowedText(14, result.dim_l_reason)
        .BindInt(15, static_cast<int64_t>(result.joints.size()))
        .BindReal(16, now)
        .BindBorrowedBlob(17, EncodeF64(result.q0, &blobs[0]))
        .BindInt(18, result.transient_cycles)
        .BindInt(19, result.settled)
        .BindBorrowedText(20, engine::RegimeName(result.regime))
        .BindOptReal(21, result.settle_step)
        .BindBorrowedBlob(26, EncodeF64(result.settle_steps, &blobs[1]));
    if (result.dim_l_blocks) {
      s.BindReal(22, result.dim_l_blocks->min)
          .BindReal(23, result.dim_l_blocks->max)
          .BindReal(24, result.dim_l_blocks->std)
          .BindBorrowedBlob(25, EncodeF64(result.dim_l_blocks->values, &blobs[2]));
    }
    CLPSWEEP_RETURN_IF_ERROR(s.Run());
  }
  if (!result.joints.empty()) {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("INSERT INTO result_joints (point_id, joint, drift, dc, dim_c, dim_c_r2,"
                " has_spectrum, spectrum_dc, has_phase_plane, has_response, fit_k, fit_a, fit_b,"
                " fit_alpha, fit_rms_db, fit_error, box_j, box_eps, box_counts, spectrum_ratio,"
                " spectrum_magnitude, phase_q, phase_qd, response_w, response_re, response_im,"
                " response_bins, dim_c_stderr) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10,"
                " ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20, ?21, ?22, ?23, ?24, ?25, ?26,"
                " ?27, ?28)"));
    for (size_t i = 0; i < result.joints.size(); ++i) {
      if (i > 0) s.Reset();
      const engine::JointMetrics& j = result.joints[i];
      s.BindInt(1, point_id)
          .BindInt(2, static_cast<int64_t>(i))
          .BindReal(3, j.drift)
          .BindReal(4, j.dc)
          .BindInt(7, j.spectrum.has_value())
          .BindInt(9, j.phase_plane.has_value())
          .BindInt(10, j.response.has_value());
      if (j.dim_c) {
        const absl::Span<const engine::BoxCount> counts = j.dim_c->counts;
        const auto level = [](const engine::BoxCount& c) { return c.j; };
        const auto eps = [](const engine::BoxCount& c) { return c.eps; };
        const auto count = [](const engine::BoxCount& c) { return c.count; };
        s.BindReal(5, j.dim_c->dim)
            .BindReal(6, j.dim_c->r2)
            .BindOptReal(28, j.dim_c->stderr_dim)
            .BindBorrowedBlob(17, EncodeEachI64(counts, level, &blobs[0]))
            .BindBorrowedBlob(18, EncodeEachF64(counts, eps, &blobs[1]))
            .BindBorrowedBlob(19, EncodeEachI64(counts, count, &blobs[2]));
      }
      if (j.spectrum) {
        s.BindReal(8, j.spectrum->dc)
            .BindBorrowedBlob(20, EncodeF64(j.spectrum->ratio, &blobs[3]))
            .BindBorrowedBlob(21, EncodeF64(j.spectrum->magnitude, &blobs[4]));
      }
      if (j.phase_plane) {
        s.BindBorrowedBlob(22, EncodeF64(j.phase_plane->q, &blobs[5]))
            .BindBorrowedBlob(23, EncodeF64(j.phase_plane->qd, &blobs[6]));
      }
      if (j.response) {
        const engine::JointResponse& response = *j.response;
        if (response.fit) {
          s.BindReal(11, response.fit->model.k)
              .BindReal(12, response.fit->model.a)
              .BindReal(13, response.fit->model.b)
              .BindReal(14, response.fit->model.alpha)
              .BindReal(15, response.fit->rms_db);
        }
        const absl::Span<const engine::ResponseBand> bands = response.bands;
        const auto w = [](const engine::ResponseBand& band) { return band.w; };
        const auto re = [](const engine::ResponseBand& band) { return band.g.real(); };
        const auto im = [](const engine::ResponseBand& band) { return band.g.imag(); };
        const auto bins = [](const engine::ResponseBand& band) { return band.bins; };
        s.BindBorrowedText(16, response.fit_error)
            .BindBorrowedBlob(24, EncodeEachF64(bands, w, &blobs[7]))
            .BindBorrowedBlob(25, EncodeEachF64(bands, re, &blobs[8]))
            .BindBorrowedBlob(26, EncodeEachF64(bands, im, &blobs[9]))
            .BindBorrowedBlob(27, EncodeEachI64(bands, bins, &blobs[10]));
      }
      CLPSWEEP_RETURN_IF_ERROR(s.Run());
    }
  }
  if (result.lyapunov) CLPSWEEP_RETURN_IF_ERROR(StoreLyapunov(point_id, *result.lyapunov));
  // Every sweep holding the key has changed: its counts of results, and
  // where a point of it is in an open job (a FAILED result there is not
  // settled) or in a FAILED one without a result (settled as failed), the
  // counts of those. Only a FAILED result, old or new, or a sweep that has
  // such failed points needs the point's job.
  std::vector<std::pair<int64_t, int64_t>> holders;  // sweep id, idx
  {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s, Prepare("SELECT sweep_id, idx FROM sweep_points INDEXED BY"
                             " sweep_points_by_point_id WHERE point_id = ?1 ORDER BY sweep_id"));
    s.BindInt(1, point_id);
    while (true) {
      CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) break;
      holders.push_back({s.Int(0), s.Int(1)});
    }
  }
  const bool now_failed = result.status == engine::PointStatus::kFailed;
  const bool was_failed = held == Held::kFailed;  // only a FAILED result gives way
  CountBatch own;
  CountBatch* const counts = batch != nullptr ? batch : &own;
  for (const auto& [sweep_id, idx] : holders) {
    CountDelta& d = counts->deltas[sweep_id];
    if (was_failed) CountResult("FAILED", -1, &d);
    CountResult(engine::PointStatusName(result.status), 1, &d);
    bool need_job = was_failed || now_failed;
    if (!need_job) {
      auto known = counts->had_failed_no_result.find(sweep_id);
      if (known == counts->had_failed_no_result.end()) {
        CLPSWEEP_ASSIGN_OR_RETURN(
            Statement s, Prepare("SELECT failed_no_result FROM sweep_counts WHERE sweep_id = ?1"));
        CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
        known = counts->had_failed_no_result.emplace(sweep_id, row && s.Int(0) > 0).first;
      }
      need_job = known->second;
    }
    if (!need_job) continue;
    CLPSWEEP_ASSIGN_OR_RETURN(const std::string state, JobStateOfPoint(sweep_id, idx));
    if (IsOpen(state)) d.failed_open += (now_failed ? 1 : 0) - (was_failed ? 1 : 0);
    if (state == "FAILED" && !was_failed) --d.failed_no_result;
  }
  if (batch == nullptr) CLPSWEEP_RETURN_IF_ERROR(FlushCounts(&own));
  if (touched != nullptr) {
    for (const auto& holder : holders) touched->insert(holder.first);
    return true;
  }
  int64_t last = -1;
  for (const auto& holder : holders) {  // by sweep id: each sweep once
    if (holder.first == last) continue;
    last = holder.first;
    CLPSWEEP_RETURN_IF_ERROR(TouchSweep(last, now));
  }
  return true;
}

absl::Status SqliteStore::FailJobForGood(int64_t job_id, int64_t sweep_id, const std::string& error,
                                         double now) {
  CLPSWEEP_ASSIGN_OR_RETURN(std::vector<JobPoint> points, LoadJobKeys(job_id));
  const engine::PointResult failed = FailedResult(error);
  CLPSWEEP_RETURN_IF_ERROR(Exec("SAVEPOINT failed_results"));
  absl::Status stored;
  for (const JobPoint& point : points) {
    if (point.has_result) continue;
    stored = StoreResult(point.point_id, point.ref.key, failed, now).status();
    if (!stored.ok()) break;
  }
  std::string job_error = error;
  if (stored.ok()) {
    CLPSWEEP_RETURN_IF_ERROR(Exec("RELEASE failed_results"));
  } else if ((absl::IsDataLoss(stored) || absl::IsInternal(stored)) && conn_.InTransaction()) {
    // The file cannot hold these rows (a corrupt page, a broken constraint)
    // and never will: the job fails all the same, its points count as
    // failed without a row (LoadSweepInfo), and nothing else is held up.
    // Anything else (a full disk) fails the whole call, to be retried.
    CLPSWEEP_RETURN_IF_ERROR(Exec("ROLLBACK TO failed_results"));
    CLPSWEEP_RETURN_IF_ERROR(Exec("RELEASE failed_results"));
    job_error =
        absl::StrCat(error, "; its points' FAILED results could not be stored: ", stored.message());
  } else {
    return stored;
  }
  CLPSWEEP_RETURN_IF_ERROR(MoveJob(job_id, sweep_id, "LEASED", "FAILED", job_error, now));
  return TouchSweep(sweep_id, now);
}

absl::Status SqliteStore::ExpireLeases(double now) {
  struct Expired {
    int64_t job_id, sweep_id, attempts;
  };
  std::vector<Expired> expired;
  {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s, Prepare("SELECT id, sweep_id, attempts FROM jobs"
                             " WHERE state = 'LEASED' AND lease_expires_at <= ?1 ORDER BY id"));
    s.BindReal(1, now);
    while (true) {
      CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) break;
      expired.push_back({s.Int(0), s.Int(1), s.Int(2)});
    }
  }
  if (expired.empty()) return absl::OkStatus();
  CLPSWEEP_RETURN_IF_ERROR(AddToCounter("leases_expired", static_cast<int64_t>(expired.size())));
  for (const Expired& job : expired) {
    if (job.attempts >= options_.max_attempts) {
      CLPSWEEP_RETURN_IF_ERROR(FailJobForGood(
          job.job_id, job.sweep_id,
          absl::StrCat("lease expired ", job.attempts, " times (worker lost?)"), now));
    } else {
      CLPSWEEP_RETURN_IF_ERROR(
          MoveJob(job.job_id, job.sweep_id, "LEASED", "QUEUED", "lease expired", now));
      CLPSWEEP_RETURN_IF_ERROR(TouchSweep(job.sweep_id, now));
    }
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::StoreLyapunov(int64_t point_id, const engine::LyapunovResult& lyapunov) {
  const engine::LyapunovSpectrum& l = lyapunov.spectrum;
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s, Prepare("INSERT INTO result_lyapunov (point_id, kaplan_yorke, step_seconds,"
                           " steps_per_cycle, exponents, block_std, convergence_steps, convergence)"
                           " VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)"));
  return s.BindInt(1, point_id)
      .BindReal(2, l.kaplan_yorke)
      .BindReal(3, lyapunov.step_seconds)
      .BindReal(4, lyapunov.steps_per_cycle)
      .BindBlob(5, EncodeF64(l.exponents))
      .BindBlob(6, EncodeF64(l.block_std))
      .BindBlob(7, EncodeI64(l.convergence_steps))
      .BindBlob(8, EncodeF64(l.convergence))
      .Run();
}

absl::StatusOr<std::optional<engine::LyapunovResult>> SqliteStore::LoadLyapunov(
    int64_t point_id, const std::string& key, size_t joints, bool with_arrays) {
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s,
      Prepare(with_arrays ? "SELECT kaplan_yorke, step_seconds, steps_per_cycle, exponents,"
                            " block_std, convergence_steps, convergence"
                            " FROM result_lyapunov WHERE point_id = ?1"
                          : "SELECT kaplan_yorke, step_seconds, steps_per_cycle, exponents,"
                            " block_std FROM result_lyapunov WHERE point_id = ?1"));
  CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, point_id).Step());
  if (!row) return std::nullopt;
  engine::LyapunovResult out;
  engine::LyapunovSpectrum& l = out.spectrum;
  l.kaplan_yorke = s.Real(0);
  out.step_seconds = s.Real(1);
  out.steps_per_cycle = s.Real(2);
  CLPSWEEP_ASSIGN_OR_RETURN(l.exponents, DecodeF64(s.Bytes(3), "result_lyapunov.exponents"));
  CLPSWEEP_ASSIGN_OR_RETURN(l.block_std, DecodeF64(s.Bytes(4), "result_lyapunov.block_std"));
  if (l.exponents.size() != joints || l.block_std.size() != joints) {
    return absl::DataLossError(absl::StrCat("result_lyapunov for ", key, ": ", l.exponents.size(),
                                            " exponents and ", l.block_std.size(), " spreads for ",
                                            joints, " joints"));
  }
  if (with_arrays) {
    CLPSWEEP_ASSIGN_OR_RETURN(l.convergence_steps,
                              DecodeI64(s.Bytes(5), "result_lyapunov.convergence_steps"));
    CLPSWEEP_ASSIGN_OR_RETURN(l.convergence, DecodeF64(s.Bytes(6), "result_lyapunov.convergence"));
    if (l.convergence.size() != joints * l.convergence_steps.size()) {
      return absl::DataLossError(absl::StrCat("result_lyapunov for ", key, ": ",
                                              l.convergence.size(), " convergence values for ",
                                              l.convergence_steps.size(), " steps of ", joints));
    }
  }
  return out;
}

absl::StatusOr<std::vector<engine::JointMetrics>> SqliteStore::LoadJoints(int64_t point_id,
                                                                          const std::string& key,
                                                                          int64_t count,
                                                                          bool with_arrays) {
  CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                            Prepare(with_arrays ? kSelectJointsWithArrays : kSelectJointsScalars));
  s.BindInt(1, point_id);
  std::vector<engine::JointMetrics> joints;
  while (true) {
    CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row) break;
    if (s.Int(0) != static_cast<int64_t>(joints.size())) {
      return absl::DataLossError(absl::StrCat("result_joints for ", key, ": joint ", s.Int(0),
                                              " where ", joints.size(), " was expected"));
    }
    CLPSWEEP_ASSIGN_OR_RETURN(engine::JointMetrics joint, ReadJoint(s, with_arrays));
    joints.push_back(std::move(joint));
  }
  if (static_cast<int64_t>(joints.size()) != count) {
    return absl::DataLossError(absl::StrCat("result_joints for ", key, ": ", joints.size(),
                                            " rows, results.joints says ", count));
  }
  return joints;
}

absl::StatusOr<StoredPoint> SqliteStore::ReadStoredPoint(const Statement& s, bool with_arrays) {
  StoredPoint point;
  CLPSWEEP_ASSIGN_OR_RETURN(point.ref, ReadPointRef(s));
  if (std::string unreachable = RowUnreachable(s); !unreachable.empty()) {
    engine::PointResult hole;  // no job, no results row
    hole.status = engine::PointStatus::kUnreachable;
    hole.error = std::move(unreachable);
    point.result = std::move(hole);
    return point;
  }
  if (!RowHasResult(s)) return point;
  CLPSWEEP_ASSIGN_OR_RETURN(ResultRow row, ReadResultRow(s, with_arrays));
  engine::PointResult& r = row.result;
  const int64_t point_id = RowPointId(s);
  CLPSWEEP_ASSIGN_OR_RETURN(r.joints, LoadJoints(point_id, point.ref.key, row.joints, with_arrays));
  CLPSWEEP_ASSIGN_OR_RETURN(r.lyapunov, LoadLyapunov(point_id, point.ref.key,
                                                     static_cast<size_t>(row.joints), with_arrays));
  point.result = std::move(r);
  return point;
}

// --- Store methods --------------------------------------------------------

absl::Status SqliteStore::InsertPoints(int64_t sweep_id,
                                       const std::vector<const engine::SweepPoint*>& points,
                                       int points_per_job, double now) {
  PointsWritten written;
  CLPSWEEP_ASSIGN_OR_RETURN(const std::vector<StoredKey> stored, StoredKeys(points));
  CLPSWEEP_RETURN_IF_ERROR(WritePoints(sweep_id, points, stored, points_per_job, now, &written));
  return FinishPoints(sweep_id, now, &written);
}

absl::StatusOr<std::vector<StoredKey>> SqliteStore::StoredKeys(
    const std::vector<const engine::SweepPoint*>& points) {
  std::vector<StoredKey> stored(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement id,
        Prepare("SELECT point_id FROM sweep_points WHERE " CLPSWEEP_POINT_KEY_IS("?1") " LIMIT 1"));
    CLPSWEEP_ASSIGN_OR_RETURN(const bool held, id.BindText(1, points[i]->key).Step());
    if (!held) continue;
    stored[i].point_id = id.Int(0);
    CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                              Prepare("SELECT status FROM results WHERE point_id = ?1"));
    CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, stored[i].point_id).Step());
    if (row) stored[i].status = s.Text(0);
  }
  return stored;
}

absl::Status SqliteStore::WritePoints(int64_t sweep_id,
                                      const std::vector<const engine::SweepPoint*>& points,
                                      const std::vector<StoredKey>& stored, int points_per_job,
                                      double now, PointsWritten* written) {
  CountDelta& counts = written->counts;
  // Keys no sweep held before these points take the next point ids, in
  // index order; a key these points hold twice takes one.
  CLPSWEEP_ASSIGN_OR_RETURN(const int64_t ids_before, Counter("point_ids"));
  int64_t last_id = ids_before;
  std::map<absl::string_view, int64_t> new_ids;
  if (written->next_job_id == 0) {
    CLPSWEEP_ASSIGN_OR_RETURN(Statement s, Prepare("SELECT coalesce(max(id), 0) + 1 FROM jobs"));
    CLPSWEEP_RETURN_IF_ERROR(s.Step().status());
    written->next_job_id = s.Int(0);
  }
  for (size_t i = 0; i < points.size(); ++i) {
    const engine::SweepPoint* p = points[i];
    const std::optional<std::string>& status = stored[i].status;  // of the key's stored result
    int64_t point_id = stored[i].point_id;
    if (point_id == 0) {
      auto [it, fresh] = new_ids.emplace(p->key, last_id + 1);
      if (fresh) ++last_id;
      point_id = it->second;
    }
    const bool runs = p->unreachable.empty();
    const bool queued = Queued(*p, status);
    const bool cached = runs && !queued;
    if (queued) {
      if (written->open == 0) written->job_first = p->index;
      written->job_last = p->index;
      ++written->open;
    }
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s, Prepare("INSERT INTO sweep_points (sweep_id, idx, robot, resolver, joints,"
                             " resolver_kind, r, rho, w0, point_key, cached, unreachable,"
                             " link_scale, dls_lambda, gp_gain, job_id, point_id)"
                             " VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13,"
                             " ?14, ?15, ?16, ?17)"));
    s.BindInt(1, sweep_id)
        .BindInt(2, p->index)
        .BindInt(3, p->robot_index)
        .BindInt(4, p->resolver)
        .BindInt(5, p->spec.arm.joints())
        .BindText(6, engine::ResolverName(p->spec.resolver.kind))
        .BindReal(7, p->r)
        .BindReal(8, p->rho)
        .BindReal(9, p->w0)
        .BindText(10, p->key)
        .BindInt(11, cached)
        .BindText(12, p->unreachable)
        .BindReal(13, p->link_scale)
        .BindOptReal(14, p->dls_lambda)
        .BindOptReal(15, p->gp_gain)
        .BindInt(17, point_id);
    if (queued) {
      s.BindInt(16, written->next_job_id);
    } else {
      s.BindNull(16);
    }
    CLPSWEEP_RETURN_IF_ERROR(s.Run());
    ++counts.points;
    counts.cached += cached;
    counts.unreachable += !runs;
    if (status) CountResult(*status, 1, &counts);
    if (queued && status) ++counts.failed_open;  // a FAILED result the new job retries
    if (written->open == points_per_job) {
      CLPSWEEP_RETURN_IF_ERROR(InsertOpenJob(sweep_id, now, written));
    }
    // Robots and resolvers come in runs of the same one.
    if (const std::pair<int, int> robot{p->robot_index, p->spec.arm.joints()};
        written->robots.empty() || *written->robots.rbegin() != robot) {
      written->robots.insert(robot);
    }
    if (written->resolvers.empty() || written->resolvers.rbegin()->first != p->resolver) {
      written->resolvers.insert(
          {p->resolver, std::string(engine::ResolverName(p->spec.resolver.kind))});
    }
    written->r.insert(p->r);
    written->rho.insert(p->rho);
    written->w0.insert(p->w0);
  }
  if (last_id == ids_before) return absl::OkStatus();
  return AddToCounter("point_ids", last_id - ids_before);
}

absl::Status SqliteStore::InsertOpenJob(int64_t sweep_id, double now, PointsWritten* written) {
  if (written->open == 0) return absl::OkStatus();
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s, Prepare("INSERT INTO jobs (id, sweep_id, state, created_at, updated_at,"
                           " first_idx, last_idx) VALUES (?1, ?2, 'QUEUED', ?3, ?3, ?4, ?5)"));
  CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, written->next_job_id)
                               .BindInt(2, sweep_id)
                               .BindReal(3, now)
                               .BindInt(4, written->job_first)
                               .BindInt(5, written->job_last)
                               .Run());
  ++written->next_job_id;
  written->open = 0;
  ++written->counts.jobs;
  return absl::OkStatus();
}

absl::Status SqliteStore::FinishPoints(int64_t sweep_id, double now, PointsWritten* written) {
  CLPSWEEP_RETURN_IF_ERROR(InsertOpenJob(sweep_id, now, written));
  // The axes' values, for surfaces (GetSweepPointsAt).
  const auto add_axis = [&](absl::string_view axis, auto bind_value,
                            absl::string_view detail) -> absl::Status {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s, Prepare("INSERT OR IGNORE INTO sweep_axes (sweep_id, axis, value, detail)"
                             " VALUES (?1, ?2, ?3, ?4)"));
    s.BindInt(1, sweep_id).BindText(2, axis).BindText(4, detail);
    bind_value(s);
    return s.Run();
  };
  for (const auto& [robot, joints] : written->robots) {
    CLPSWEEP_RETURN_IF_ERROR(add_axis(
        "robot", [&](Statement& s) { s.BindInt(3, robot); }, absl::StrCat(joints)));
  }
  for (const auto& [resolver, kind] : written->resolvers) {
    CLPSWEEP_RETURN_IF_ERROR(add_axis(
        "resolver", [&](Statement& s) { s.BindInt(3, resolver); }, kind));
  }
  for (const auto& [axis, values] :
       {std::pair<absl::string_view, const std::set<double>*>{"r", &written->r},
        {"rho", &written->rho},
        {"w0", &written->w0}}) {
    for (const double v : *values) {
      CLPSWEEP_RETURN_IF_ERROR(add_axis(
          axis, [&](Statement& s) { s.BindReal(3, v); }, ""));
    }
  }
  return AddCounts(sweep_id, written->counts);
}

absl::StatusOr<int64_t> SqliteStore::InsertSweep(const NewSweep& sweep, double now) {
  int64_t sweep_id = 0;
  {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("INSERT INTO sweeps (name, spec, points_per_job, cancelled, created_at,"
                " updated_at, points_to_write) VALUES (?1, ?2, ?3, 0, ?4, ?4, ?5)"));
    s.BindText(1, sweep.name)
        .BindBlob(2, sweep.spec)
        .BindInt(3, sweep.points_per_job)
        .BindReal(4, now)
        .BindInt(5, sweep.points_to_write);
    CLPSWEEP_RETURN_IF_ERROR(s.Run());
    sweep_id = conn_.LastInsertRowid();
  }
  CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                            Prepare("INSERT INTO sweep_counts (sweep_id) VALUES (?1)"));
  CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, sweep_id).Run());
  return sweep_id;
}

absl::StatusOr<SweepInfo> SqliteStore::CreateSweepFrom(const NewSweep& sweep,
                                                       const PointSource& source, double now) {
  CLPSWEEP_RETURN_IF_ERROR(CheckNow(now));
  if (sweep.points_per_job < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("points_per_job is ", sweep.points_per_job, "; it must be >= 1"));
  }
  if (sweep.points_to_write != 0) {
    return absl::InvalidArgumentError("a sweep made in pieces has no points to write later");
  }
  return Write([&]() -> absl::StatusOr<SweepInfo> {
    CLPSWEEP_ASSIGN_OR_RETURN(const int64_t sweep_id, InsertSweep(sweep, now));
    PointsWritten written;
    std::optional<int64_t> last;  // the last index written
    std::vector<const engine::SweepPoint*> chunk_points;
    CLPSWEEP_RETURN_IF_ERROR(source([&](std::vector<engine::SweepPoint>& chunk) -> absl::Status {
      chunk_points.clear();
      for (const engine::SweepPoint& p : chunk) {
        CLPSWEEP_RETURN_IF_ERROR(CheckNewPoint(p));
        if (last && p.index <= *last) {
          return absl::InvalidArgumentError(
              absl::StrCat("point ", p.index, " comes after point ", *last));
        }
        last = p.index;
        chunk_points.push_back(&p);
      }
      CLPSWEEP_ASSIGN_OR_RETURN(const std::vector<StoredKey> stored, StoredKeys(chunk_points));
      return WritePoints(sweep_id, chunk_points, stored, sweep.points_per_job, now, &written);
    }));
    if (!last) return absl::InvalidArgumentError("a sweep needs at least one point");
    CLPSWEEP_RETURN_IF_ERROR(FinishPoints(sweep_id, now, &written));
    return LoadSweepInfo(sweep_id);
  });
}

absl::StatusOr<SweepInfo> SqliteStore::CreateSweep(const NewSweep& sweep, double now) {
  CLPSWEEP_RETURN_IF_ERROR(CheckNow(now));
  if (sweep.points_to_write < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("points_to_write is ", sweep.points_to_write, "; it must be >= 0"));
  }
  if (sweep.points_to_write > 0 && !sweep.points.empty()) {
    return absl::InvalidArgumentError(
        "a sweep with points to write later is created without points");
  }
  if (sweep.points.empty() && sweep.points_to_write == 0) {
    return absl::InvalidArgumentError("a sweep needs at least one point");
  }
  if (sweep.points_per_job < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("points_per_job is ", sweep.points_per_job, "; it must be >= 1"));
  }
  std::vector<const engine::SweepPoint*> points;
  points.reserve(sweep.points.size());
  for (const engine::SweepPoint& p : sweep.points) {
    CLPSWEEP_RETURN_IF_ERROR(CheckNewPoint(p));
    points.push_back(&p);
  }
  std::sort(
      points.begin(), points.end(),
      [](const engine::SweepPoint* a, const engine::SweepPoint* b) { return a->index < b->index; });
  for (size_t i = 1; i < points.size(); ++i) {
    if (points[i]->index == points[i - 1]->index) {
      return absl::InvalidArgumentError(absl::StrCat("two points have index ", points[i]->index));
    }
  }

  return Write([&]() -> absl::StatusOr<SweepInfo> {
    CLPSWEEP_ASSIGN_OR_RETURN(const int64_t sweep_id, InsertSweep(sweep, now));
    if (!points.empty()) {
      CLPSWEEP_RETURN_IF_ERROR(InsertPoints(sweep_id, points, sweep.points_per_job, now));
    }
    return LoadSweepInfo(sweep_id);
  });
}

absl::StatusOr<SweepTakingPoints> SqliteStore::LoadSweepTakingPoints(int64_t sweep_id,
                                                                    absl::string_view refused) {
  CLPSWEEP_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("SELECT points_per_job, cancelled, points_to_write FROM sweeps WHERE id = ?1"));
  CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
  if (!row) return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " not found"));
  if (s.Int(1) != 0) {
    return absl::FailedPreconditionError(
        absl::StrCat("sweep ", sweep_id, " is cancelled; ", refused));
  }
  return SweepTakingPoints{.points_per_job = static_cast<int>(s.Int(0)),
                           .points_to_write = s.Int(2)};
}

absl::StatusOr<int64_t> SqliteStore::AppendPoints(int64_t sweep_id,
                                                  const std::vector<engine::SweepPoint>& points,
                                                  double now) {
  CLPSWEEP_RETURN_IF_ERROR(CheckNow(now));
  if (points.empty()) return absl::InvalidArgumentError("no points to append");
  std::vector<const engine::SweepPoint*> given;
  given.reserve(points.size());
  for (const engine::SweepPoint& p : points) {
    CLPSWEEP_RETURN_IF_ERROR(CheckNewPoint(p));
    if (p.index != points.front().index + static_cast<int64_t>(given.size())) {
      return absl::InvalidArgumentError(absl::StrCat("point ", p.index, " does not follow point ",
                                                     given.back()->index));
    }
    given.push_back(&p);
  }
  return Write([&]() -> absl::StatusOr<int64_t> {
    CLPSWEEP_ASSIGN_OR_RETURN(const SweepTakingPoints sweep,
                              LoadSweepTakingPoints(sweep_id, "its points are not written"));
    const int points_per_job = sweep.points_per_job;
    const int64_t to_write = sweep.points_to_write;
    if (static_cast<int64_t>(given.size()) > to_write) {
      return absl::FailedPreconditionError(absl::StrCat("sweep ", sweep_id, " has ", to_write,
                                                        " points to write, not ", given.size()));
    }
    CLPSWEEP_ASSIGN_OR_RETURN(const int64_t next, NextIndexLocked(sweep_id));
    if (given.front()->index != next) {
      return absl::FailedPreconditionError(absl::StrCat(
          "sweep ", sweep_id, "'s next point is ", next, ", not ", given.front()->index));
    }
    CLPSWEEP_ASSIGN_OR_RETURN(std::vector<StoredKey> stored, StoredKeys(given));
    // Up to the end of the last whole job, so that the next call starts a
    // job of its own and the jobs are those of the sweep written at once;
    // all of them when they are the sweep's last; none when they end no job
    // (the caller gives them again with more).
    size_t cut = 0;
    int open = 0;
    for (size_t i = 0; i < given.size(); ++i) {
      if (Queued(*given[i], stored[i].status) && ++open == points_per_job) open = 0;
      if (open == 0) cut = i + 1;
    }
    if (static_cast<int64_t>(given.size()) == to_write) cut = given.size();
    if (cut == 0) return int64_t{0};
    // A copy, not `given` cut down: this body may run again.
    const std::vector<const engine::SweepPoint*> piece(given.begin(), given.begin() + cut);
    stored.resize(cut);
    PointsWritten written;
    CLPSWEEP_RETURN_IF_ERROR(WritePoints(sweep_id, piece, stored, points_per_job, now, &written));
    CLPSWEEP_RETURN_IF_ERROR(FinishPoints(sweep_id, now, &written));
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s, Prepare("UPDATE sweeps SET points_to_write = points_to_write - ?2,"
                             " updated_at = max(updated_at, ?3) WHERE id = ?1"));
    CLPSWEEP_RETURN_IF_ERROR(
        s.BindInt(1, sweep_id).BindInt(2, static_cast<int64_t>(cut)).BindReal(3, now).Run());
    return static_cast<int64_t>(cut);
  });
}

absl::StatusOr<std::vector<SweepToWrite>> SqliteStore::SweepsToWrite() {
  absl::MutexLock lock(&mu_);
  return Transact(false, [&]() -> absl::StatusOr<std::vector<SweepToWrite>> {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s, Prepare("SELECT id, points_to_write FROM sweeps WHERE points_to_write > 0"
                             " AND cancelled = 0 ORDER BY id"));
    std::vector<SweepToWrite> sweeps;
    while (true) {
      CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) break;
      sweeps.push_back({.sweep_id = s.Int(0), .points = s.Int(1)});
    }
    return sweeps;
  });
}

absl::StatusOr<SweepInfo> SqliteStore::AddPoints(int64_t sweep_id,
                                                 const std::vector<engine::SweepPoint>& points,
                                                 double now) {
  CLPSWEEP_RETURN_IF_ERROR(CheckNow(now));
  std::vector<const engine::SweepPoint*> sorted;
  for (const engine::SweepPoint& p : points) {
    CLPSWEEP_RETURN_IF_ERROR(CheckNewPoint(p));
    sorted.push_back(&p);
  }
  std::sort(
      sorted.begin(), sorted.end(),
      [](const engine::SweepPoint* a, const engine::SweepPoint* b) { return a->index < b->index; });
  return Write([&]() -> absl::StatusOr<SweepInfo> {
    CLPSWEEP_ASSIGN_OR_RETURN(const SweepTakingPoints sweep,
                              LoadSweepTakingPoints(sweep_id, "no points can be added"));
    if (sweep.points_to_write > 0) {
      return absl::FailedPreconditionError(
          absl::StrCat("sweep ", sweep_id, " is still being stored (", sweep.points_to_write,
                       " of its points to write); add points once it is"));
    }
    const int points_per_job = sweep.points_per_job;
    // Points the sweep already holds (same key) are not added twice, and
    // new indexes must follow the existing ones.
    std::vector<const engine::SweepPoint*> fresh;
    for (const engine::SweepPoint* p : sorted) {
      // Two searches, by index and by key: as one OR, SQLite would read
      // every point of the sweep.
      CLPSWEEP_ASSIGN_OR_RETURN(
          Statement s,
          Prepare("SELECT 1 FROM sweep_points WHERE sweep_id = ?1 AND idx = ?3 UNION ALL"
                  " SELECT 1 FROM sweep_points WHERE sweep_id = ?1"
                  " AND " CLPSWEEP_POINT_KEY_IS("?2")));
      CLPSWEEP_ASSIGN_OR_RETURN(
          const bool exists,
          s.BindInt(1, sweep_id).BindText(2, p->key).BindInt(3, p->index).Step());
      if (!exists) fresh.push_back(p);
    }
    if (!fresh.empty()) {
      CLPSWEEP_RETURN_IF_ERROR(InsertPoints(sweep_id, fresh, points_per_job, now));
      CLPSWEEP_ASSIGN_OR_RETURN(
          Statement s, Prepare("UPDATE sweeps SET updated_at = max(updated_at, ?2) WHERE id = ?1"));
      CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, sweep_id).BindReal(2, now).Run());
    }
    return LoadSweepInfo(sweep_id);
  });
}

absl::StatusOr<SweepInfo> SqliteStore::GetSweep(int64_t sweep_id) {
  if (!readers_.empty()) return OnReader([&](SqliteStore* r) { return r->GetSweep(sweep_id); });
  absl::MutexLock lock(&mu_);
  return Transact(false, [&] { return LoadSweepInfo(sweep_id); });
}

absl::StatusOr<std::string> SqliteStore::GetSweepSpec(int64_t sweep_id) {
  if (!readers_.empty()) return OnReader([&](SqliteStore* r) { return r->GetSweepSpec(sweep_id); });
  absl::MutexLock lock(&mu_);
  return Transact(false, [&] { return GetSpecLocked(sweep_id); });
}

absl::Status SqliteStore::CheckSweepExists(int64_t sweep_id) {
  CLPSWEEP_ASSIGN_OR_RETURN(Statement s, Prepare("SELECT 1 FROM sweeps WHERE id = ?1"));
  CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
  if (!row) return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " not found"));
  return absl::OkStatus();
}

absl::StatusOr<std::string> SqliteStore::GetSpecLocked(int64_t sweep_id) {
  CLPSWEEP_ASSIGN_OR_RETURN(Statement s, Prepare("SELECT spec FROM sweeps WHERE id = ?1"));
  CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
  if (!row) return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " not found"));
  return std::string(s.Bytes(0));
}

absl::StatusOr<std::vector<SweepInfo>> SqliteStore::ListSweeps(int limit) {
  if (!readers_.empty()) return OnReader([&](SqliteStore* r) { return r->ListSweeps(limit); });
  absl::MutexLock lock(&mu_);
  return Transact(false, [&]() -> absl::StatusOr<std::vector<SweepInfo>> {
    std::vector<int64_t> ids;
    {
      CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                                Prepare("SELECT id FROM sweeps ORDER BY id DESC LIMIT ?1"));
      s.BindInt(1, std::max(limit, 0));
      while (true) {
        CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
        if (!row) break;
        ids.push_back(s.Int(0));
      }
    }
    std::vector<SweepInfo> sweeps;
    sweeps.reserve(ids.size());
    for (int64_t id : ids) {
      CLPSWEEP_ASSIGN_OR_RETURN(SweepInfo info, LoadSweepInfo(id));
      sweeps.push_back(std::move(info));
    }
    return sweeps;
  });
}

absl::StatusOr<SweepInfo> SqliteStore::CancelSweep(int64_t sweep_id, double now) {
  CLPSWEEP_RETURN_IF_ERROR(CheckNow(now));
  return Write([&]() -> absl::StatusOr<SweepInfo> {
    CLPSWEEP_ASSIGN_OR_RETURN(SweepInfo info, LoadSweepInfo(sweep_id));
    if (info.state == SweepState::kDone || info.state == SweepState::kFailed ||
        info.state == SweepState::kCancelled) {
      return info;
    }
    {
      CLPSWEEP_ASSIGN_OR_RETURN(
          Statement s, Prepare("UPDATE sweeps SET cancelled = 1, updated_at = max(updated_at, ?2)"
                               " WHERE id = ?1"));
      CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, sweep_id).BindReal(2, now).Run());
    }
    {
      CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                                Prepare("UPDATE jobs SET state = 'CANCELLED', updated_at = ?2"
                                        " WHERE sweep_id = ?1 AND state IN ('QUEUED', 'LEASED')"));
      CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, sweep_id).BindReal(2, now).Run());
    }
    {
      // Every open job is cancelled: none is leased, and no FAILED result
      // waits on a retry.
      CLPSWEEP_ASSIGN_OR_RETURN(
          Statement s, Prepare("UPDATE sweep_counts SET jobs_cancelled = jobs - jobs_closed,"
                               " jobs_leased = 0, failed_open = 0 WHERE sweep_id = ?1"));
      CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, sweep_id).Run());
    }
    return LoadSweepInfo(sweep_id);
  });
}

absl::StatusOr<std::vector<LeasedJob>> SqliteStore::LeaseJobs(const std::string& worker_id,
                                                              int max_jobs, int max_points,
                                                              double now, double ttl) {
  CLPSWEEP_RETURN_IF_ERROR(CheckNow(now));
  if (!(IsFinite(ttl) && ttl > 0)) return absl::InvalidArgumentError("ttl must be finite and > 0");
  return Write([&]() -> absl::StatusOr<std::vector<LeasedJob>> {
    CLPSWEEP_RETURN_IF_ERROR(ExpireLeases(now));
    std::vector<LeasedJob> leased;
    std::map<int64_t, std::string> specs;  // by sweep id
    int64_t points_leased = 0;
    // The counts, the sweeps touched and the lease token counter, each
    // written once when the jobs are leased rather than once a job.
    CountBatch counts;
    std::set<int64_t> touched;
    std::optional<int64_t> first_token;
    int64_t tokens = 0;
    bool full = false;
    while (!full && static_cast<int>(leased.size()) < max_jobs) {
      struct Candidate {
        int64_t job_id, sweep_id, attempts;
      };
      std::vector<Candidate> candidates;
      {
        CLPSWEEP_ASSIGN_OR_RETURN(
            Statement s, Prepare("SELECT id, sweep_id, attempts FROM jobs WHERE state = 'QUEUED'"
                                 " ORDER BY sweep_id, id LIMIT ?1"));
        s.BindInt(1, std::min(max_jobs - static_cast<int>(leased.size()), 256));
        while (true) {
          CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
          if (!row) break;
          candidates.push_back({s.Int(0), s.Int(1), s.Int(2)});
        }
      }
      if (candidates.empty()) break;
      for (const auto& [job_id, sweep_id, attempts] : candidates) {
        CLPSWEEP_ASSIGN_OR_RETURN(std::vector<JobPoint> points, LoadJobPoints(job_id));
        // Another sweep's jobs may have stored every point of this one since
        // it was queued: there is nothing left to run.
        if (std::all_of(points.begin(), points.end(),
                        [](const JobPoint& p) { return p.has_final_result; })) {
          CLPSWEEP_RETURN_IF_ERROR(MoveJob(job_id, sweep_id, "QUEUED", "DONE", "", now, &counts));
          touched.insert(sweep_id);
          continue;
        }
        const int64_t n = static_cast<int64_t>(points.size());
        if (max_points > 0 && !leased.empty() && points_leased + n > max_points) {
          full = true;
          break;
        }
        if (!first_token) {
          CLPSWEEP_ASSIGN_OR_RETURN(first_token, Counter("next_lease_token"));
        }
        const int64_t token = *first_token + tokens++;
        {
          // (Without RETURNING, which costs SQLite a table of its own a
          // statement: the attempt is the one read above, plus this one.)
          CLPSWEEP_ASSIGN_OR_RETURN(
              Statement s,
              Prepare("UPDATE jobs SET state = 'LEASED', attempts = ?6,"
                      " lease_token = ?2, worker_id = ?3, lease_expires_at = ?4, updated_at = ?5"
                      " WHERE id = ?1"));
          s.BindInt(1, job_id)
              .BindInt(2, token)
              .BindBorrowedText(3, worker_id)
              .BindReal(4, now + ttl)
              .BindReal(5, now)
              .BindInt(6, attempts + 1);
          CLPSWEEP_RETURN_IF_ERROR(s.Run());
          if (sqlite3_changes(conn_.db()) != 1) return absl::InternalError("lease: job vanished");
          LeasedJob job;
          job.job_id = job_id;
          job.lease_token = token;
          job.worker_id = worker_id;
          job.sweep_id = sweep_id;
          job.attempt = static_cast<int>(attempts + 1);
          for (JobPoint& p : points) job.points.push_back(std::move(p.ref));
          leased.push_back(std::move(job));
        }
        ++counts.deltas[sweep_id].jobs_leased;
        touched.insert(sweep_id);
        auto spec = specs.find(sweep_id);
        if (spec == specs.end()) {
          absl::StatusOr<std::string> bytes = GetSpecLocked(sweep_id);
          if (absl::IsNotFound(bytes.status())) {
            return absl::DataLossError(absl::StrCat("job ", job_id, ": no sweep"));
          }
          if (!bytes.ok()) return bytes.status();
          spec = specs.emplace(sweep_id, *std::move(bytes)).first;
        }
        leased.back().spec = spec->second;
        points_leased += n;
        if (static_cast<int>(leased.size()) >= max_jobs) break;
      }
    }
    if (tokens > 0) CLPSWEEP_RETURN_IF_ERROR(AddToCounter("next_lease_token", tokens));
    CLPSWEEP_RETURN_IF_ERROR(FlushCounts(&counts));
    for (int64_t sweep_id : touched) CLPSWEEP_RETURN_IF_ERROR(TouchSweep(sweep_id, now));
    return leased;
  });
}

absl::StatusOr<std::vector<JobLease>> SqliteStore::Heartbeat(const std::string& worker_id,
                                                             const std::vector<JobLease>& leases,
                                                             double now, double ttl) {
  CLPSWEEP_RETURN_IF_ERROR(CheckNow(now));
  if (!(IsFinite(ttl) && ttl > 0)) return absl::InvalidArgumentError("ttl must be finite and > 0");
  return Write([&]() -> absl::StatusOr<std::vector<JobLease>> {
    std::vector<JobLease> not_current;
    for (const JobLease& lease : leases) {
      absl::StatusOr<JobRow> job = LoadJob(lease.job_id);
      if (absl::IsNotFound(job.status())) {
        not_current.push_back(lease);
        continue;
      }
      if (!job.ok()) return job.status();
      if (!CheckLease(lease.job_id, *job, lease.lease_token, worker_id, now).ok()) {
        not_current.push_back(lease);
        continue;
      }
      CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                                Prepare("UPDATE jobs SET lease_expires_at = ?2 WHERE id = ?1"));
      CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, lease.job_id).BindReal(2, now + ttl).Run());
    }
    return not_current;
  });
}

absl::Status SqliteStore::CompleteJob(int64_t job_id, int64_t lease_token,
                                      const std::string& worker_id,
                                      const std::vector<KeyedResult>& results, double now) {
  return CompleteJobs({{job_id, lease_token, worker_id, results}}, now)[0];
}

std::vector<absl::Status> SqliteStore::CompleteJobs(const std::vector<JobResults>& jobs,
                                                    double now) {
  std::vector<absl::Status> statuses(jobs.size());
  if (absl::Status s = CheckNow(now); !s.ok()) {
    for (absl::Status& status : statuses) status = s;
    return statuses;
  }
  // What each result holds is checked before the write, which it does not
  // depend on, so that the store's one writer spends no time on it.
  std::vector<size_t> valid;  // the jobs whose results are well formed
  for (size_t i = 0; i < jobs.size(); ++i) {
    for (const KeyedResult& r : jobs[i].results) {
      statuses[i] = ValidateResult(r.key, r.result);
      if (!statuses[i].ok()) break;
    }
    if (statuses[i].ok()) valid.push_back(i);
  }
  std::vector<std::function<absl::Status()>> bodies;
  bodies.reserve(valid.size());
  for (size_t i : valid) {
    bodies.push_back([this, &job = jobs[i], now]() ABSL_NO_THREAD_SAFETY_ANALYSIS {
      return CompleteJobLocked(job.job_id, job.lease_token, job.worker_id, job.results, now);
    });
  }
  const std::vector<absl::FunctionRef<absl::Status()>> calls(bodies.begin(), bodies.end());
  std::vector<absl::Status> stored = group_.RunAll(calls);
  for (size_t k = 0; k < valid.size(); ++k) statuses[valid[k]] = std::move(stored[k]);
  return statuses;
}

absl::Status SqliteStore::CompleteJobLocked(int64_t job_id, int64_t lease_token,
                                            const std::string& worker_id,
                                            const std::vector<KeyedResult>& results, double now) {
  CLPSWEEP_ASSIGN_OR_RETURN(const JobRow job, LoadJob(job_id));
  // A retry of the completion that finished the job (its reply was lost,
  // or the call timed out after it landed): acknowledged, nothing changes.
  if (job.state == "DONE" && job.lease_token == lease_token && job.worker_id == worker_id) {
    return absl::OkStatus();
  }
  CLPSWEEP_RETURN_IF_ERROR(CheckLease(job_id, job, lease_token, worker_id, now));
  CLPSWEEP_ASSIGN_OR_RETURN(const std::vector<JobPoint> points, LoadJobKeys(job_id));
  // What each key holds, as read in this transaction, and its point id
  // (a job may hold a point twice; both are one key, and one result).
  struct KeyHeld {
    int64_t point_id = 0;
    Held held = Held::kNothing;
    bool failed = false;  // its result is FAILED once this job's is stored
  };
  std::map<std::string, KeyHeld> keys;
  for (const JobPoint& p : points) {
    keys[p.ref.key] = {.point_id = p.point_id,
                       .held = !p.has_result        ? Held::kNothing
                               : p.has_final_result ? Held::kFinal
                                                    : Held::kFailed};
  }
  std::set<std::string> covered;
  for (const KeyedResult& r : results) {
    if (keys.count(r.key) == 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("job ", job_id, ": result for point ", r.key, ", not one of the job's"));
    }
    if (!covered.insert(r.key).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("job ", job_id, ": two results for point ", r.key));
    }
  }
  for (const auto& [key, held] : keys) {
    if (covered.count(key) == 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("job ", job_id, ": no result for point ", key));
    }
  }
  // Every sweep holding a key written has changed, and the job's own:
  // touched once each, after the writes, rather than once a result, and
  // its counts updated once, with the job's own move to DONE.
  std::set<int64_t> touched = {job.sweep_id};
  CountBatch counts;
  for (const KeyedResult& r : results) {
    KeyHeld& at = keys[r.key];
    CLPSWEEP_ASSIGN_OR_RETURN(const bool written, StoreResult(at.point_id, r.key, r.result, now,
                                                              at.held, &touched, &counts));
    at.failed =
        written ? r.result.status == engine::PointStatus::kFailed : at.held == Held::kFailed;
  }
  // Every point has a result now, and the job's FAILED ones are those of
  // its keys: no need to read them again.
  JobTally tally;
  for (const JobPoint& p : points) tally.failed += keys[p.ref.key].failed ? 1 : 0;
  CLPSWEEP_RETURN_IF_ERROR(
      MoveJob(job_id, job.sweep_id, "LEASED", "DONE", "", now, &counts, &tally));
  CLPSWEEP_RETURN_IF_ERROR(FlushCounts(&counts));
  for (int64_t sweep_id : touched) CLPSWEEP_RETURN_IF_ERROR(TouchSweep(sweep_id, now));
  return absl::OkStatus();
}

absl::Status SqliteStore::FailJob(int64_t job_id, int64_t lease_token, const std::string& worker_id,
                                  const std::string& error, bool release, double now) {
  CLPSWEEP_RETURN_IF_ERROR(CheckNow(now));
  return Write([&]() -> absl::Status {
    CLPSWEEP_ASSIGN_OR_RETURN(const JobRow job, LoadJob(job_id));
    CLPSWEEP_RETURN_IF_ERROR(CheckLease(job_id, job, lease_token, worker_id, now));
    if (!release && job.attempts >= options_.max_attempts) {
      return FailJobForGood(job_id, job.sweep_id, error, now);
    }
    if (release) {
      // The lease took an attempt; an unrun job gives it back.
      CLPSWEEP_ASSIGN_OR_RETURN(
          Statement s, Prepare("UPDATE jobs SET attempts = max(attempts - 1, 0) WHERE id = ?1"));
      CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, job_id).Run());
    }
    CLPSWEEP_RETURN_IF_ERROR(MoveJob(job_id, job.sweep_id, "LEASED", "QUEUED", error, now));
    return TouchSweep(job.sweep_id, now);
  });
}

absl::StatusOr<LeasedJob> SqliteStore::GetJob(int64_t job_id) {
  if (!readers_.empty()) return OnReader([&](SqliteStore* r) { return r->GetJob(job_id); });
  absl::MutexLock lock(&mu_);
  return Transact(false, [&]() -> absl::StatusOr<LeasedJob> {
    CLPSWEEP_ASSIGN_OR_RETURN(const JobRow row, LoadJob(job_id));
    LeasedJob job;
    job.job_id = job_id;
    job.lease_token = row.lease_token.value_or(0);
    job.worker_id = row.worker_id;
    job.sweep_id = row.sweep_id;
    job.attempt = static_cast<int>(row.attempts);
    CLPSWEEP_ASSIGN_OR_RETURN(std::vector<JobPoint> points, LoadJobPoints(job_id));
    for (JobPoint& p : points) job.points.push_back(std::move(p.ref));
    CLPSWEEP_ASSIGN_OR_RETURN(job.spec, GetSpecLocked(row.sweep_id));
    return job;
  });
}

absl::StatusOr<std::vector<StoredPoint>> SqliteStore::GetSweepPoints(int64_t sweep_id,
                                                                     bool with_arrays) {
  if (!readers_.empty())
    return OnReader([&](SqliteStore* r) { return r->GetSweepPoints(sweep_id, with_arrays); });
  absl::MutexLock lock(&mu_);
  return Transact(false, [&]() -> absl::StatusOr<std::vector<StoredPoint>> {
    CLPSWEEP_RETURN_IF_ERROR(CheckSweepExists(sweep_id));
    CLPSWEEP_ASSIGN_OR_RETURN(Statement s, Prepare(kSelectSweepPoints));
    s.BindInt(1, sweep_id);
    std::vector<StoredPoint> points;
    while (true) {
      CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) break;
      CLPSWEEP_ASSIGN_OR_RETURN(StoredPoint point, ReadStoredPoint(s, with_arrays));
      points.push_back(std::move(point));
    }
    return points;
  });
}

absl::StatusOr<std::vector<StoredPoint>> SqliteStore::GetSweepPointsPage(int64_t sweep_id,
                                                                         int64_t after_index,
                                                                         int max_points,
                                                                         int64_t max_bytes) {
  if (!readers_.empty()) {
    return OnReader([&](SqliteStore* r) {
      return r->GetSweepPointsPage(sweep_id, after_index, max_points, max_bytes);
    });
  }
  absl::MutexLock lock(&mu_);
  return Transact(false, [&]() -> absl::StatusOr<std::vector<StoredPoint>> {
    CLPSWEEP_RETURN_IF_ERROR(CheckSweepExists(sweep_id));
    CLPSWEEP_ASSIGN_OR_RETURN(Statement s, Prepare(kSelectSweepPointsPage));
    s.BindInt(1, sweep_id).BindInt(2, after_index).BindInt(3, std::max(max_points, 1));
    std::vector<StoredPoint> points;
    int64_t bytes = 0;
    while (bytes < max_bytes) {
      CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) break;
      CLPSWEEP_ASSIGN_OR_RETURN(StoredPoint point, ReadStoredPoint(s, /*with_arrays=*/true));
      bytes += point.result ? ArrayBytes(*point.result) : 0;
      points.push_back(std::move(point));
    }
    return points;
  });
}

absl::StatusOr<std::vector<StoredPoint>> SqliteStore::GetSweepPointsAt(int64_t sweep_id,
                                                                       const PointSelector& select,
                                                                       bool with_arrays,
                                                                       SweepAxes* axes) {
  if (!readers_.empty()) {
    return OnReader(
        [&](SqliteStore* r) { return r->GetSweepPointsAt(sweep_id, select, with_arrays, axes); });
  }
  absl::MutexLock lock(&mu_);
  return Transact(false, [&]() -> absl::StatusOr<std::vector<StoredPoint>> {
    int64_t total = 0;
    {
      CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                                Prepare("SELECT points FROM sweep_counts WHERE sweep_id = ?1"));
      CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
      if (!row) {
        CLPSWEEP_RETURN_IF_ERROR(CheckSweepExists(sweep_id));
        return absl::DataLossError(absl::StrCat("sweep ", sweep_id, " has no counts"));
      }
      total = s.Int(0);
    }
    *axes = SweepAxes();
    {
      CLPSWEEP_ASSIGN_OR_RETURN(
          Statement s, Prepare("SELECT axis, value, detail FROM sweep_axes WHERE sweep_id = ?1"
                               " ORDER BY axis, value"));
      s.BindInt(1, sweep_id);
      while (true) {
        CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
        if (!row) break;
        const std::string axis = s.Text(0);
        const std::string detail = s.Text(2);
        if (axis == "robot") {
          int joints = 0;
          if (!absl::SimpleAtoi(detail, &joints)) {
            return absl::DataLossError(absl::StrCat("sweep_axes: robot joints '", detail, "'"));
          }
          axes->robots.push_back({static_cast<int>(s.Int(1)), joints});
        } else if (axis == "resolver") {
          absl::StatusOr<engine::ResolverKind> kind = engine::ParseResolver(detail);
          if (!kind.ok()) {
            return absl::DataLossError(absl::StrCat("sweep_axes: resolver kind '", detail, "'"));
          }
          axes->resolvers.push_back({static_cast<int>(s.Int(1)), *kind});
        } else if (axis == "r") {
          axes->r.push_back(s.Real(1));
        } else if (axis == "rho") {
          axes->rho.push_back(s.Real(1));
        } else if (axis == "w0") {
          axes->w0.push_back(s.Real(1));
        }
      }
    }
    const PointSelection selection = select(*axes);
    // Each axis' values to seek, sorted: the selection's, or all.
    auto values = [](const std::optional<std::vector<double>>& chosen,
                     const std::vector<double>& all) {
      std::vector<double> v = chosen ? *chosen : all;
      std::sort(v.begin(), v.end());
      v.erase(std::unique(v.begin(), v.end()), v.end());
      return v;
    };
    const std::vector<double> w0 = values(selection.w0, axes->w0);
    const std::vector<double> rho = values(selection.rho, axes->rho);
    const std::vector<double> r = values(selection.r, axes->r);
    // A seek by place per combination of the values, or one pass over the
    // sweep when there would be more seeks than a quarter of its points
    // (or more values than a statement binds).
    const double seeks = static_cast<double>(w0.size()) * rho.size() * r.size();
    const bool by_place = (selection.w0 || selection.rho || selection.r) &&
                          4 * seeks <= static_cast<double>(total) &&
                          w0.size() + rho.size() + r.size() < 30000;
    std::vector<StoredPoint> points;
    if (by_place) {
      std::string sql = kSelectSweepPointsByPlace;
      int param = 2;
      for (const auto& [column, list] :
           {std::pair<const char*, const std::vector<double>*>{"sp.w0", &w0},
            {"sp.rho", &rho},
            {"sp.r", &r}}) {
        absl::StrAppend(&sql, " AND ", column, " IN (");
        for (size_t i = 0; i < list->size(); ++i) {
          absl::StrAppend(&sql, i == 0 ? "?" : ", ?", param++);
        }
        absl::StrAppend(&sql, ")");
      }
      absl::StrAppend(&sql, " ORDER BY sp.idx");
      CLPSWEEP_ASSIGN_OR_RETURN(Statement s, PrepareOnce(conn_.db(), sql));
      s.BindInt(1, sweep_id);
      param = 2;
      for (const std::vector<double>* list : {&w0, &rho, &r}) {
        for (const double v : *list) s.BindReal(param++, v);
      }
      while (true) {
        CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
        if (!row) break;
        CLPSWEEP_ASSIGN_OR_RETURN(StoredPoint point, ReadStoredPoint(s, with_arrays));
        points.push_back(std::move(point));
      }
      return points;
    }
    const auto in = [](const std::vector<double>& sorted, double v) {
      return std::binary_search(sorted.begin(), sorted.end(), v);
    };
    CLPSWEEP_ASSIGN_OR_RETURN(Statement s, Prepare(kSelectSweepPoints));
    s.BindInt(1, sweep_id);
    while (true) {
      CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) break;
      CLPSWEEP_ASSIGN_OR_RETURN(const PointRef ref, ReadPointRef(s));
      if (!in(w0, ref.w0) || !in(rho, ref.rho) || !in(r, ref.r)) continue;
      CLPSWEEP_ASSIGN_OR_RETURN(StoredPoint point, ReadStoredPoint(s, with_arrays));
      points.push_back(std::move(point));
    }
    return points;
  });
}

absl::StatusOr<StoredPoint> SqliteStore::GetPoint(int64_t sweep_id, int64_t index) {
  if (!readers_.empty())
    return OnReader([&](SqliteStore* r) { return r->GetPoint(sweep_id, index); });
  absl::MutexLock lock(&mu_);
  return Transact(false, [&]() -> absl::StatusOr<StoredPoint> {
    CLPSWEEP_RETURN_IF_ERROR(CheckSweepExists(sweep_id));
    CLPSWEEP_ASSIGN_OR_RETURN(Statement s, Prepare(kSelectSweepPoint));
    CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).BindInt(2, index).Step());
    if (!row) {
      return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " has no point ", index));
    }
    return ReadStoredPoint(s, /*with_arrays=*/true);
  });
}

absl::StatusOr<int64_t> SqliteStore::NextPointIndex(int64_t sweep_id) {
  // On the writer's connection, not a reader's: an extension numbers its
  // points from this, so it must see every point committed before it.
  absl::MutexLock lock(&mu_);
  return Transact(false, [&]() -> absl::StatusOr<int64_t> {
    CLPSWEEP_RETURN_IF_ERROR(CheckSweepExists(sweep_id));
    return NextIndexLocked(sweep_id);
  });
}

absl::StatusOr<int64_t> SqliteStore::NextIndexLocked(int64_t sweep_id) {
  // The primary key's last entry of the sweep: one seek.
  CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                            Prepare("SELECT max(idx) FROM sweep_points WHERE sweep_id = ?1"));
  CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
  if (!row || s.IsNull(0)) return int64_t{0};
  return s.Int(0) + 1;
}

absl::StatusOr<StoreStats> SqliteStore::Stats() {
  if (!readers_.empty()) return OnReader([&](SqliteStore* r) { return r->Stats(); });
  absl::MutexLock lock(&mu_);
  return Transact(false, [&]() -> absl::StatusOr<StoreStats> {
    StoreStats stats;
    {
      CLPSWEEP_ASSIGN_OR_RETURN(Statement s,
                                Prepare("SELECT state, count(*) FROM jobs GROUP BY state"));
      while (true) {
        CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
        if (!row) break;
        const std::string state = s.Text(0);
        const int64_t n = s.Int(1);
        if (state == "QUEUED") stats.jobs_queued = n;
        if (state == "LEASED") stats.jobs_leased = n;
        if (state == "DONE") stats.jobs_done = n;
        if (state == "FAILED") stats.jobs_failed = n;
      }
    }
    CLPSWEEP_ASSIGN_OR_RETURN(stats.leases_expired, Counter("leases_expired"));
    {
      CLPSWEEP_ASSIGN_OR_RETURN(Statement s, Prepare("SELECT count(*) FROM results"));
      CLPSWEEP_RETURN_IF_ERROR(s.Step().status());
      stats.results = s.Int(0);
    }
    return stats;
  });
}

}  // namespace

absl::StatusOr<SweepInfo> RecountSweep(sqlite3* db, int64_t sweep_id) {
  const auto Prepare = [db](const char* sql) { return PrepareOnce(db, sql); };
  SweepInfo info;
  info.id = sweep_id;
  bool cancelled = false;
  {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("SELECT name, cancelled, created_at, updated_at, points_to_write FROM sweeps"
                " WHERE id = ?1"));
    CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
    if (!row) return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " not found"));
    info.name = s.Text(0);
    cancelled = s.Int(1) != 0;
    info.created_at = s.Real(2);
    info.updated_at = s.Real(3);
    info.points_to_write = s.Int(4);
  }
  int64_t with_result = 0, failed = 0;
  {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("SELECT count(*), count(r.point_id), coalesce(sum(r.status = 'FAILED'), 0),"
                " coalesce(sum(sp.cached), 0), coalesce(sum(r.status = 'SINGULAR'), 0),"
                " coalesce(sum(r.status = 'DIVERGED'), 0), coalesce(sum(sp.unreachable <> ''), 0)"
                " FROM sweep_points sp LEFT JOIN results r ON r.point_id = sp.point_id"
                " WHERE sp.sweep_id = ?1"));
    CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, sweep_id).Step().status());
    info.points_total = s.Int(0) + info.points_to_write;
    with_result = s.Int(1);
    failed = s.Int(2);
    info.points_cached = s.Int(3);
    info.points_singular = s.Int(4);
    info.points_diverged = s.Int(5);
    info.points_unreachable = s.Int(6);
  }
  int64_t failed_unsettled = 0;
  {
    // FAILED results an open job of this sweep is still to retry. Each point
    // is in at most one job of its sweep, so nothing is counted twice.
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s,
        // CROSS JOIN keeps SQLite from scanning the whole sweep for it.
        Prepare("SELECT count(*) FROM jobs j CROSS JOIN sweep_points sp"
                " ON sp.sweep_id = j.sweep_id AND sp.idx BETWEEN j.first_idx AND j.last_idx"
                " AND sp.job_id = j.id CROSS JOIN results r ON r.point_id = sp.point_id"
                " WHERE j.sweep_id = ?1 AND j.state IN ('QUEUED', 'LEASED')"
                " AND r.status = 'FAILED'"));
    CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, sweep_id).Step().status());
    failed_unsettled = s.Int(0);
  }
  int64_t failed_without_result = 0;
  {
    // Points whose job failed for good without a FAILED row for them (the
    // file could not take one): settled, as failed. Usually none.
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("SELECT count(*) FROM jobs j CROSS JOIN sweep_points sp"
                " ON sp.sweep_id = j.sweep_id AND sp.idx BETWEEN j.first_idx AND j.last_idx"
                " AND sp.job_id = j.id LEFT JOIN results r ON r.point_id = sp.point_id"
                " WHERE j.sweep_id = ?1 AND j.state = 'FAILED' AND r.point_id IS NULL"));
    CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, sweep_id).Step().status());
    failed_without_result = s.Int(0);
  }
  SettleCounts(with_result, failed, failed_unsettled, failed_without_result, &info);
  bool any_leased = false;
  {
    CLPSWEEP_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("SELECT count(*), coalesce(sum(state IN ('DONE', 'FAILED')), 0),"
                " coalesce(sum(state = 'CANCELLED'), 0), coalesce(sum(state = 'LEASED'), 0)"
                " FROM jobs WHERE sweep_id = ?1"
                " AND state IN ('QUEUED', 'LEASED', 'DONE', 'FAILED', 'CANCELLED')"));
    CLPSWEEP_RETURN_IF_ERROR(s.BindInt(1, sweep_id).Step().status());
    info.jobs_total = s.Int(0);
    info.jobs_done = s.Int(1);
    info.jobs_cancelled = s.Int(2);
    any_leased = s.Int(3) > 0;
  }
  info.state =
      DeriveState(cancelled, info.points_total, info.points_done, info.points_failed, any_leased);
  return info;
}

absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStore(const std::string& path,
                                                       const StoreOptions& options) {
  if (options.max_attempts < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_attempts is ", options.max_attempts, "; it must be >= 1"));
  }
  if (options.read_connections < 0) {
    return absl::InvalidArgumentError("read_connections must be >= 0");
  }
  if (options.checkpoint_pages < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("checkpoint_pages is ", options.checkpoint_pages, "; it must be >= 1"));
  }
  const bool in_memory = path == ":memory:";
  // One coordinator per file: the first holds an exclusive flock(2) on it
  // for as long as its store is open (the kernel drops it when the process
  // dies, kill -9 included). Readers are not affected: SQLite's own locks
  // are POSIX record locks, which flock does not touch.
  int lock_fd = -1;
  if (!in_memory) {
    lock_fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (lock_fd < 0) return ErrnoError(errno, absl::StrCat("sqlite: open ", path));
    if (::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
      const int error = errno;
      ::close(lock_fd);
      if (error == EWOULDBLOCK) {
        return absl::FailedPreconditionError(
            absl::StrCat("sqlite: the database ", path,
                         " is in use by another coordinator (or clpsweep run); one file serves one"
                         " coordinator at a time"));
      }
      return ErrnoError(error, absl::StrCat("sqlite: lock ", path));
    }
  }
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(
      path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, nullptr);
  // The store owns the handle and the lock from here, even a failed handle.
  auto store = std::make_unique<SqliteStore>(db, lock_fd, options);
  if (rc != SQLITE_OK) return SqliteStatus(rc, db, absl::StrCat("open ", path));
  if (absl::Status s = store->Init(in_memory); !s.ok()) {
    if (s.code() == absl::StatusCode::kDataLoss) {
      return absl::DataLossError(absl::StrCat(
          "sqlite: the database ", path, " is corrupt and is not served: ", s.message(),
          " (restore it from a backup, or start on a new file)"));
    }
    return s;
  }
  if (!in_memory) {
    CLPSWEEP_RETURN_IF_ERROR(store->OpenReaders(path));
    CLPSWEEP_RETURN_IF_ERROR(store->StartCheckpoints(path));
  }
  return store;
}

absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStoreReadOnly(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    if (errno == ENOENT) {
      return absl::NotFoundError(absl::StrCat(
          "database ", path, ": no such file (`clpsweep run` makes one in its --out folder)"));
    }
    return ErrnoError(errno, absl::StrCat("database ", path));
  }
  if (!S_ISREG(st.st_mode)) {
    return absl::FailedPreconditionError(absl::StrCat("database ", path, ": not a regular file"));
  }
  // A coordinator keeps the file's -wal while it has it open. Without one
  // nothing writes the file, and it is opened immutable, so that SQLite
  // makes no -wal or -shm beside it either; with one, it reads beside that
  // coordinator through its WAL, read-only.
  const bool served = ::access((path + "-wal").c_str(), F_OK) == 0;
  std::string uri = "file:";
  for (const char c : path) {
    // The URI's own characters, and any byte that is not plain, escaped.
    if (c == '%' || c == '?' || c == '#' || static_cast<unsigned char>(c) < 0x21 ||
        static_cast<unsigned char>(c) > 0x7e) {
      absl::StrAppend(&uri, absl::StrFormat("%%%02X", static_cast<unsigned char>(c)));
    } else {
      uri.push_back(c);
    }
  }
  absl::StrAppend(&uri, served ? "?mode=ro" : "?mode=ro&immutable=1");
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(uri.c_str(), &db,
                                 SQLITE_OPEN_READONLY | SQLITE_OPEN_URI | SQLITE_OPEN_NOMUTEX,
                                 nullptr);
  StoreOptions options;
  options.read_connections = 0;  // every call on this one read-only connection
  auto store = std::make_unique<SqliteStore>(db, /*lock_fd=*/-1, options);
  if (rc != SQLITE_OK) return SqliteStatus(rc, db, absl::StrCat("open ", path, " to read"));
  if (absl::Status s = store->InitReadOnly(); !s.ok()) {
    return absl::Status(s.code(), absl::StrCat("database ", path, ": ", s.message()));
  }
  return store;
}

}  // namespace clpsweep::server
