// The store's schema: its SQL (server/schema/*.sql, compiled in), its
// version, and the check that a file holds the schema this build expects.
// server/SCHEMA.md describes the tables for those who read a file directly.
#ifndef CLPSWEEP_SERVER_SQLITE_SCHEMA_H_
#define CLPSWEEP_SERVER_SQLITE_SCHEMA_H_

#include <sqlite3.h>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace clpsweep::server {

// The version this build writes and reads; files of versions 1 to this one
// are migrated up when a store opens them for writing.
int64_t SchemaVersion();

// Version 1's DDL (schema/v1.sql), which every store starts from: a new file
// is made at version 1 and migrated, so that a new file and a migrated one
// have the same schema by construction.
const char* SchemaSql();
// The SQL that takes a file from version v to v + 1 (schema/to-v<v+1>.sql).
// REQUIRES: 1 <= v < SchemaVersion().
const char* MigrationSql(int64_t v);

// A schema as what the store relies on: each table (its rowid-ness), each
// column by name (declared type, NOT NULL, default, primary-key position;
// not its position, so that a column added by a migration matches one in
// the DDL), and each index (its key columns, uniqueness and origin), keyed
// "table T", "column T.C", "index T.I". Comments and spelling in the DDL do
// not count.
using SchemaShape = std::map<std::string, std::string>;

absl::StatusOr<SchemaShape> ReadSchemaShape(sqlite3* db);
// The shape of SchemaVersion()'s schema, read from the DDL itself run on a
// fresh in-memory database (version 1, then every migration), so that the
// check follows every change to the SQL.
absl::StatusOr<SchemaShape> ExpectedSchemaShape();

// What the file's schema lacks or has otherwise than the store's: every
// table and index of `want` must be in `have` as it is there, and a store
// table has no column the store does not know. Tables, indexes and triggers
// an operator added elsewhere are left alone. Empty when they agree.
std::vector<std::string> SchemaDifferences(const SchemaShape& want, const SchemaShape& have);

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_SQLITE_SCHEMA_H_
