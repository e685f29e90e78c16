#include "server/sqlite_db.h"

#include <sqlite3.h>

#include <cstring>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"

namespace clpsweep::server {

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

absl::StatusOr<std::vector<std::vector<std::string>>> QueryText(sqlite3* db, const char* sql,
                                                                absl::string_view arg) {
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

void SqliteConnection::Close() {
  for (auto& [sql, cached] : cache_) sqlite3_finalize(cached.stmt);
  cache_.clear();
  if (db_ != nullptr) sqlite3_close(db_);
  db_ = nullptr;
}

absl::Status SqliteConnection::Exec(const char* sql) {
  if (std::strchr(sql, ';') == nullptr) {
    // One statement (BEGIN, SAVEPOINT, COMMIT... at every write call):
    // prepared once, not parsed again each time.
    CLPSWEEP_ASSIGN_OR_RETURN(Statement s, Prepare(sql));
    while (true) {
      CLPSWEEP_ASSIGN_OR_RETURN(const bool row, s.Step());
      if (!row) return absl::OkStatus();
    }
  }
  char* error = nullptr;
  const int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &error);
  if (rc == SQLITE_OK) return absl::OkStatus();
  sqlite3_free(error);  // sqlite3_errmsg says the same
  absl::string_view head = sql;
  while (!head.empty() && (head.front() == '\n' || head.front() == ' ')) head.remove_prefix(1);
  return SqliteStatus(rc, db_, head.substr(0, 40));
}

absl::StatusOr<Statement> SqliteConnection::Prepare(const char* sql) {
  auto it = cache_.find(std::string_view(sql));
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
  CachedStatement& cached = cache_[std::string(sql)];
  cached = {stmt, true};
  return Statement(stmt, &cached.in_use);
}

}  // namespace clpsweep::server
