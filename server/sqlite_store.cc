// The Store of store.h on SQLite: one connection in WAL mode for writes,
// guarded by a mutex, and a few more for reads (a file database only), each
// lent to one read call at a time, so that reads wait neither for commits
// nor for each other. A method that only reads is one transaction of its
// own on a read connection: a snapshot of what was committed when it
// began. Methods
// that write share transactions (group commit): a write call queues, and
// the first one to find no group running leads one. It runs the queued calls
// in arrival order in one BEGIN IMMEDIATE transaction, each inside a
// savepoint of its own, takes in those that queue up while they run, and
// commits once. A call that fails is rolled back to its savepoint, so it
// changes nothing, and the others go on; no call returns before the COMMIT
// that holds it has returned. So every call is still atomic, and durable
// once it returns OK (synchronous = FULL syncs the WAL at each commit),
// while concurrent writers, workers uploading results, share one commit and
// one sync instead of paying one each. A lone writer waits for nobody.
//
// The schema (version 1) is kSchemaSql below; server/SCHEMA.md describes it
// for those who read the file directly. Keep the two in step, and bump
// kSchemaVersion for any change a reader of the old version would misread.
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
#include <bit>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "engine/point.h"
#include "engine/simulate.h"
#include "engine/sweep.h"
#include "server/store.h"

// Local status plumbing (Debian's abseil has no public status macros).
#define STORE_RETURN_IF_ERROR(expr)             \
  do {                                          \
    if (absl::Status _st = (expr); !_st.ok()) { \
      return _st;                               \
    }                                           \
  } while (0)
#define STORE_CONCAT_INNER(a, b) a##b
#define STORE_CONCAT(a, b) STORE_CONCAT_INNER(a, b)
#define STORE_ASSIGN_OR_RETURN(lhs, expr) \
  STORE_ASSIGN_OR_RETURN_IMPL(STORE_CONCAT(store_statusor_, __LINE__), lhs, expr)
#define STORE_ASSIGN_OR_RETURN_IMPL(tmp, lhs, expr) \
  auto tmp = (expr);                                \
  if (!tmp.ok()) return tmp.status();               \
  lhs = *std::move(tmp)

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

namespace {

constexpr int64_t kSchemaVersion = 4;
constexpr int kBusyTimeoutMs = 5000;
// The most calls one group commit holds, so the first of them waits at most
// for this many others.
constexpr size_t kMaxGroupCalls = 64;

// Schema version 1, which every store starts from: a new file is made at
// version 1 and migrated up (kMigrations), so that a new file and a migrated
// one have the same schema by construction. Conventions: times are Unix seconds; float64 columns
// have no declared type (see the file comment); BLOB arrays are little-endian float64 ("f64[]") or
// int64 ("i64[]"); NULL marks an absent optional value.
constexpr char kSchemaSql[] = R"sql(
-- Store-wide facts: ('schema_version', N).
CREATE TABLE schema_meta (
  key   TEXT PRIMARY KEY NOT NULL,
  value INTEGER NOT NULL
);

-- Store-wide counters: 'next_lease_token' (the fencing token the next lease
-- gets; tokens are unique and increasing over the store's life) and
-- 'leases_expired' (leases that expired, over the store's life).
CREATE TABLE counters (
  name  TEXT PRIMARY KEY NOT NULL,
  value INTEGER NOT NULL
);

-- One row per submitted sweep; ids increase, so a larger id is a newer sweep.
CREATE TABLE sweeps (
  id             INTEGER PRIMARY KEY,
  name           TEXT NOT NULL,
  spec           BLOB NOT NULL,      -- the submitted clpsweep.v1.SweepSpec, serialized
  points_per_job INTEGER NOT NULL CHECK (points_per_job >= 1),
  cancelled      INTEGER NOT NULL DEFAULT 0 CHECK (cancelled IN (0, 1)),
  created_at     NOT NULL,           -- float64, s
  updated_at     NOT NULL            -- float64, s: the last change to the sweep or its points
);

-- The grid points of each sweep. A point's result is in results under
-- point_key, shared by every sweep holding the same key.
CREATE TABLE sweep_points (
  sweep_id      INTEGER NOT NULL REFERENCES sweeps (id),
  idx           INTEGER NOT NULL,    -- grid position: robots, resolvers, r, rho, w0 (fastest)
  robot         INTEGER NOT NULL,    -- index into the spec's robots
  resolver      INTEGER NOT NULL,    -- index into the spec's resolvers
  joints        INTEGER NOT NULL,    -- joints of the robot
  resolver_kind TEXT NOT NULL CHECK (resolver_kind IN ('clp', 'olp', 'dls', 'gp')),
  r             NOT NULL,            -- float64, m
  rho           NOT NULL,            -- float64, m
  w0            NOT NULL,            -- float64, rad/s
  point_key     TEXT NOT NULL,       -- hex SHA-256 of the point's inputs
  cached        INTEGER NOT NULL CHECK (cached IN (0, 1)),  -- had a non-FAILED result at creation
  PRIMARY KEY (sweep_id, idx)
) WITHOUT ROWID;
CREATE INDEX sweep_points_by_key ON sweep_points (point_key);

-- One result per point key, stored once. A FAILED result may be replaced by
-- a later non-FAILED one; any other result is final.
CREATE TABLE results (
  point_key          TEXT PRIMARY KEY NOT NULL,
  status             TEXT NOT NULL CHECK (status IN ('OK', 'SINGULAR', 'DIVERGED', 'FAILED')),
  error              TEXT NOT NULL,  -- '' for OK
  stop_time          NOT NULL,       -- float64, s (SINGULAR, DIVERGED)
  tracking_error_max NOT NULL,       -- float64, m
  mu_min             NOT NULL,       -- float64, m^2
  mu_mean            NOT NULL,       -- float64, m^2
  mu_max             NOT NULL,       -- float64, m^2
  drift_norm         NOT NULL,       -- float64, rad per cycle
  drift_cycles       INTEGER NOT NULL,
  lambda1            NOT NULL,       -- float64, m^2
  lambda2            NOT NULL,       -- float64, m^2
  dim_l,                             -- float64 or NULL (undefined; see dim_l_reason)
  dim_l_reason       TEXT NOT NULL,
  joints             INTEGER NOT NULL,  -- rows of result_joints for this key, joint 0 .. joints-1
  computed_at        NOT NULL,       -- float64, s: when the store received it
  q0                 BLOB NOT NULL   -- f64[], rad: the initial posture used
  -- (version 2 adds columns here: kMigrations)
) WITHOUT ROWID;

-- Per-joint metrics of a result. Scalars first, arrays last, so reading the
-- scalars never touches the arrays' pages.
CREATE TABLE result_joints (
  point_key          TEXT NOT NULL REFERENCES results (point_key),
  joint              INTEGER NOT NULL CHECK (joint >= 0),
  drift              NOT NULL,       -- float64, rad per cycle
  dc                 NOT NULL,       -- float64, rad/s: |X_i(0)|
  dim_c,                             -- float64 or NULL (not computed)
  dim_c_r2,                          -- float64, NULL iff dim_c is
  has_spectrum       INTEGER NOT NULL CHECK (has_spectrum IN (0, 1)),
  spectrum_dc,                       -- float64, NULL iff has_spectrum = 0
  has_phase_plane    INTEGER NOT NULL CHECK (has_phase_plane IN (0, 1)),
  has_response       INTEGER NOT NULL CHECK (has_response IN (0, 1)),
  fit_k,                             -- float64, NULL: no fit (21)
  fit_a,                             -- float64, (rad/s)^alpha
  fit_b,                             -- float64, (rad/s)^alpha
  fit_alpha,                         -- float64
  fit_rms_db,                        -- float64, dB
  fit_error          TEXT,           -- why the fit is absent; NULL iff has_response = 0
  box_j              BLOB,           -- i64[]: levels j; NULL iff dim_c is
  box_eps            BLOB,           -- f64[]: eps = 2^-j
  box_counts         BLOB,           -- i64[]: boxes touched N(eps)
  spectrum_ratio     BLOB,           -- f64[]: w/w0; NULL iff has_spectrum = 0
  spectrum_magnitude BLOB,           -- f64[]: |X_i|, rad/s, as long as spectrum_ratio
  phase_q            BLOB,           -- f64[]: q_i, rad; NULL iff has_phase_plane = 0
  phase_qd           BLOB,           -- f64[]: qd_i, rad/s, as long as phase_q
  response_w         BLOB,           -- f64[]: band frequency, rad/s; NULL iff has_response = 0
  response_re        BLOB,           -- f64[]: Re G, rad/m
  response_im        BLOB,           -- f64[]: Im G, rad/m
  response_bins      BLOB,           -- i64[]: DFT bins per band
  -- (version 2 adds a column after the table's last: kMigrations)
  PRIMARY KEY (point_key, joint),
  CHECK ((dim_c IS NULL) = (dim_c_r2 IS NULL) AND (dim_c IS NULL) = (box_j IS NULL)),
  CHECK (has_spectrum = (spectrum_ratio IS NOT NULL) AND has_spectrum = (spectrum_dc IS NOT NULL)),
  CHECK (has_phase_plane = (phase_q IS NOT NULL)),
  CHECK (has_response = (response_w IS NOT NULL) AND has_response = (fit_error IS NOT NULL))
);

-- Jobs: a few points of one sweep, handed to workers under leases.
-- lease_token, worker_id and lease_expires_at describe the latest lease; it
-- is current only while state = 'LEASED'.
CREATE TABLE jobs (
  id               INTEGER PRIMARY KEY,
  sweep_id         INTEGER NOT NULL REFERENCES sweeps (id),
  state            TEXT NOT NULL
                   CHECK (state IN ('QUEUED', 'LEASED', 'DONE', 'FAILED', 'CANCELLED')),
  attempts         INTEGER NOT NULL DEFAULT 0,  -- leases that used an attempt
  lease_token      INTEGER,                     -- NULL before the first lease
  worker_id        TEXT,
  lease_expires_at,                             -- float64, s
  last_error       TEXT NOT NULL DEFAULT '',
  created_at       NOT NULL,                    -- float64, s
  updated_at       NOT NULL                     -- float64, s: the last change of state
);
CREATE INDEX jobs_by_state ON jobs (state, sweep_id, id);
CREATE INDEX jobs_by_sweep ON jobs (sweep_id, state);
CREATE UNIQUE INDEX jobs_by_lease_token ON jobs (lease_token);

-- The points of each job: sweep_points (jobs.sweep_id, idx). Every point of
-- a sweep without a non-FAILED result at its creation is in exactly one job.
CREATE TABLE job_points (
  job_id INTEGER NOT NULL REFERENCES jobs (id),
  idx    INTEGER NOT NULL,
  PRIMARY KEY (job_id, idx)
) WITHOUT ROWID;

INSERT INTO schema_meta (key, value) VALUES ('schema_version', 1);
INSERT INTO counters (name, value) VALUES ('next_lease_token', 1), ('leases_expired', 0);
)sql";

// The steps from each schema version to the next: kMigrations[v - 1] takes
// a file from version v to v + 1, in the transaction that opens the store.
//
// Version 2: the transient and the uncertainties (engine 4). Results stored
// by a version-1 build (engine 3 or older, which did not watch the
// transient) read as a transient of 0 cycles, not settled, UNSETTLED, with
// no settle steps, no dim_L blocks and no dim_C standard errors.
constexpr const char* kMigrations[] = {
    R"sql(
ALTER TABLE results ADD COLUMN transient_cycles INTEGER NOT NULL DEFAULT 0
  CHECK (transient_cycles >= 0);
ALTER TABLE results ADD COLUMN settled INTEGER NOT NULL DEFAULT 0 CHECK (settled IN (0, 1));
ALTER TABLE results ADD COLUMN regime TEXT NOT NULL DEFAULT 'UNSETTLED'
  CHECK (regime IN ('PERIODIC', 'CHAOTIC', 'UNSETTLED'));
ALTER TABLE results ADD COLUMN settle_step DEFAULT NULL;
ALTER TABLE results ADD COLUMN dim_l_min DEFAULT NULL;
ALTER TABLE results ADD COLUMN dim_l_max DEFAULT NULL;
ALTER TABLE results ADD COLUMN dim_l_std DEFAULT NULL;
ALTER TABLE results ADD COLUMN dim_l_blocks BLOB DEFAULT NULL;
ALTER TABLE results ADD COLUMN settle_steps BLOB NOT NULL DEFAULT x'';
ALTER TABLE result_joints ADD COLUMN dim_c_stderr DEFAULT NULL;
UPDATE schema_meta SET value = 2 WHERE key = 'schema_version';
)sql",
    // Version 3: LYAPUNOV, in a table of its own (a row only for a result
    // whose point asked for it), so results without it are untouched.
    R"sql(
CREATE TABLE result_lyapunov (
  point_key         TEXT PRIMARY KEY NOT NULL REFERENCES results (point_key),
  kaplan_yorke      NOT NULL,        -- float64
  step_seconds      NOT NULL,        -- float64, s: dt
  steps_per_cycle   NOT NULL,        -- float64: 2 pi / (w0 dt)
  exponents         BLOB NOT NULL,   -- f64[]: per step, k of them
  block_std         BLOB NOT NULL,   -- f64[]: per step, k
  convergence_steps BLOB NOT NULL,   -- i64[]: the steps of the running estimates
  convergence       BLOB NOT NULL    -- f64[]: per step, k for each of convergence_steps
) WITHOUT ROWID;
UPDATE schema_meta SET value = 3 WHERE key = 'schema_version';
)sql",
    // Version 4: a point of a sweep that skips unreachable points is kept
    // as a hole: the reason its arm cannot reach the circle, '' for a point
    // that runs. Such a point never has a job nor a results row.
    R"sql(
ALTER TABLE sweep_points ADD COLUMN unreachable TEXT NOT NULL DEFAULT '';
UPDATE schema_meta SET value = 4 WHERE key = 'schema_version';
)sql",
};
static_assert(std::size(kMigrations) == kSchemaVersion - 1);

// --- Errors -------------------------------------------------------------

// The one place SQLite's result codes become canonical codes.
absl::Status SqliteStatus(int rc, sqlite3* db, absl::string_view context) {
  const std::string message = absl::StrCat("sqlite: ", context, ": ",
                                           db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
  switch (rc & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_IOERR:
    case SQLITE_FULL:
    case SQLITE_CANTOPEN:
    case SQLITE_PROTOCOL:
    case SQLITE_READONLY:
    case SQLITE_PERM:
      return absl::UnavailableError(message);
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return absl::DataLossError(message);
    default:
      return absl::InternalError(message);
  }
}

// --- The schema's shape ---------------------------------------------------

// Rows of a query on `db`, each cell as text (NULL as "NULL"), with ?1
// bound to `arg` when it is not empty.
absl::StatusOr<std::vector<std::vector<std::string>>> QueryText(sqlite3* db, const char* sql,
                                                                absl::string_view arg = "") {
  sqlite3_stmt* stmt = nullptr;
  if (int rc = sqlite3_prepare_v2(db, sql, -1, &stmt, nullptr); rc != SQLITE_OK) {
    sqlite3_finalize(stmt);
    return SqliteStatus(rc, db, "read the schema");
  }
  if (!arg.empty()) sqlite3_bind_text(stmt, 1, arg.data(), static_cast<int>(arg.size()), nullptr);
  std::vector<std::vector<std::string>> rows;
  int rc;
  while ((rc = sqlite3_step(stmt)) == SQLITE_ROW) {
    std::vector<std::string>& row = rows.emplace_back();
    for (int i = 0; i < sqlite3_column_count(stmt); ++i) {
      const unsigned char* text = sqlite3_column_text(stmt, i);
      row.push_back(text == nullptr ? "NULL" : reinterpret_cast<const char*>(text));
    }
  }
  sqlite3_finalize(stmt);
  if (rc != SQLITE_DONE) return SqliteStatus(rc, db, "read the schema");
  return rows;
}

// A schema as what the store relies on: each table (its rowid-ness), each
// column by name (declared type, NOT NULL, default, primary-key position;
// not its position, so that a column added by a migration matches one in
// the DDL), and each index (its key columns, uniqueness and origin), keyed
// "table T", "column T.C", "index T.I". Comments and spelling in the DDL do
// not count.
using SchemaShape = std::map<std::string, std::string>;

absl::StatusOr<SchemaShape> ReadSchemaShape(sqlite3* db) {
  SchemaShape shape;
  STORE_ASSIGN_OR_RETURN(
      const auto tables,
      QueryText(db,
                "SELECT name, wr, strict FROM pragma_table_list"
                " WHERE schema = 'main' AND type = 'table' AND name NOT LIKE 'sqlite_%'"));
  for (const std::vector<std::string>& table : tables) {
    const std::string& name = table[0];
    shape["table " + name] = absl::StrCat("without_rowid=", table[1], " strict=", table[2]);
    STORE_ASSIGN_OR_RETURN(
        const auto columns,
        QueryText(db, "SELECT name, type, \"notnull\", dflt_value, pk FROM pragma_table_info(?1)",
                  name));
    for (const std::vector<std::string>& c : columns) {
      shape[absl::StrCat("column ", name, ".", c[0])] =
          absl::StrCat("type '", c[1], "' not_null=", c[2], " default=", c[3], " pk=", c[4]);
    }
    STORE_ASSIGN_OR_RETURN(
        const auto indexes,
        QueryText(db, "SELECT name, \"unique\", origin, partial FROM pragma_index_list(?1)", name));
    for (const std::vector<std::string>& index : indexes) {
      STORE_ASSIGN_OR_RETURN(const auto keys,
                             QueryText(db,
                                       "SELECT coalesce(name, cid), \"desc\", coll"
                                       " FROM pragma_index_xinfo(?1) WHERE key = 1 ORDER BY seqno",
                                       index[0]));
      std::string columns;
      for (const std::vector<std::string>& k : keys) {
        absl::StrAppend(&columns, columns.empty() ? "" : ",", k[0], k[1] == "1" ? " DESC" : "",
                        k[2] == "BINARY" ? "" : " COLLATE " + k[2]);
      }
      shape[absl::StrCat("index ", name, ".", index[0])] = absl::StrCat(
          "(", columns, ") unique=", index[1], " origin=", index[2], " partial=", index[3]);
    }
  }
  return shape;
}

// What the file's schema lacks or has otherwise than the store's: every
// table and index of `want` must be in `have` as it is there, and a store
// table has no column the store does not know. Tables, indexes and triggers
// an operator added elsewhere are left alone. Empty when they agree.
std::vector<std::string> SchemaDifferences(const SchemaShape& want, const SchemaShape& have) {
  // "column T.C" and "index T.I" belong to table T.
  const auto table_of = [](const std::string& what) {
    const size_t space = what.find(' ');
    return what.substr(space + 1, what.find('.') - space - 1);
  };
  std::vector<std::string> differences;
  for (const auto& [what, definition] : want) {
    const bool of_table = absl::StartsWith(what, "table ");
    // A missing table is named once, not with each of its columns.
    if (!of_table && have.count("table " + table_of(what)) == 0) continue;
    auto it = have.find(what);
    if (it == have.end()) {
      differences.push_back(absl::StrCat(what, " is missing"));
    } else if (it->second != definition) {
      differences.push_back(absl::StrCat(what, " is ", it->second, ", not ", definition));
    }
  }
  for (const auto& [what, definition] : have) {
    if (absl::StartsWith(what, "column ") && want.count("table " + table_of(what)) > 0 &&
        want.count(what) == 0) {
      differences.push_back(absl::StrCat(what, " is not one of the store's"));
    }
  }
  return differences;
}

// --- Little-endian arrays -------------------------------------------------

void AppendU64(uint64_t v, std::string* out) {
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

uint64_t ReadU64(const char* p) {
  uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= uint64_t{static_cast<unsigned char>(p[i])} << (8 * i);
  return v;
}

std::string EncodeF64(absl::Span<const double> values) {
  std::string out;
  out.reserve(8 * values.size());
  for (double v : values) AppendU64(std::bit_cast<uint64_t>(v), &out);
  return out;
}

template <typename Int>
std::string EncodeI64(absl::Span<const Int> values) {
  std::string out;
  out.reserve(8 * values.size());
  for (Int v : values) AppendU64(static_cast<uint64_t>(static_cast<int64_t>(v)), &out);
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

// --- Statements -----------------------------------------------------------

// A prepared statement borrowed for one use: bind (1-based), step, read
// columns (0-based). On destruction a cached statement is reset and its
// bindings cleared for the next user; an uncached one is finalized. A failed
// bind is kept and returned by the next Step, so binds chain unchecked.
class Statement {
 public:
  Statement(sqlite3_stmt* stmt, bool* in_use) : stmt_(stmt), in_use_(in_use) {}
  Statement(Statement&& other) noexcept
      : stmt_(std::exchange(other.stmt_, nullptr)),
        in_use_(std::exchange(other.in_use_, nullptr)),
        bind_status_(std::move(other.bind_status_)) {}
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  Statement& operator=(Statement&&) = delete;
  ~Statement() {
    if (stmt_ == nullptr) return;
    if (in_use_ != nullptr) {
      sqlite3_reset(stmt_);
      sqlite3_clear_bindings(stmt_);
      *in_use_ = false;
    } else {
      sqlite3_finalize(stmt_);
    }
  }

  Statement& BindInt(int i, int64_t v) { return Note(sqlite3_bind_int64(stmt_, i, v)); }
  Statement& BindReal(int i, double v) { return Note(sqlite3_bind_double(stmt_, i, v)); }
  Statement& BindOptReal(int i, const std::optional<double>& v) {
    return v.has_value() ? BindReal(i, *v) : BindNull(i);
  }
  Statement& BindNull(int i) { return Note(sqlite3_bind_null(stmt_, i)); }
  Statement& BindText(int i, absl::string_view v) {
    // A null data pointer would bind NULL, not ''.
    return Note(sqlite3_bind_text64(stmt_, i, v.data() != nullptr ? v.data() : "", v.size(),
                                    SQLITE_TRANSIENT, SQLITE_UTF8));
  }
  Statement& BindBlob(int i, absl::string_view v) {
    if (v.empty()) return Note(sqlite3_bind_zeroblob(stmt_, i, 0));
    return Note(sqlite3_bind_blob64(stmt_, i, v.data(), v.size(), SQLITE_TRANSIENT));
  }
  Statement& BindOptBlob(int i, const std::optional<std::string>& v) {
    return v.has_value() ? BindBlob(i, *v) : BindNull(i);
  }

  // True when a row is ready, false when the statement is done.
  absl::StatusOr<bool> Step() {
    if (!bind_status_.ok()) return bind_status_;
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    return SqliteStatus(rc, sqlite3_db_handle(stmt_), Context());
  }
  // Steps a statement that returns no row.
  absl::Status Run() {
    STORE_ASSIGN_OR_RETURN(const bool row, Step());
    if (row) return absl::InternalError(absl::StrCat("unexpected row from ", Context()));
    return absl::OkStatus();
  }

  bool IsNull(int col) const { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }
  int64_t Int(int col) const { return sqlite3_column_int64(stmt_, col); }
  double Real(int col) const { return sqlite3_column_double(stmt_, col); }
  std::optional<double> OptReal(int col) const {
    if (IsNull(col)) return std::nullopt;
    return Real(col);
  }
  std::string Text(int col) const {
    const unsigned char* p = sqlite3_column_text(stmt_, col);
    const int n = sqlite3_column_bytes(stmt_, col);
    return p == nullptr ? std::string() : std::string(reinterpret_cast<const char*>(p), n);
  }
  // Valid until the next Step.
  absl::string_view Bytes(int col) const {
    const void* p = sqlite3_column_blob(stmt_, col);
    const int n = sqlite3_column_bytes(stmt_, col);
    return p == nullptr ? absl::string_view() : absl::string_view(static_cast<const char*>(p), n);
  }

 private:
  Statement& Note(int rc) {
    if (rc != SQLITE_OK && bind_status_.ok()) {
      bind_status_ = SqliteStatus(rc, sqlite3_db_handle(stmt_), absl::StrCat("bind ", Context()));
    }
    return *this;
  }
  std::string Context() const {
    absl::string_view sql = sqlite3_sql(stmt_);
    while (!sql.empty() && (sql.front() == '\n' || sql.front() == ' ')) sql.remove_prefix(1);
    return std::string(sql.substr(0, 72));
  }

  sqlite3_stmt* stmt_;
  bool* in_use_;  // the cache's flag; null for an uncached statement
  absl::Status bind_status_;
};

// --- Rows -------------------------------------------------------------------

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

// INVALID_ARGUMENT for a result the schema cannot hold exactly: an unknown
// status, a NaN where a scalar goes (SQLite stores NaN as NULL), or paired
// arrays of different lengths.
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
// ReadResultRow; the joints come from kSelectJoints*.
#define STORE_POINT_COLUMNS                                                                   \
  "sp.idx, sp.robot, sp.resolver, sp.joints, sp.resolver_kind, sp.r, sp.rho, sp.w0, "         \
  "sp.point_key, r.status, r.error, r.stop_time, r.tracking_error_max, r.mu_min, r.mu_mean, " \
  "r.mu_max, r.drift_norm, r.drift_cycles, r.lambda1, r.lambda2, r.dim_l, r.dim_l_reason, "   \
  "r.joints, r.q0, r.transient_cycles, r.settled, r.regime, r.settle_step, r.dim_l_min, "     \
  "r.dim_l_max, r.dim_l_std, r.dim_l_blocks, r.settle_steps, sp.unreachable"
constexpr int kResultColumn = 9;        // r.status
constexpr int kUnreachableColumn = 33;  // sp.unreachable
#define STORE_JOINT_SCALARS                                                               \
  "joint, drift, dc, dim_c, dim_c_r2, has_spectrum, spectrum_dc, has_phase_plane, "       \
  "has_response, fit_k, fit_a, fit_b, fit_alpha, fit_rms_db, fit_error, box_j, box_eps, " \
  "box_counts, dim_c_stderr"

constexpr char kSelectSweepPoints[] =
    "SELECT " STORE_POINT_COLUMNS
    " FROM sweep_points sp LEFT JOIN results r ON r.point_key = sp.point_key"
    " WHERE sp.sweep_id = ?1 ORDER BY sp.idx";
constexpr char kSelectSweepPointsPage[] =
    "SELECT " STORE_POINT_COLUMNS
    " FROM sweep_points sp LEFT JOIN results r ON r.point_key = sp.point_key"
    " WHERE sp.sweep_id = ?1 AND sp.idx > ?2 ORDER BY sp.idx LIMIT ?3";
constexpr char kSelectSweepPoint[] =
    "SELECT " STORE_POINT_COLUMNS
    " FROM sweep_points sp LEFT JOIN results r ON r.point_key = sp.point_key"
    " WHERE sp.sweep_id = ?1 AND sp.idx = ?2";
constexpr char kSelectJointsWithArrays[] =
    "SELECT " STORE_JOINT_SCALARS
    ", spectrum_ratio, spectrum_magnitude, phase_q, phase_qd, response_w, response_re,"
    " response_im, response_bins FROM result_joints WHERE point_key = ?1 ORDER BY joint";
constexpr char kSelectJointsScalars[] =
    "SELECT " STORE_JOINT_SCALARS " FROM result_joints WHERE point_key = ?1 ORDER BY joint";
#undef STORE_POINT_COLUMNS
#undef STORE_JOINT_SCALARS

absl::StatusOr<PointRef> ReadPointRef(const Statement& s) {
  PointRef ref;
  ref.index = s.Int(0);
  ref.robot = static_cast<int>(s.Int(1));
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
  return ref;
}

// One result_joints row read by kSelectJoints*; the arrays of columns 19..26
// only when with_arrays (the optionals stay present either way, with their
// scalars, so a caller still sees which analyses ran).
absl::StatusOr<engine::JointMetrics> ReadJoint(const Statement& s, bool with_arrays) {
  engine::JointMetrics j;
  j.drift = s.Real(1);
  j.dc = s.Real(2);
  if (!s.IsNull(3)) {
    engine::BoxDimension d;
    d.dim = s.Real(3);
    d.r2 = s.Real(4);
    d.stderr_dim = s.OptReal(18);
    STORE_ASSIGN_OR_RETURN(std::vector<int64_t> level, DecodeI64(s.Bytes(15), "box_j"));
    STORE_ASSIGN_OR_RETURN(std::vector<double> eps, DecodeF64(s.Bytes(16), "box_eps"));
    STORE_ASSIGN_OR_RETURN(std::vector<int64_t> count, DecodeI64(s.Bytes(17), "box_counts"));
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
      STORE_ASSIGN_OR_RETURN(sp.ratio, DecodeF64(s.Bytes(19), "spectrum_ratio"));
      STORE_ASSIGN_OR_RETURN(sp.magnitude, DecodeF64(s.Bytes(20), "spectrum_magnitude"));
    }
    j.spectrum = std::move(sp);
  }
  if (s.Int(7) != 0) {
    engine::PhasePlane pp;
    if (with_arrays) {
      STORE_ASSIGN_OR_RETURN(pp.q, DecodeF64(s.Bytes(21), "phase_q"));
      STORE_ASSIGN_OR_RETURN(pp.qd, DecodeF64(s.Bytes(22), "phase_qd"));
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
      STORE_ASSIGN_OR_RETURN(std::vector<double> w, DecodeF64(s.Bytes(23), "response_w"));
      STORE_ASSIGN_OR_RETURN(std::vector<double> re, DecodeF64(s.Bytes(24), "response_re"));
      STORE_ASSIGN_OR_RETURN(std::vector<double> im, DecodeF64(s.Bytes(25), "response_im"));
      STORE_ASSIGN_OR_RETURN(std::vector<int64_t> bins, DecodeI64(s.Bytes(26), "response_bins"));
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

// The bytes of a result's arrays, as the export pages count them.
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
  bool has_result = false;        // any result, FAILED included
  bool has_final_result = false;  // a non-FAILED result, which nothing replaces
};

// --- The store ------------------------------------------------------------

class SqliteStore : public Store {
 public:
  // lock_fd: the file's flock, released (closed) after the connection, or -1.
  SqliteStore(sqlite3* db, int lock_fd, const StoreOptions& options)
      : db_(db), lock_fd_(lock_fd), options_(options) {}
  ~SqliteStore() override {
    readers_.clear();
    for (auto& [sql, cached] : cache_) sqlite3_finalize(cached.stmt);
    sqlite3_close(db_);
    // Closing any descriptor of the file drops this process's POSIX locks
    // on it, SQLite's included: only once SQLite is done with it.
    if (lock_fd_ >= 0) ::close(lock_fd_);
  }

  // Opens options_.read_connections connections of their own on the file at
  // `path` for the read calls. REQUIRES: Init has succeeded on a file.
  absl::Status OpenReaders(const std::string& path);
  // Sets a read connection up: read-only, SQLite's waits, its own cache.
  absl::Status InitReader();

  // Sets the connection up and creates or checks the schema.
  absl::Status Init(bool in_memory);
  // Sets a read-only connection up (OpenSqliteStoreReadOnly) and checks
  // the file's schema without changing anything.
  absl::Status InitReadOnly();

  absl::StatusOr<SweepInfo> CreateSweep(const NewSweep& sweep, double now) override;
  absl::StatusOr<SweepInfo> AddPoints(int64_t sweep_id,
                                      const std::vector<engine::SweepPoint>& points,
                                      double now) override;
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
  absl::Status FailJob(int64_t job_id, int64_t lease_token, const std::string& worker_id,
                       const std::string& error, bool release, double now) override;
  absl::StatusOr<LeasedJob> GetJob(int64_t job_id) override;
  absl::StatusOr<std::vector<StoredPoint>> GetSweepPoints(int64_t sweep_id,
                                                          bool with_arrays) override;
  absl::StatusOr<std::vector<StoredPoint>> GetSweepPointsPage(int64_t sweep_id, int64_t after_index,
                                                              int max_points,
                                                              int64_t max_bytes) override;
  absl::StatusOr<StoredPoint> GetPoint(int64_t sweep_id, int64_t index) override;
  absl::StatusOr<StoreStats> Stats() override;

 private:
  // A write call waiting for the transaction that runs it.
  struct PendingWrite {
    explicit PendingWrite(absl::FunctionRef<absl::Status()> run) : body(run) {}
    absl::FunctionRef<absl::Status()> body;  // runs the call, returns its status
    absl::Status status;                     // its outcome, set by the group's leader
    bool done = false;                       // guarded by queue_mu_
  };

  // Runs body, which writes, in a group transaction (see the file comment)
  // and returns what it returned once that transaction has committed; the
  // commit's error instead if the commit failed. Takes mu_ itself: call it
  // without holding mu_. body may run more than once (when SQLite abandons
  // a group's transaction, the calls it held run again in a fresh one), so
  // it must touch nothing but the database and its own result.
  template <typename Body>
  auto Write(Body body) -> decltype(body());
  // Queues the call and waits until a group has run it, leading the group
  // itself when no other thread is.
  void RunInGroup(PendingWrite* write);

  // Runs read(reader) on a free read connection, waiting for one when all
  // are lent; read(this) when the store has none.
  template <typename Read>
  auto OnReader(Read read) -> decltype(read(this));

  // Takes up to `max` calls from the front of the queue.
  std::vector<PendingWrite*> TakeQueued(size_t max);

  // Everything below runs with mu_ held.
  // Takes the queued calls and runs them in one transaction, each in a
  // savepoint of its own, with the calls that queue up while they run;
  // sets each one's status and returns them all.
  std::vector<PendingWrite*> CommitGroup();
  absl::Status Exec(const char* sql);
  absl::StatusOr<Statement> Prepare(const char* sql);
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
  absl::StatusOr<JobRow> LoadJob(int64_t job_id);
  absl::Status CheckLease(int64_t job_id, const JobRow& job, int64_t token,
                          const std::string& worker_id, double now);
  absl::StatusOr<std::vector<JobPoint>> LoadJobPoints(int64_t job_id);
  absl::Status TouchSweep(int64_t sweep_id, double now);
  absl::Status SetJobState(int64_t job_id, absl::string_view state, absl::string_view error,
                           double now);
  // Stores the result under key unless one is there (a FAILED one gives way
  // to a non-FAILED one); true when it wrote.
  absl::StatusOr<bool> StoreResult(const std::string& key, const engine::PointResult& result,
                                   double now);
  // Marks the job FAILED with `error`, storing a FAILED result with it for
  // each of its points without a result.
  absl::Status FailJobForGood(int64_t job_id, int64_t sweep_id, const std::string& error,
                              double now);
  absl::Status ExpireLeases(double now);
  absl::StatusOr<std::vector<engine::JointMetrics>> LoadJoints(const std::string& key,
                                                               int64_t count, bool with_arrays);
  // LYAPUNOV's row of a result (schema 3), if any; without the arrays, no
  // convergence curve.
  absl::Status StoreLyapunov(const std::string& key, const engine::LyapunovResult& lyapunov);
  absl::StatusOr<std::optional<engine::LyapunovResult>> LoadLyapunov(const std::string& key,
                                                                     size_t joints,
                                                                     bool with_arrays);
  // The point of the current row of a kSelectSweepPoint* statement.
  absl::StatusOr<StoredPoint> ReadStoredPoint(const Statement& s, bool with_arrays);

  struct CachedStatement {
    sqlite3_stmt* stmt = nullptr;
    bool in_use = false;
  };

  std::mutex mu_;  // serialises every use of the connection
  sqlite3* db_;    // guarded by mu_
  const int lock_fd_;
  const StoreOptions options_;
  std::unordered_map<std::string, CachedStatement> cache_;  // guarded by mu_

  // The read connections (each a SqliteStore without readers of its own),
  // and those not lent, guarded by readers_mu_.
  std::vector<std::unique_ptr<SqliteStore>> readers_;
  std::mutex readers_mu_;
  std::condition_variable readers_cv_;
  std::vector<SqliteStore*> free_readers_;

  // The group commit's queue. queue_mu_ guards queue_, leading_ and every
  // PendingWrite::done; it is never held while waiting for mu_.
  std::mutex queue_mu_;
  std::condition_variable queue_cv_;
  std::vector<PendingWrite*> queue_;  // calls waiting for the next group
  bool leading_ = false;              // a thread is running a group
};

absl::Status SqliteStore::Exec(const char* sql) {
  char* error = nullptr;
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &error);
  if (rc == SQLITE_OK) return absl::OkStatus();
  std::string context = error != nullptr ? error : "";
  sqlite3_free(error);
  absl::string_view head = sql;
  while (!head.empty() && (head.front() == '\n' || head.front() == ' ')) head.remove_prefix(1);
  return SqliteStatus(rc, db_, head.substr(0, 40));
}

absl::StatusOr<Statement> SqliteStore::Prepare(const char* sql) {
  auto it = cache_.find(sql);
  if (it != cache_.end() && !it->second.in_use) {
    it->second.in_use = true;
    return Statement(it->second.stmt, &it->second.in_use);
  }
  sqlite3_stmt* stmt = nullptr;
  const int rc = sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &stmt, nullptr);
  if (rc != SQLITE_OK) {
    sqlite3_finalize(stmt);
    return SqliteStatus(rc, db_, absl::StrCat("prepare ", absl::string_view(sql).substr(0, 60)));
  }
  if (it != cache_.end()) return Statement(stmt, nullptr);  // the cached one is busy: nested use
  CachedStatement& cached = cache_[sql];
  cached = {stmt, true};
  return Statement(stmt, &cached.in_use);
}

template <typename Read>
auto SqliteStore::OnReader(Read read) -> decltype(read(this)) {
  if (readers_.empty()) return read(this);
  SqliteStore* reader = nullptr;
  {
    std::unique_lock<std::mutex> lock(readers_mu_);
    readers_cv_.wait(lock, [this] { return !free_readers_.empty(); });
    reader = free_readers_.back();
    free_readers_.pop_back();
  }
  auto result = read(reader);
  {
    std::lock_guard<std::mutex> lock(readers_mu_);
    free_readers_.push_back(reader);
  }
  readers_cv_.notify_one();
  return result;
}

absl::Status SqliteStore::OpenReaders(const std::string& path) {
  for (int i = 0; i < options_.read_connections; ++i) {
    sqlite3* db = nullptr;
    const int rc =
        sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX, nullptr);
    auto reader = std::make_unique<SqliteStore>(db, /*lock_fd=*/-1, options_);
    if (rc != SQLITE_OK) return SqliteStatus(rc, db, absl::StrCat("open ", path, " to read"));
    STORE_RETURN_IF_ERROR(reader->InitReader());
    free_readers_.push_back(reader.get());
    readers_.push_back(std::move(reader));
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::InitReader() {
  std::lock_guard<std::mutex> lock(mu_);
  sqlite3_busy_timeout(db_, kBusyTimeoutMs);
  // A read connection never writes, whatever a bug might ask of it.
  STORE_RETURN_IF_ERROR(Exec("PRAGMA query_only = 1"));
  STORE_RETURN_IF_ERROR(Exec("PRAGMA cache_size = -16384"));
  return Exec("PRAGMA temp_store = MEMORY");
}

template <typename Body>
auto SqliteStore::Transact(bool write, Body body) -> decltype(body()) {
  STORE_RETURN_IF_ERROR(Exec(write ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED"));
  auto result = body();
  if (result.ok()) {
    absl::Status commit = Exec("COMMIT");
    if (commit.ok()) return result;
    result = decltype(body())(commit);
  }
  // SQLite may have rolled back already (on SQLITE_FULL, for one).
  if (sqlite3_get_autocommit(db_) == 0) Exec("ROLLBACK").IgnoreError();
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
  PendingWrite write(run);
  RunInGroup(&write);
  if (!write.status.ok()) return write.status;
  return *std::move(result);
}

void SqliteStore::RunInGroup(PendingWrite* write) {
  std::unique_lock<std::mutex> lock(queue_mu_);
  queue_.push_back(write);
  while (!write->done) {
    if (leading_) {
      queue_cv_.wait(lock);
      continue;
    }
    // Lead a group: ours and every call queued before it commits.
    leading_ = true;
    lock.unlock();
    std::vector<PendingWrite*> group;
    {
      std::lock_guard<std::mutex> db_lock(mu_);
      group = CommitGroup();
    }
    lock.lock();
    for (PendingWrite* w : group) w->done = true;
    leading_ = false;
    queue_cv_.notify_all();
  }
}

std::vector<SqliteStore::PendingWrite*> SqliteStore::TakeQueued(size_t max) {
  std::lock_guard<std::mutex> lock(queue_mu_);
  const size_t n = std::min(max, queue_.size());
  std::vector<PendingWrite*> taken(queue_.begin(), queue_.begin() + static_cast<ptrdiff_t>(n));
  queue_.erase(queue_.begin(), queue_.begin() + static_cast<ptrdiff_t>(n));
  return taken;
}

std::vector<SqliteStore::PendingWrite*> SqliteStore::CommitGroup() {
  std::vector<PendingWrite*> group = TakeQueued(kMaxGroupCalls);
  std::vector<PendingWrite*> to_run = group;  // in this transaction, in order
  while (true) {
    if (absl::Status begin = Exec("BEGIN IMMEDIATE"); !begin.ok()) {
      for (PendingWrite* w : to_run) w->status = begin;
      return group;
    }
    std::vector<PendingWrite*> applied;  // released into the transaction
    size_t next = 0;
    bool abandoned = false;
    // Ends the transaction after a failure that leaves it unusable (SQLite
    // rolls a transaction back by itself on some errors, SQLITE_FULL for
    // one): `w` gets `status`, and what the transaction held is undone.
    auto abandon = [&](PendingWrite* w, absl::Status status) {
      w->status = status.ok() ? absl::UnavailableError("sqlite: the transaction was rolled back")
                              : std::move(status);
      if (sqlite3_get_autocommit(db_) == 0) Exec("ROLLBACK").IgnoreError();
      abandoned = true;
    };
    while (!abandoned) {
      if (next == to_run.size()) {
        // Calls that arrived while these ran join the same commit.
        std::vector<PendingWrite*> more = TakeQueued(kMaxGroupCalls - group.size());
        if (more.empty()) break;
        group.insert(group.end(), more.begin(), more.end());
        to_run.insert(to_run.end(), more.begin(), more.end());
      }
      PendingWrite* w = to_run[next++];
      if (absl::Status savepoint = Exec("SAVEPOINT store_call"); !savepoint.ok()) {
        abandon(w, savepoint);
        break;
      }
      absl::Status status = w->body();
      if (sqlite3_get_autocommit(db_) != 0) {
        abandon(w, status);
      } else if (status.ok()) {
        if (absl::Status release = Exec("RELEASE store_call"); !release.ok()) {
          abandon(w, release);
        } else {
          applied.push_back(w);
        }
      } else {
        // The call failed: undo its writes and keep the others'.
        absl::Status undo = Exec("ROLLBACK TO store_call");
        if (undo.ok()) undo = Exec("RELEASE store_call");
        if (undo.ok()) {
          w->status = status;
        } else {
          abandon(w, status);
        }
      }
    }
    if (abandoned) {
      // What the transaction held is undone: its calls run again in a new
      // one, then those not run yet. Each pass settles at least one call
      // (the one that failed), so this ends.
      std::vector<PendingWrite*> again = std::move(applied);
      again.insert(again.end(), to_run.begin() + static_cast<ptrdiff_t>(next), to_run.end());
      to_run = std::move(again);
      if (to_run.empty()) return group;
      continue;
    }
    absl::Status commit = Exec("COMMIT");
    if (!commit.ok() && sqlite3_get_autocommit(db_) == 0) Exec("ROLLBACK").IgnoreError();
    for (PendingWrite* w : applied) w->status = commit;
    return group;
  }
}

absl::Status SqliteStore::Init(bool in_memory) {
  std::lock_guard<std::mutex> lock(mu_);
  sqlite3_busy_timeout(db_, kBusyTimeoutMs);
  {
    STORE_ASSIGN_OR_RETURN(Statement wal, Prepare("PRAGMA journal_mode = WAL"));
    STORE_ASSIGN_OR_RETURN(const bool row, wal.Step());
    const std::string mode = row ? wal.Text(0) : "";
    // An in-memory database has no journal file to put in WAL mode.
    if (!in_memory && mode != "wal") {
      return absl::FailedPreconditionError(
          absl::StrCat("sqlite: cannot use WAL mode (journal mode is '", mode, "')"));
    }
  }
  // FULL: each commit syncs the WAL, so a committed result survives power loss.
  STORE_RETURN_IF_ERROR(Exec("PRAGMA synchronous = FULL"));
  STORE_RETURN_IF_ERROR(Exec("PRAGMA foreign_keys = ON"));
  // Point keys are hashes, so each stored result lands on a leaf of its own
  // in results and in result_joints' key index; with SQLite's default 2 MiB
  // of cache most of those leaves are read back from the file on every
  // CompleteJob. 64 MiB keeps the indexes of a few hundred thousand results.
  STORE_RETURN_IF_ERROR(Exec("PRAGMA cache_size = -65536"));
  // A checkpoint (copying the WAL into the database and syncing both) runs
  // inside the commit that takes the WAL past this many pages. 8192 pages
  // (32 MiB) rather than SQLite's 1000: checkpoints are rarer, and a page
  // rewritten by many commits in between (a sweep's row, the jobs' indexes)
  // is copied once.
  STORE_RETURN_IF_ERROR(Exec("PRAGMA wal_autocheckpoint = 8192"));
  // Statement journals in memory. SQLite keeps one for a statement that
  // writes inside a transaction, to undo that statement alone should it
  // fail; in a file, that was an open, writes and an unlink in /var/tmp
  // every few results, and 40% of the store's write calls.
  STORE_RETURN_IF_ERROR(Exec("PRAGMA temp_store = MEMORY"));
  bool created = false;
  STORE_RETURN_IF_ERROR(Transact(true, [&] { return EnsureSchema(&created); }));
  if (created) return absl::OkStatus();
  return CheckFile();
}

absl::Status SqliteStore::InitReadOnly() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    // The first read of the file is where SQLite finds it is not a database.
    if (!QueryText(db_, "SELECT count(*) FROM sqlite_master").ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat("not a SQLite database (", sqlite3_errmsg(db_), ")"));
    }
  }
  STORE_RETURN_IF_ERROR(InitReader());
  std::lock_guard<std::mutex> lock(mu_);
  STORE_ASSIGN_OR_RETURN(
      const auto meta,
      QueryText(db_, "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = ?1",
                "schema_meta"));
  if (meta.empty() || meta[0].empty() || meta[0][0] != "1") {
    return absl::FailedPreconditionError(
        "a SQLite database but not a clpsweep one (it has no schema_meta table)");
  }
  STORE_ASSIGN_OR_RETURN(
      const auto version,
      QueryText(db_, "SELECT value FROM schema_meta WHERE key = 'schema_version'"));
  int64_t found = 0;
  if (version.empty() || version[0].empty() || !absl::SimpleAtoi(version[0][0], &found)) {
    return absl::FailedPreconditionError("schema_meta has no schema_version");
  }
  if (found < kSchemaVersion) {
    return absl::FailedPreconditionError(absl::StrCat(
        "schema version ", found, ", older than this build's ", kSchemaVersion,
        "; it is read without changing it, so migrate it first by opening it once with "
        "`clpsweep run` (the same --db) or clpsweep-server"));
  }
  if (found > kSchemaVersion) {
    return absl::FailedPreconditionError(absl::StrCat(
        "schema version ", found, ", newer than this build's ", kSchemaVersion,
        ": read it with a newer clpsweep"));
  }
  return CheckFile();
}

absl::Status SqliteStore::CheckFile() {
  // The expected shape is read from the DDL itself, run on a fresh
  // in-memory database, so this check follows every change to kSchemaSql.
  sqlite3* fresh = nullptr;
  const int rc = sqlite3_open_v2(":memory:", &fresh, SQLITE_OPEN_READWRITE, nullptr);
  std::unique_ptr<sqlite3, int (*)(sqlite3*)> closer(fresh, &sqlite3_close);
  if (rc != SQLITE_OK) return SqliteStatus(rc, fresh, "open an in-memory database");
  // A new file is made as version 1 and migrated, so the expected shape is too.
  if (int exec = sqlite3_exec(fresh, kSchemaSql, nullptr, nullptr, nullptr); exec != SQLITE_OK) {
    return SqliteStatus(exec, fresh, "create the schema in memory");
  }
  for (const char* migration : kMigrations) {
    if (int exec = sqlite3_exec(fresh, migration, nullptr, nullptr, nullptr); exec != SQLITE_OK) {
      return SqliteStatus(exec, fresh, "migrate the schema in memory");
    }
  }
  STORE_ASSIGN_OR_RETURN(const SchemaShape want, ReadSchemaShape(fresh));
  STORE_ASSIGN_OR_RETURN(const SchemaShape have, ReadSchemaShape(db_));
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
  STORE_ASSIGN_OR_RETURN(const auto rows, QueryText(db_, check));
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
  STORE_ASSIGN_OR_RETURN(
      Statement tables,
      Prepare("SELECT count(*), coalesce(sum(name = 'schema_meta'), 0) FROM sqlite_master"
              " WHERE type = 'table' AND name NOT LIKE 'sqlite_%'"));
  STORE_RETURN_IF_ERROR(tables.Step().status());
  const int64_t table_count = tables.Int(0);
  const bool has_meta = tables.Int(1) != 0;
  if (!has_meta) {
    if (table_count > 0) {
      return absl::FailedPreconditionError(
          "sqlite: the database has tables but no schema_meta: not a clpsweep store");
    }
    *created = true;
    STORE_RETURN_IF_ERROR(Exec(kSchemaSql));
  }
  int64_t found = 0;
  {
    STORE_ASSIGN_OR_RETURN(Statement version,
                           Prepare("SELECT value FROM schema_meta WHERE key = 'schema_version'"));
    STORE_ASSIGN_OR_RETURN(const bool row, version.Step());
    if (!row) return absl::FailedPreconditionError("sqlite: schema_meta has no schema_version");
    found = version.Int(0);
  }
  if (found < 1 || found > kSchemaVersion) {
    return absl::FailedPreconditionError(absl::StrCat("sqlite: the database has schema version ",
                                                      found, "; this build reads versions 1 to ",
                                                      kSchemaVersion));
  }
  for (int64_t v = found; v < kSchemaVersion; ++v) {
    if (absl::Status s = Exec(kMigrations[v - 1]); !s.ok()) {
      return absl::Status(s.code(), absl::StrCat("migrating the schema from version ", v, " to ",
                                                 v + 1, ": ", s.message()));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<int64_t> SqliteStore::Counter(const char* name) {
  STORE_ASSIGN_OR_RETURN(Statement s, Prepare("SELECT value FROM counters WHERE name = ?1"));
  s.BindText(1, name);
  STORE_ASSIGN_OR_RETURN(const bool row, s.Step());
  if (!row) return absl::DataLossError(absl::StrCat("counters: no '", name, "'"));
  return s.Int(0);
}

absl::Status SqliteStore::AddToCounter(const char* name, int64_t delta) {
  STORE_ASSIGN_OR_RETURN(Statement s,
                         Prepare("UPDATE counters SET value = value + ?2 WHERE name = ?1"));
  return s.BindText(1, name).BindInt(2, delta).Run();
}

absl::StatusOr<SweepInfo> SqliteStore::LoadSweepInfo(int64_t sweep_id) {
  SweepInfo info;
  info.id = sweep_id;
  bool cancelled = false;
  {
    STORE_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("SELECT name, cancelled, created_at, updated_at FROM sweeps WHERE id = ?1"));
    STORE_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
    if (!row) return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " not found"));
    info.name = s.Text(0);
    cancelled = s.Int(1) != 0;
    info.created_at = s.Real(2);
    info.updated_at = s.Real(3);
  }
  int64_t with_result = 0, failed = 0;
  {
    STORE_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("SELECT count(*), count(r.point_key), coalesce(sum(r.status = 'FAILED'), 0),"
                " coalesce(sum(sp.cached), 0), coalesce(sum(r.status = 'SINGULAR'), 0),"
                " coalesce(sum(r.status = 'DIVERGED'), 0), coalesce(sum(sp.unreachable <> ''), 0)"
                " FROM sweep_points sp LEFT JOIN results r ON r.point_key = sp.point_key"
                " WHERE sp.sweep_id = ?1"));
    STORE_RETURN_IF_ERROR(s.BindInt(1, sweep_id).Step().status());
    info.points_total = s.Int(0);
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
    STORE_ASSIGN_OR_RETURN(
        Statement s,
        // CROSS JOIN keeps SQLite from scanning the whole sweep for it.
        Prepare("SELECT count(*) FROM jobs j CROSS JOIN job_points jp ON jp.job_id = j.id"
                " CROSS JOIN sweep_points sp ON sp.sweep_id = j.sweep_id AND sp.idx = jp.idx"
                " CROSS JOIN results r ON r.point_key = sp.point_key"
                " WHERE j.sweep_id = ?1 AND j.state IN ('QUEUED', 'LEASED')"
                " AND r.status = 'FAILED'"));
    STORE_RETURN_IF_ERROR(s.BindInt(1, sweep_id).Step().status());
    failed_unsettled = s.Int(0);
  }
  int64_t failed_without_result = 0;
  {
    // Points whose job failed for good without a FAILED row for them (the
    // file could not take one): settled, as failed. Usually none.
    STORE_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("SELECT count(*) FROM jobs j CROSS JOIN job_points jp ON jp.job_id = j.id"
                " CROSS JOIN sweep_points sp ON sp.sweep_id = j.sweep_id AND sp.idx = jp.idx"
                " LEFT JOIN results r ON r.point_key = sp.point_key"
                " WHERE j.sweep_id = ?1 AND j.state = 'FAILED' AND r.point_key IS NULL"));
    STORE_RETURN_IF_ERROR(s.BindInt(1, sweep_id).Step().status());
    failed_without_result = s.Int(0);
  }
  // An unreachable point has no results row: it is done from the start.
  info.points_done =
      with_result - failed_unsettled + failed_without_result + info.points_unreachable;
  info.points_failed = failed - failed_unsettled + failed_without_result;
  bool any_leased = false;
  {
    STORE_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("SELECT count(*), coalesce(sum(state IN ('DONE', 'FAILED')), 0),"
                " coalesce(sum(state = 'CANCELLED'), 0), coalesce(sum(state = 'LEASED'), 0)"
                " FROM jobs WHERE sweep_id = ?1"));
    STORE_RETURN_IF_ERROR(s.BindInt(1, sweep_id).Step().status());
    info.jobs_total = s.Int(0);
    info.jobs_done = s.Int(1);
    info.jobs_cancelled = s.Int(2);
    any_leased = s.Int(3) > 0;
  }
  info.state =
      DeriveState(cancelled, info.points_total, info.points_done, info.points_failed, any_leased);
  return info;
}

absl::StatusOr<JobRow> SqliteStore::LoadJob(int64_t job_id) {
  STORE_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("SELECT sweep_id, state, attempts, lease_token, lease_expires_at, worker_id"
              " FROM jobs WHERE id = ?1"));
  STORE_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, job_id).Step());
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
  STORE_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("SELECT sp.idx, sp.robot, sp.resolver, sp.joints, sp.resolver_kind, sp.r, sp.rho,"
              " sp.w0, sp.point_key, r.status"
              " FROM job_points jp JOIN jobs j ON j.id = jp.job_id"
              " JOIN sweep_points sp ON sp.sweep_id = j.sweep_id AND sp.idx = jp.idx"
              " LEFT JOIN results r ON r.point_key = sp.point_key"
              " WHERE jp.job_id = ?1 ORDER BY jp.idx"));
  s.BindInt(1, job_id);
  std::vector<JobPoint> points;
  while (true) {
    STORE_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row) break;
    JobPoint point;
    STORE_ASSIGN_OR_RETURN(point.ref, ReadPointRef(s));
    point.has_result = !s.IsNull(9);
    point.has_final_result = point.has_result && s.Text(9) != "FAILED";
    points.push_back(std::move(point));
  }
  return points;
}

absl::Status SqliteStore::TouchSweep(int64_t sweep_id, double now) {
  STORE_ASSIGN_OR_RETURN(
      Statement s, Prepare("UPDATE sweeps SET updated_at = max(updated_at, ?2) WHERE id = ?1"));
  return s.BindInt(1, sweep_id).BindReal(2, now).Run();
}

absl::Status SqliteStore::SetJobState(int64_t job_id, absl::string_view state,
                                      absl::string_view error, double now) {
  STORE_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("UPDATE jobs SET state = ?2, last_error = ?3, updated_at = ?4 WHERE id = ?1"));
  return s.BindInt(1, job_id).BindText(2, state).BindText(3, error).BindReal(4, now).Run();
}

absl::StatusOr<bool> SqliteStore::StoreResult(const std::string& key,
                                              const engine::PointResult& result, double now) {
  std::optional<std::string> existing;
  {
    STORE_ASSIGN_OR_RETURN(Statement s, Prepare("SELECT status FROM results WHERE point_key = ?1"));
    STORE_ASSIGN_OR_RETURN(const bool row, s.BindText(1, key).Step());
    if (row) existing = s.Text(0);
  }
  if (existing) {
    if (*existing != "FAILED" || result.status == engine::PointStatus::kFailed) return false;
    STORE_ASSIGN_OR_RETURN(Statement joints,
                           Prepare("DELETE FROM result_joints WHERE point_key = ?1"));
    STORE_RETURN_IF_ERROR(joints.BindText(1, key).Run());
    STORE_ASSIGN_OR_RETURN(Statement lyapunov,
                           Prepare("DELETE FROM result_lyapunov WHERE point_key = ?1"));
    STORE_RETURN_IF_ERROR(lyapunov.BindText(1, key).Run());
    STORE_ASSIGN_OR_RETURN(Statement old, Prepare("DELETE FROM results WHERE point_key = ?1"));
    STORE_RETURN_IF_ERROR(old.BindText(1, key).Run());
  }
  {
    STORE_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("INSERT INTO results (point_key, status, error, stop_time, tracking_error_max,"
                " mu_min, mu_mean, mu_max, drift_norm, drift_cycles, lambda1, lambda2, dim_l,"
                " dim_l_reason, joints, computed_at, q0, transient_cycles, settled, regime,"
                " settle_step, dim_l_min, dim_l_max, dim_l_std, dim_l_blocks, settle_steps)"
                " VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16,"
                " ?17, ?18, ?19, ?20, ?21, ?22, ?23, ?24, ?25, ?26)"));
    s.BindText(1, key)
        .BindText(2, engine::PointStatusName(result.status))
        .BindText(3, result.error)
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
        .BindText(14, result.dim_l_reason)
        .BindInt(15, static_cast<int64_t>(result.joints.size()))
        .BindReal(16, now)
        .BindBlob(17, EncodeF64(result.q0))
        .BindInt(18, result.transient_cycles)
        .BindInt(19, result.settled)
        .BindText(20, engine::RegimeName(result.regime))
        .BindOptReal(21, result.settle_step)
        .BindBlob(26, EncodeF64(result.settle_steps));
    if (result.dim_l_blocks) {
      s.BindReal(22, result.dim_l_blocks->min)
          .BindReal(23, result.dim_l_blocks->max)
          .BindReal(24, result.dim_l_blocks->std)
          .BindBlob(25, EncodeF64(result.dim_l_blocks->values));
    }
    STORE_RETURN_IF_ERROR(s.Run());
  }
  for (size_t i = 0; i < result.joints.size(); ++i) {
    const engine::JointMetrics& j = result.joints[i];
    STORE_ASSIGN_OR_RETURN(
        Statement s,
        Prepare("INSERT INTO result_joints (point_key, joint, drift, dc, dim_c, dim_c_r2,"
                " has_spectrum, spectrum_dc, has_phase_plane, has_response, fit_k, fit_a, fit_b,"
                " fit_alpha, fit_rms_db, fit_error, box_j, box_eps, box_counts, spectrum_ratio,"
                " spectrum_magnitude, phase_q, phase_qd, response_w, response_re, response_im,"
                " response_bins, dim_c_stderr) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10,"
                " ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19, ?20, ?21, ?22, ?23, ?24, ?25, ?26,"
                " ?27, ?28)"));
    s.BindText(1, key)
        .BindInt(2, static_cast<int64_t>(i))
        .BindReal(3, j.drift)
        .BindReal(4, j.dc)
        .BindInt(7, j.spectrum.has_value())
        .BindInt(9, j.phase_plane.has_value())
        .BindInt(10, j.response.has_value());
    if (j.dim_c) {
      std::vector<int64_t> level, count;
      std::vector<double> eps;
      for (const engine::BoxCount& c : j.dim_c->counts) {
        level.push_back(c.j);
        eps.push_back(c.eps);
        count.push_back(c.count);
      }
      s.BindReal(5, j.dim_c->dim)
          .BindReal(6, j.dim_c->r2)
          .BindOptReal(28, j.dim_c->stderr_dim)
          .BindBlob(17, EncodeI64<int64_t>(level))
          .BindBlob(18, EncodeF64(eps))
          .BindBlob(19, EncodeI64<int64_t>(count));
    }
    if (j.spectrum) {
      s.BindReal(8, j.spectrum->dc)
          .BindBlob(20, EncodeF64(j.spectrum->ratio))
          .BindBlob(21, EncodeF64(j.spectrum->magnitude));
    }
    if (j.phase_plane) {
      s.BindBlob(22, EncodeF64(j.phase_plane->q)).BindBlob(23, EncodeF64(j.phase_plane->qd));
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
      std::vector<double> w, re, im;
      std::vector<int64_t> bins;
      for (const engine::ResponseBand& band : response.bands) {
        w.push_back(band.w);
        re.push_back(band.g.real());
        im.push_back(band.g.imag());
        bins.push_back(band.bins);
      }
      s.BindText(16, response.fit_error)
          .BindBlob(24, EncodeF64(w))
          .BindBlob(25, EncodeF64(re))
          .BindBlob(26, EncodeF64(im))
          .BindBlob(27, EncodeI64<int64_t>(bins));
    }
    STORE_RETURN_IF_ERROR(s.Run());
  }
  if (result.lyapunov) STORE_RETURN_IF_ERROR(StoreLyapunov(key, *result.lyapunov));
  // Every sweep holding the key has changed.
  STORE_ASSIGN_OR_RETURN(
      Statement touch,
      Prepare("UPDATE sweeps SET updated_at = max(updated_at, ?2)"
              " WHERE id IN (SELECT sweep_id FROM sweep_points WHERE point_key = ?1)"));
  STORE_RETURN_IF_ERROR(touch.BindText(1, key).BindReal(2, now).Run());
  return true;
}

absl::Status SqliteStore::FailJobForGood(int64_t job_id, int64_t sweep_id, const std::string& error,
                                         double now) {
  STORE_ASSIGN_OR_RETURN(std::vector<JobPoint> points, LoadJobPoints(job_id));
  const engine::PointResult failed = FailedResult(error);
  STORE_RETURN_IF_ERROR(Exec("SAVEPOINT failed_results"));
  absl::Status stored;
  for (const JobPoint& point : points) {
    if (point.has_result) continue;
    stored = StoreResult(point.ref.key, failed, now).status();
    if (!stored.ok()) break;
  }
  std::string job_error = error;
  if (stored.ok()) {
    STORE_RETURN_IF_ERROR(Exec("RELEASE failed_results"));
  } else if ((absl::IsDataLoss(stored) || absl::IsInternal(stored)) &&
             sqlite3_get_autocommit(db_) == 0) {
    // The file cannot hold these rows (a corrupt page, a broken constraint)
    // and never will: the job fails all the same, its points count as
    // failed without a row (LoadSweepInfo), and nothing else is held up.
    // Anything else (a full disk) fails the whole call, to be retried.
    STORE_RETURN_IF_ERROR(Exec("ROLLBACK TO failed_results"));
    STORE_RETURN_IF_ERROR(Exec("RELEASE failed_results"));
    job_error =
        absl::StrCat(error, "; its points' FAILED results could not be stored: ", stored.message());
  } else {
    return stored;
  }
  STORE_RETURN_IF_ERROR(SetJobState(job_id, "FAILED", job_error, now));
  return TouchSweep(sweep_id, now);
}

absl::Status SqliteStore::ExpireLeases(double now) {
  struct Expired {
    int64_t job_id, sweep_id, attempts;
  };
  std::vector<Expired> expired;
  {
    STORE_ASSIGN_OR_RETURN(
        Statement s, Prepare("SELECT id, sweep_id, attempts FROM jobs"
                             " WHERE state = 'LEASED' AND lease_expires_at <= ?1 ORDER BY id"));
    s.BindReal(1, now);
    while (true) {
      STORE_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) break;
      expired.push_back({s.Int(0), s.Int(1), s.Int(2)});
    }
  }
  if (expired.empty()) return absl::OkStatus();
  STORE_RETURN_IF_ERROR(AddToCounter("leases_expired", static_cast<int64_t>(expired.size())));
  for (const Expired& job : expired) {
    if (job.attempts >= options_.max_attempts) {
      STORE_RETURN_IF_ERROR(FailJobForGood(
          job.job_id, job.sweep_id,
          absl::StrCat("lease expired ", job.attempts, " times (worker lost?)"), now));
    } else {
      STORE_RETURN_IF_ERROR(SetJobState(job.job_id, "QUEUED", "lease expired", now));
      STORE_RETURN_IF_ERROR(TouchSweep(job.sweep_id, now));
    }
  }
  return absl::OkStatus();
}

absl::Status SqliteStore::StoreLyapunov(const std::string& key,
                                        const engine::LyapunovResult& lyapunov) {
  const engine::LyapunovSpectrum& l = lyapunov.spectrum;
  STORE_ASSIGN_OR_RETURN(
      Statement s,
      Prepare("INSERT INTO result_lyapunov (point_key, kaplan_yorke, step_seconds,"
              " steps_per_cycle, exponents, block_std, convergence_steps, convergence)"
              " VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)"));
  return s.BindText(1, key)
      .BindReal(2, l.kaplan_yorke)
      .BindReal(3, lyapunov.step_seconds)
      .BindReal(4, lyapunov.steps_per_cycle)
      .BindBlob(5, EncodeF64(l.exponents))
      .BindBlob(6, EncodeF64(l.block_std))
      .BindBlob(7, EncodeI64<int64_t>(l.convergence_steps))
      .BindBlob(8, EncodeF64(l.convergence))
      .Run();
}

absl::StatusOr<std::optional<engine::LyapunovResult>> SqliteStore::LoadLyapunov(
    const std::string& key, size_t joints, bool with_arrays) {
  STORE_ASSIGN_OR_RETURN(
      Statement s,
      Prepare(with_arrays ? "SELECT kaplan_yorke, step_seconds, steps_per_cycle, exponents,"
                            " block_std, convergence_steps, convergence"
                            " FROM result_lyapunov WHERE point_key = ?1"
                          : "SELECT kaplan_yorke, step_seconds, steps_per_cycle, exponents,"
                            " block_std FROM result_lyapunov WHERE point_key = ?1"));
  STORE_ASSIGN_OR_RETURN(const bool row, s.BindText(1, key).Step());
  if (!row) return std::nullopt;
  engine::LyapunovResult out;
  engine::LyapunovSpectrum& l = out.spectrum;
  l.kaplan_yorke = s.Real(0);
  out.step_seconds = s.Real(1);
  out.steps_per_cycle = s.Real(2);
  STORE_ASSIGN_OR_RETURN(l.exponents, DecodeF64(s.Bytes(3), "result_lyapunov.exponents"));
  STORE_ASSIGN_OR_RETURN(l.block_std, DecodeF64(s.Bytes(4), "result_lyapunov.block_std"));
  if (l.exponents.size() != joints || l.block_std.size() != joints) {
    return absl::DataLossError(absl::StrCat("result_lyapunov for ", key, ": ", l.exponents.size(),
                                            " exponents and ", l.block_std.size(),
                                            " spreads for ", joints, " joints"));
  }
  if (with_arrays) {
    STORE_ASSIGN_OR_RETURN(l.convergence_steps,
                           DecodeI64(s.Bytes(5), "result_lyapunov.convergence_steps"));
    STORE_ASSIGN_OR_RETURN(l.convergence, DecodeF64(s.Bytes(6), "result_lyapunov.convergence"));
    if (l.convergence.size() != joints * l.convergence_steps.size()) {
      return absl::DataLossError(absl::StrCat("result_lyapunov for ", key, ": ",
                                              l.convergence.size(), " convergence values for ",
                                              l.convergence_steps.size(), " steps of ", joints));
    }
  }
  return out;
}

absl::StatusOr<std::vector<engine::JointMetrics>> SqliteStore::LoadJoints(const std::string& key,
                                                                          int64_t count,
                                                                          bool with_arrays) {
  STORE_ASSIGN_OR_RETURN(Statement s,
                         Prepare(with_arrays ? kSelectJointsWithArrays : kSelectJointsScalars));
  s.BindText(1, key);
  std::vector<engine::JointMetrics> joints;
  while (true) {
    STORE_ASSIGN_OR_RETURN(const bool row, s.Step());
    if (!row) break;
    if (s.Int(0) != static_cast<int64_t>(joints.size())) {
      return absl::DataLossError(absl::StrCat("result_joints for ", key, ": joint ", s.Int(0),
                                              " where ", joints.size(), " was expected"));
    }
    STORE_ASSIGN_OR_RETURN(engine::JointMetrics joint, ReadJoint(s, with_arrays));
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
  STORE_ASSIGN_OR_RETURN(point.ref, ReadPointRef(s));
  const int c = kResultColumn;
  if (!s.Text(kUnreachableColumn).empty()) {  // a hole: no job, no results row
    engine::PointResult hole;
    hole.status = engine::PointStatus::kUnreachable;
    hole.error = s.Text(kUnreachableColumn);
    point.result = std::move(hole);
    return point;
  }
  if (s.IsNull(c)) return point;
  engine::PointResult r;
  STORE_ASSIGN_OR_RETURN(r.status, ParsePointStatus(s.Text(c)));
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
  const int64_t joints = s.Int(c + 13);
  STORE_ASSIGN_OR_RETURN(r.q0, DecodeF64(s.Bytes(c + 14), "results.q0"));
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
    STORE_ASSIGN_OR_RETURN(blocks.values, DecodeF64(s.Bytes(c + 22), "results.dim_l_blocks"));
    r.dim_l_blocks = std::move(blocks);
  }
  if (with_arrays) {
    STORE_ASSIGN_OR_RETURN(r.settle_steps, DecodeF64(s.Bytes(c + 23), "results.settle_steps"));
  }
  STORE_ASSIGN_OR_RETURN(r.joints, LoadJoints(point.ref.key, joints, with_arrays));
  STORE_ASSIGN_OR_RETURN(r.lyapunov,
                         LoadLyapunov(point.ref.key, static_cast<size_t>(joints), with_arrays));
  point.result = std::move(r);
  return point;
}

// --- Store methods --------------------------------------------------------

absl::Status SqliteStore::InsertPoints(int64_t sweep_id,
                                       const std::vector<const engine::SweepPoint*>& points,
                                       int points_per_job, double now) {
  std::vector<int64_t> to_run;  // indexes, ascending
  for (const engine::SweepPoint* p : points) {
    bool cached = false;
    if (p->unreachable.empty()) {
      STORE_ASSIGN_OR_RETURN(
          Statement s,
          Prepare("SELECT 1 FROM results WHERE point_key = ?1 AND status <> 'FAILED'"));
      STORE_ASSIGN_OR_RETURN(cached, s.BindText(1, p->key).Step());
    }
    STORE_ASSIGN_OR_RETURN(
        Statement s, Prepare("INSERT INTO sweep_points (sweep_id, idx, robot, resolver, joints,"
                             " resolver_kind, r, rho, w0, point_key, cached, unreachable)"
                             " VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)"));
    s.BindInt(1, sweep_id)
        .BindInt(2, p->index)
        .BindInt(3, p->robot)
        .BindInt(4, p->resolver)
        .BindInt(5, p->spec.arm.joints())
        .BindText(6, engine::ResolverName(p->spec.resolver.kind))
        .BindReal(7, p->r)
        .BindReal(8, p->rho)
        .BindReal(9, p->w0)
        .BindText(10, p->key)
        .BindInt(11, cached)
        .BindText(12, p->unreachable);
    STORE_RETURN_IF_ERROR(s.Run());
    if (!cached && p->unreachable.empty()) to_run.push_back(p->index);
  }
  for (size_t first = 0; first < to_run.size(); first += points_per_job) {
    int64_t job_id = 0;
    {
      STORE_ASSIGN_OR_RETURN(Statement s,
                             Prepare("INSERT INTO jobs (sweep_id, state, created_at, updated_at)"
                                     " VALUES (?1, 'QUEUED', ?2, ?2)"));
      STORE_RETURN_IF_ERROR(s.BindInt(1, sweep_id).BindReal(2, now).Run());
      job_id = sqlite3_last_insert_rowid(db_);
    }
    const size_t last = std::min(to_run.size(), first + points_per_job);
    for (size_t i = first; i < last; ++i) {
      STORE_ASSIGN_OR_RETURN(Statement s,
                             Prepare("INSERT INTO job_points (job_id, idx) VALUES (?1, ?2)"));
      STORE_RETURN_IF_ERROR(s.BindInt(1, job_id).BindInt(2, to_run[i]).Run());
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<SweepInfo> SqliteStore::CreateSweep(const NewSweep& sweep, double now) {
  STORE_RETURN_IF_ERROR(CheckNow(now));
  if (sweep.points.empty()) return absl::InvalidArgumentError("a sweep needs at least one point");
  if (sweep.points_per_job < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("points_per_job is ", sweep.points_per_job, "; it must be >= 1"));
  }
  std::vector<const engine::SweepPoint*> points;
  points.reserve(sweep.points.size());
  for (const engine::SweepPoint& p : sweep.points) {
    if (p.key.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("point ", p.index, " has no key"));
    }
    if (!IsFinite(p.r) || !IsFinite(p.rho) || !IsFinite(p.w0)) {
      return absl::InvalidArgumentError(
          absl::StrCat("point ", p.index, ": r, rho or w0 not finite"));
    }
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
    int64_t sweep_id = 0;
    {
      STORE_ASSIGN_OR_RETURN(
          Statement s,
          Prepare("INSERT INTO sweeps (name, spec, points_per_job, cancelled, created_at,"
                  " updated_at) VALUES (?1, ?2, ?3, 0, ?4, ?4)"));
      s.BindText(1, sweep.name)
          .BindBlob(2, sweep.spec)
          .BindInt(3, sweep.points_per_job)
          .BindReal(4, now);
      STORE_RETURN_IF_ERROR(s.Run());
      sweep_id = sqlite3_last_insert_rowid(db_);
    }
    STORE_RETURN_IF_ERROR(InsertPoints(sweep_id, points, sweep.points_per_job, now));
    return LoadSweepInfo(sweep_id);
  });
}

absl::StatusOr<SweepInfo> SqliteStore::AddPoints(int64_t sweep_id,
                                                 const std::vector<engine::SweepPoint>& points,
                                                 double now) {
  STORE_RETURN_IF_ERROR(CheckNow(now));
  std::vector<const engine::SweepPoint*> sorted;
  for (const engine::SweepPoint& p : points) {
    if (p.key.empty()) {
      return absl::InvalidArgumentError(absl::StrCat("point ", p.index, " has no key"));
    }
    if (!IsFinite(p.r) || !IsFinite(p.rho) || !IsFinite(p.w0)) {
      return absl::InvalidArgumentError(
          absl::StrCat("point ", p.index, ": r, rho or w0 not finite"));
    }
    sorted.push_back(&p);
  }
  std::sort(
      sorted.begin(), sorted.end(),
      [](const engine::SweepPoint* a, const engine::SweepPoint* b) { return a->index < b->index; });
  return Write([&]() -> absl::StatusOr<SweepInfo> {
    int points_per_job = 1;
    {
      STORE_ASSIGN_OR_RETURN(Statement s,
                             Prepare("SELECT points_per_job, cancelled FROM sweeps WHERE id = ?1"));
      STORE_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
      if (!row) return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " not found"));
      if (s.Int(1) != 0) {
        return absl::FailedPreconditionError(
            absl::StrCat("sweep ", sweep_id, " is cancelled; no points can be added"));
      }
      points_per_job = static_cast<int>(s.Int(0));
    }
    // Points the sweep already holds (same key) are not added twice, and
    // new indexes must follow the existing ones.
    std::vector<const engine::SweepPoint*> fresh;
    for (const engine::SweepPoint* p : sorted) {
      STORE_ASSIGN_OR_RETURN(
          Statement s,
          Prepare(
              "SELECT 1 FROM sweep_points WHERE sweep_id = ?1 AND (point_key = ?2 OR idx = ?3)"));
      STORE_ASSIGN_OR_RETURN(
          const bool exists,
          s.BindInt(1, sweep_id).BindText(2, p->key).BindInt(3, p->index).Step());
      if (!exists) fresh.push_back(p);
    }
    if (!fresh.empty()) {
      STORE_RETURN_IF_ERROR(InsertPoints(sweep_id, fresh, points_per_job, now));
      STORE_ASSIGN_OR_RETURN(
          Statement s, Prepare("UPDATE sweeps SET updated_at = max(updated_at, ?2) WHERE id = ?1"));
      STORE_RETURN_IF_ERROR(s.BindInt(1, sweep_id).BindReal(2, now).Run());
    }
    return LoadSweepInfo(sweep_id);
  });
}

absl::StatusOr<SweepInfo> SqliteStore::GetSweep(int64_t sweep_id) {
  if (!readers_.empty()) return OnReader([&](SqliteStore* r) { return r->GetSweep(sweep_id); });
  std::lock_guard<std::mutex> lock(mu_);
  return Transact(false, [&] { return LoadSweepInfo(sweep_id); });
}

absl::StatusOr<std::string> SqliteStore::GetSweepSpec(int64_t sweep_id) {
  if (!readers_.empty()) return OnReader([&](SqliteStore* r) { return r->GetSweepSpec(sweep_id); });
  std::lock_guard<std::mutex> lock(mu_);
  return Transact(false, [&] { return GetSpecLocked(sweep_id); });
}

absl::Status SqliteStore::CheckSweepExists(int64_t sweep_id) {
  STORE_ASSIGN_OR_RETURN(Statement s, Prepare("SELECT 1 FROM sweeps WHERE id = ?1"));
  STORE_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
  if (!row) return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " not found"));
  return absl::OkStatus();
}

absl::StatusOr<std::string> SqliteStore::GetSpecLocked(int64_t sweep_id) {
  STORE_ASSIGN_OR_RETURN(Statement s, Prepare("SELECT spec FROM sweeps WHERE id = ?1"));
  STORE_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).Step());
  if (!row) return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " not found"));
  return std::string(s.Bytes(0));
}

absl::StatusOr<std::vector<SweepInfo>> SqliteStore::ListSweeps(int limit) {
  if (!readers_.empty()) return OnReader([&](SqliteStore* r) { return r->ListSweeps(limit); });
  std::lock_guard<std::mutex> lock(mu_);
  return Transact(false, [&]() -> absl::StatusOr<std::vector<SweepInfo>> {
    std::vector<int64_t> ids;
    {
      STORE_ASSIGN_OR_RETURN(Statement s,
                             Prepare("SELECT id FROM sweeps ORDER BY id DESC LIMIT ?1"));
      s.BindInt(1, std::max(limit, 0));
      while (true) {
        STORE_ASSIGN_OR_RETURN(const bool row, s.Step());
        if (!row) break;
        ids.push_back(s.Int(0));
      }
    }
    std::vector<SweepInfo> sweeps;
    sweeps.reserve(ids.size());
    for (int64_t id : ids) {
      STORE_ASSIGN_OR_RETURN(SweepInfo info, LoadSweepInfo(id));
      sweeps.push_back(std::move(info));
    }
    return sweeps;
  });
}

absl::StatusOr<SweepInfo> SqliteStore::CancelSweep(int64_t sweep_id, double now) {
  STORE_RETURN_IF_ERROR(CheckNow(now));
  return Write([&]() -> absl::StatusOr<SweepInfo> {
    STORE_ASSIGN_OR_RETURN(SweepInfo info, LoadSweepInfo(sweep_id));
    if (info.state == SweepState::kDone || info.state == SweepState::kFailed ||
        info.state == SweepState::kCancelled) {
      return info;
    }
    {
      STORE_ASSIGN_OR_RETURN(
          Statement s, Prepare("UPDATE sweeps SET cancelled = 1, updated_at = max(updated_at, ?2)"
                               " WHERE id = ?1"));
      STORE_RETURN_IF_ERROR(s.BindInt(1, sweep_id).BindReal(2, now).Run());
    }
    {
      STORE_ASSIGN_OR_RETURN(Statement s,
                             Prepare("UPDATE jobs SET state = 'CANCELLED', updated_at = ?2"
                                     " WHERE sweep_id = ?1 AND state IN ('QUEUED', 'LEASED')"));
      STORE_RETURN_IF_ERROR(s.BindInt(1, sweep_id).BindReal(2, now).Run());
    }
    return LoadSweepInfo(sweep_id);
  });
}

absl::StatusOr<std::vector<LeasedJob>> SqliteStore::LeaseJobs(const std::string& worker_id,
                                                              int max_jobs, int max_points,
                                                              double now, double ttl) {
  STORE_RETURN_IF_ERROR(CheckNow(now));
  if (!(IsFinite(ttl) && ttl > 0)) return absl::InvalidArgumentError("ttl must be finite and > 0");
  return Write([&]() -> absl::StatusOr<std::vector<LeasedJob>> {
    STORE_RETURN_IF_ERROR(ExpireLeases(now));
    std::vector<LeasedJob> leased;
    std::map<int64_t, std::string> specs;  // by sweep id
    int64_t points_leased = 0;
    bool full = false;
    while (!full && static_cast<int>(leased.size()) < max_jobs) {
      std::vector<std::pair<int64_t, int64_t>> candidates;  // job id, sweep id
      {
        STORE_ASSIGN_OR_RETURN(Statement s,
                               Prepare("SELECT id, sweep_id FROM jobs WHERE state = 'QUEUED'"
                                       " ORDER BY sweep_id, id LIMIT ?1"));
        s.BindInt(1, std::min(max_jobs - static_cast<int>(leased.size()), 256));
        while (true) {
          STORE_ASSIGN_OR_RETURN(const bool row, s.Step());
          if (!row) break;
          candidates.push_back({s.Int(0), s.Int(1)});
        }
      }
      if (candidates.empty()) break;
      for (const auto& [job_id, sweep_id] : candidates) {
        STORE_ASSIGN_OR_RETURN(std::vector<JobPoint> points, LoadJobPoints(job_id));
        // Another sweep's jobs may have stored every point of this one since
        // it was queued: there is nothing left to run.
        if (std::all_of(points.begin(), points.end(),
                        [](const JobPoint& p) { return p.has_final_result; })) {
          STORE_RETURN_IF_ERROR(SetJobState(job_id, "DONE", "", now));
          STORE_RETURN_IF_ERROR(TouchSweep(sweep_id, now));
          continue;
        }
        const int64_t n = static_cast<int64_t>(points.size());
        if (max_points > 0 && !leased.empty() && points_leased + n > max_points) {
          full = true;
          break;
        }
        STORE_ASSIGN_OR_RETURN(const int64_t token, Counter("next_lease_token"));
        STORE_RETURN_IF_ERROR(AddToCounter("next_lease_token", 1));
        {
          STORE_ASSIGN_OR_RETURN(
              Statement s,
              Prepare("UPDATE jobs SET state = 'LEASED', attempts = attempts + 1,"
                      " lease_token = ?2, worker_id = ?3, lease_expires_at = ?4, updated_at = ?5"
                      " WHERE id = ?1 RETURNING attempts"));
          s.BindInt(1, job_id)
              .BindInt(2, token)
              .BindText(3, worker_id)
              .BindReal(4, now + ttl)
              .BindReal(5, now);
          STORE_ASSIGN_OR_RETURN(const bool row, s.Step());
          if (!row) return absl::InternalError("lease: job vanished");
          LeasedJob job;
          job.job_id = job_id;
          job.lease_token = token;
          job.worker_id = worker_id;
          job.sweep_id = sweep_id;
          job.attempt = static_cast<int>(s.Int(0));
          for (JobPoint& p : points) job.points.push_back(std::move(p.ref));
          leased.push_back(std::move(job));
          STORE_RETURN_IF_ERROR(s.Step().status());  // finish the statement
        }
        STORE_RETURN_IF_ERROR(TouchSweep(sweep_id, now));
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
    return leased;
  });
}

absl::StatusOr<std::vector<JobLease>> SqliteStore::Heartbeat(const std::string& worker_id,
                                                             const std::vector<JobLease>& leases,
                                                             double now, double ttl) {
  STORE_RETURN_IF_ERROR(CheckNow(now));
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
      STORE_ASSIGN_OR_RETURN(Statement s,
                             Prepare("UPDATE jobs SET lease_expires_at = ?2 WHERE id = ?1"));
      STORE_RETURN_IF_ERROR(s.BindInt(1, lease.job_id).BindReal(2, now + ttl).Run());
    }
    return not_current;
  });
}

absl::Status SqliteStore::CompleteJob(int64_t job_id, int64_t lease_token,
                                      const std::string& worker_id,
                                      const std::vector<KeyedResult>& results, double now) {
  STORE_RETURN_IF_ERROR(CheckNow(now));
  return Write([&]() -> absl::Status {
    STORE_ASSIGN_OR_RETURN(const JobRow job, LoadJob(job_id));
    // A retry of the completion that finished the job (its reply was lost,
    // or the call timed out after it landed): acknowledged, nothing changes.
    if (job.state == "DONE" && job.lease_token == lease_token && job.worker_id == worker_id) {
      return absl::OkStatus();
    }
    STORE_RETURN_IF_ERROR(CheckLease(job_id, job, lease_token, worker_id, now));
    STORE_ASSIGN_OR_RETURN(const std::vector<JobPoint> points, LoadJobPoints(job_id));
    std::set<std::string> keys;
    for (const JobPoint& p : points) keys.insert(p.ref.key);
    std::set<std::string> covered;
    for (const KeyedResult& r : results) {
      if (keys.count(r.key) == 0) {
        return absl::InvalidArgumentError(
            absl::StrCat("job ", job_id, ": result for point ", r.key, ", not one of the job's"));
      }
      STORE_RETURN_IF_ERROR(ValidateResult(r.key, r.result));
      if (!covered.insert(r.key).second) {
        return absl::InvalidArgumentError(
            absl::StrCat("job ", job_id, ": two results for point ", r.key));
      }
    }
    for (const std::string& key : keys) {
      if (covered.count(key) == 0) {
        return absl::InvalidArgumentError(
            absl::StrCat("job ", job_id, ": no result for point ", key));
      }
    }
    for (const KeyedResult& r : results) {
      STORE_RETURN_IF_ERROR(StoreResult(r.key, r.result, now).status());
    }
    STORE_RETURN_IF_ERROR(SetJobState(job_id, "DONE", "", now));
    return TouchSweep(job.sweep_id, now);
  });
}

absl::Status SqliteStore::FailJob(int64_t job_id, int64_t lease_token, const std::string& worker_id,
                                  const std::string& error, bool release, double now) {
  STORE_RETURN_IF_ERROR(CheckNow(now));
  return Write([&]() -> absl::Status {
    STORE_ASSIGN_OR_RETURN(const JobRow job, LoadJob(job_id));
    STORE_RETURN_IF_ERROR(CheckLease(job_id, job, lease_token, worker_id, now));
    if (!release && job.attempts >= options_.max_attempts) {
      return FailJobForGood(job_id, job.sweep_id, error, now);
    }
    if (release) {
      // The lease took an attempt; an unrun job gives it back.
      STORE_ASSIGN_OR_RETURN(
          Statement s, Prepare("UPDATE jobs SET attempts = max(attempts - 1, 0) WHERE id = ?1"));
      STORE_RETURN_IF_ERROR(s.BindInt(1, job_id).Run());
    }
    STORE_RETURN_IF_ERROR(SetJobState(job_id, "QUEUED", error, now));
    return TouchSweep(job.sweep_id, now);
  });
}

absl::StatusOr<LeasedJob> SqliteStore::GetJob(int64_t job_id) {
  if (!readers_.empty()) return OnReader([&](SqliteStore* r) { return r->GetJob(job_id); });
  std::lock_guard<std::mutex> lock(mu_);
  return Transact(false, [&]() -> absl::StatusOr<LeasedJob> {
    STORE_ASSIGN_OR_RETURN(const JobRow row, LoadJob(job_id));
    LeasedJob job;
    job.job_id = job_id;
    job.lease_token = row.lease_token.value_or(0);
    job.worker_id = row.worker_id;
    job.sweep_id = row.sweep_id;
    job.attempt = static_cast<int>(row.attempts);
    STORE_ASSIGN_OR_RETURN(std::vector<JobPoint> points, LoadJobPoints(job_id));
    for (JobPoint& p : points) job.points.push_back(std::move(p.ref));
    STORE_ASSIGN_OR_RETURN(job.spec, GetSpecLocked(row.sweep_id));
    return job;
  });
}

absl::StatusOr<std::vector<StoredPoint>> SqliteStore::GetSweepPoints(int64_t sweep_id,
                                                                     bool with_arrays) {
  if (!readers_.empty())
    return OnReader([&](SqliteStore* r) { return r->GetSweepPoints(sweep_id, with_arrays); });
  std::lock_guard<std::mutex> lock(mu_);
  return Transact(false, [&]() -> absl::StatusOr<std::vector<StoredPoint>> {
    STORE_RETURN_IF_ERROR(CheckSweepExists(sweep_id));
    STORE_ASSIGN_OR_RETURN(Statement s, Prepare(kSelectSweepPoints));
    s.BindInt(1, sweep_id);
    std::vector<StoredPoint> points;
    while (true) {
      STORE_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) break;
      STORE_ASSIGN_OR_RETURN(StoredPoint point, ReadStoredPoint(s, with_arrays));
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
  std::lock_guard<std::mutex> lock(mu_);
  return Transact(false, [&]() -> absl::StatusOr<std::vector<StoredPoint>> {
    STORE_RETURN_IF_ERROR(CheckSweepExists(sweep_id));
    STORE_ASSIGN_OR_RETURN(Statement s, Prepare(kSelectSweepPointsPage));
    s.BindInt(1, sweep_id).BindInt(2, after_index).BindInt(3, std::max(max_points, 1));
    std::vector<StoredPoint> points;
    int64_t bytes = 0;
    while (bytes < max_bytes) {
      STORE_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) break;
      STORE_ASSIGN_OR_RETURN(StoredPoint point, ReadStoredPoint(s, /*with_arrays=*/true));
      bytes += point.result ? ArrayBytes(*point.result) : 0;
      points.push_back(std::move(point));
    }
    return points;
  });
}

absl::StatusOr<StoredPoint> SqliteStore::GetPoint(int64_t sweep_id, int64_t index) {
  if (!readers_.empty())
    return OnReader([&](SqliteStore* r) { return r->GetPoint(sweep_id, index); });
  std::lock_guard<std::mutex> lock(mu_);
  return Transact(false, [&]() -> absl::StatusOr<StoredPoint> {
    STORE_RETURN_IF_ERROR(CheckSweepExists(sweep_id));
    STORE_ASSIGN_OR_RETURN(Statement s, Prepare(kSelectSweepPoint));
    STORE_ASSIGN_OR_RETURN(const bool row, s.BindInt(1, sweep_id).BindInt(2, index).Step());
    if (!row) {
      return absl::NotFoundError(absl::StrCat("sweep ", sweep_id, " has no point ", index));
    }
    return ReadStoredPoint(s, /*with_arrays=*/true);
  });
}

absl::StatusOr<StoreStats> SqliteStore::Stats() {
  if (!readers_.empty()) return OnReader([&](SqliteStore* r) { return r->Stats(); });
  std::lock_guard<std::mutex> lock(mu_);
  return Transact(false, [&]() -> absl::StatusOr<StoreStats> {
    StoreStats stats;
    {
      STORE_ASSIGN_OR_RETURN(Statement s,
                             Prepare("SELECT state, count(*) FROM jobs GROUP BY state"));
      while (true) {
        STORE_ASSIGN_OR_RETURN(const bool row, s.Step());
        if (!row) break;
        const std::string state = s.Text(0);
        const int64_t n = s.Int(1);
        if (state == "QUEUED") stats.jobs_queued = n;
        if (state == "LEASED") stats.jobs_leased = n;
        if (state == "DONE") stats.jobs_done = n;
        if (state == "FAILED") stats.jobs_failed = n;
      }
    }
    STORE_ASSIGN_OR_RETURN(stats.leases_expired, Counter("leases_expired"));
    {
      STORE_ASSIGN_OR_RETURN(Statement s, Prepare("SELECT count(*) FROM results"));
      STORE_RETURN_IF_ERROR(s.Step().status());
      stats.results = s.Int(0);
    }
    return stats;
  });
}

}  // namespace

absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStore(const std::string& path,
                                                       const StoreOptions& options) {
  if (options.max_attempts < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_attempts is ", options.max_attempts, "; it must be >= 1"));
  }
  if (options.read_connections < 0) {
    return absl::InvalidArgumentError("read_connections must be >= 0");
  }
  const bool in_memory = path == ":memory:";
  // One coordinator per file: the first holds an exclusive flock(2) on it
  // for as long as its store is open (the kernel drops it when the process
  // dies, kill -9 included). Readers are not affected: SQLite's own locks
  // are POSIX record locks, which flock does not touch.
  int lock_fd = -1;
  if (!in_memory) {
    lock_fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (lock_fd < 0) return absl::ErrnoToStatus(errno, absl::StrCat("sqlite: open ", path));
    if (::flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
      const int error = errno;
      ::close(lock_fd);
      if (error == EWOULDBLOCK) {
        return absl::FailedPreconditionError(
            absl::StrCat("sqlite: the database ", path,
                         " is in use by another coordinator (or clpsweep run); one file serves one"
                         " coordinator at a time"));
      }
      return absl::ErrnoToStatus(error, absl::StrCat("sqlite: lock ", path));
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
  if (!in_memory) STORE_RETURN_IF_ERROR(store->OpenReaders(path));
  return store;
}

absl::StatusOr<std::unique_ptr<Store>> OpenSqliteStoreReadOnly(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    if (errno == ENOENT) {
      return absl::NotFoundError(absl::StrCat(
          "database ", path, ": no such file (`clpsweep run` makes one in its --out folder)"));
    }
    return absl::ErrnoToStatus(errno, absl::StrCat("database ", path));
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
