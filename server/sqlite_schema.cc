#include "server/sqlite_schema.h"

#include <sqlite3.h>

#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "server/sqlite_db.h"

namespace clpsweep::server {
namespace {

// kSchemaSql (schema/v1.sql) and kMigrations (schema/to-v2.sql, ...), made
// by CMake from those files.
#include "schema_sql.inc"

}  // namespace

int64_t SchemaVersion() { return static_cast<int64_t>(std::size(kMigrations)) + 1; }

const char* SchemaSql() { return kSchemaSql; }

const char* MigrationSql(int64_t v) { return kMigrations[v - 1]; }

absl::StatusOr<SchemaShape> ExpectedSchemaShape() {
  sqlite3* fresh = nullptr;
  const int rc = sqlite3_open_v2(":memory:", &fresh, SQLITE_OPEN_READWRITE, nullptr);
  std::unique_ptr<sqlite3, int (*)(sqlite3*)> closer(fresh, &sqlite3_close);
  if (rc != SQLITE_OK) return SqliteStatus(rc, fresh, "open an in-memory database");
  if (int exec = sqlite3_exec(fresh, kSchemaSql, nullptr, nullptr, nullptr); exec != SQLITE_OK) {
    return SqliteStatus(exec, fresh, "create the schema in memory");
  }
  for (const char* migration : kMigrations) {
    if (int exec = sqlite3_exec(fresh, migration, nullptr, nullptr, nullptr); exec != SQLITE_OK) {
      return SqliteStatus(exec, fresh, "migrate the schema in memory");
    }
  }
  return ReadSchemaShape(fresh);
}

absl::StatusOr<SchemaShape> ReadSchemaShape(sqlite3* db) {
  SchemaShape shape;
  CLPSWEEP_ASSIGN_OR_RETURN(
      const auto tables,
      QueryText(db,
                "SELECT name, wr, strict FROM pragma_table_list"
                " WHERE schema = 'main' AND type = 'table' AND name NOT LIKE 'sqlite_%'"));
  for (const std::vector<std::string>& table : tables) {
    const std::string& name = table[0];
    shape["table " + name] = absl::StrCat("without_rowid=", table[1], " strict=", table[2]);
    CLPSWEEP_ASSIGN_OR_RETURN(
        const auto columns,
        QueryText(db, "SELECT name, type, \"notnull\", dflt_value, pk FROM pragma_table_info(?1)",
                  name));
    for (const std::vector<std::string>& c : columns) {
      shape[absl::StrCat("column ", name, ".", c[0])] =
          absl::StrCat("type '", c[1], "' not_null=", c[2], " default=", c[3], " pk=", c[4]);
    }
    CLPSWEEP_ASSIGN_OR_RETURN(
        const auto indexes,
        QueryText(db, "SELECT name, \"unique\", origin, partial FROM pragma_index_list(?1)", name));
    for (const std::vector<std::string>& index : indexes) {
      CLPSWEEP_ASSIGN_OR_RETURN(
          const auto keys, QueryText(db,
                                     "SELECT coalesce(name, cid), \"desc\", coll"
                                     " FROM pragma_index_xinfo(?1) WHERE key = 1 ORDER BY seqno",
                                     index[0]));
      std::string columns;
      bool expression = false;  // a key that is an expression (cid -2), not a column
      for (const std::vector<std::string>& k : keys) {
        absl::StrAppend(&columns, columns.empty() ? "" : ",", k[0], k[1] == "1" ? " DESC" : "",
                        k[2] == "BINARY" ? "" : " COLLATE " + k[2]);
        expression = expression || k[0] == "-2";
      }
      std::string& entry = shape[absl::StrCat("index ", name, ".", index[0])];
      entry = absl::StrCat("(", columns, ") unique=", index[1], " origin=", index[2],
                           " partial=", index[3]);
      if (expression || index[3] == "1") {
        // What the expression or the WHERE is shows only in the DDL itself.
        CLPSWEEP_ASSIGN_OR_RETURN(
            const auto sql,
            QueryText(db, "SELECT sql FROM sqlite_master WHERE type = 'index' AND name = ?1",
                      index[0]));
        for (const std::vector<std::string>& row : sql) absl::StrAppend(&entry, " sql=", row[0]);
      }
    }
  }
  return shape;
}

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

}  // namespace clpsweep::server
