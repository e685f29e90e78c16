// The store's layer over SQLite's C API: how SQLite's result codes become
// canonical status codes, a prepared statement borrowed for one use, and a
// connection that caches its statements. Nothing here knows the schema.
// Used by the store (sqlite_store.cc) and its pieces; not thread-safe: a
// connection and its statements are used by one thread at a time.
#ifndef CLPSWEEP_SERVER_SQLITE_DB_H_
#define CLPSWEEP_SERVER_SQLITE_DB_H_

#include <sqlite3.h>

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/status_macros.h"
#include "server/group_commit.h"

namespace clpsweep::server {

// The one place SQLite's result codes become canonical codes: busy, locked,
// I/O, full, read-only and permission errors are UNAVAILABLE (a retry or the
// operator may fix them), a corrupt file or not a database DATA_LOSS, and
// anything else INTERNAL. The message names `context` and SQLite's reason.
absl::Status SqliteStatus(int rc, sqlite3* db, absl::string_view context);

// Rows of a query on `db`, each cell as text (NULL as "NULL"), with ?1
// bound to `arg` when it is not empty. For the schema checks, not for data.
absl::StatusOr<std::vector<std::vector<std::string>>> QueryText(sqlite3* db, const char* sql,
                                                                absl::string_view arg = "");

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
  // As BindText and BindBlob, without copying the bytes: they must stay
  // where they are until this statement is reset or destroyed.
  Statement& BindBorrowedText(int i, absl::string_view v) {
    return Note(sqlite3_bind_text64(stmt_, i, v.data() != nullptr ? v.data() : "", v.size(),
                                    SQLITE_STATIC, SQLITE_UTF8));
  }
  Statement& BindBorrowedBlob(int i, absl::string_view v) {
    if (v.empty()) return Note(sqlite3_bind_zeroblob(stmt_, i, 0));
    return Note(sqlite3_bind_blob64(stmt_, i, v.data(), v.size(), SQLITE_STATIC));
  }
  // Ready to run again, every parameter NULL (as when it was prepared).
  void Reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
    bind_status_ = absl::OkStatus();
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
    CLPSWEEP_ASSIGN_OR_RETURN(const bool row, Step());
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

// One SQLite connection and the statements prepared on it, which it keeps
// for reuse (SQLITE_PREPARE_PERSISTENT) keyed by their text. Owns the handle
// from construction, even a handle whose open failed.
class SqliteConnection : public TransactionalConnection {
 public:
  explicit SqliteConnection(sqlite3* db) : db_(db) {}
  SqliteConnection(const SqliteConnection&) = delete;
  SqliteConnection& operator=(const SqliteConnection&) = delete;
  ~SqliteConnection() override { Close(); }

  // Finalizes the cached statements and closes the handle; idempotent.
  // REQUIRES: no Statement of this connection is alive.
  void Close();

  sqlite3* db() const { return db_; }
  // Runs SQL whose rows are not wanted: one statement (no ';'), cached like
  // Prepare's, or a script of several.
  absl::Status Exec(const char* sql) override;
  // The cached statement for `sql`, or, when it is in use already (a nested
  // use of the same query), a fresh one finalized after its use.
  absl::StatusOr<Statement> Prepare(const char* sql);
  // Inside a transaction (SQLite may end one by itself, on SQLITE_FULL for
  // one).
  bool InTransaction() const override { return sqlite3_get_autocommit(db_) == 0; }
  int64_t Changes() const override { return sqlite3_total_changes64(db_); }
  int64_t LastInsertRowid() const { return sqlite3_last_insert_rowid(db_); }

 private:
  struct CachedStatement {
    sqlite3_stmt* stmt = nullptr;
    bool in_use = false;
  };

  // Hashes the text wherever it is, so a lookup copies nothing.
  struct TextHash {
    using is_transparent = void;
    size_t operator()(std::string_view text) const { return std::hash<std::string_view>()(text); }
  };

  sqlite3* db_;
  std::unordered_map<std::string, CachedStatement, TextHash, std::equal_to<>> cache_;
};

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_SQLITE_DB_H_
