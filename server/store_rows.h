// How the store's rows hold its values: arrays as little-endian BLOBs, a
// result checked before it is written, and the columns of a point and its
// result read back. Part of the store (sqlite_store.cc); the SQL that reads
// and writes whole rows stays there.
#ifndef CLPSWEEP_SERVER_STORE_ROWS_H_
#define CLPSWEEP_SERVER_STORE_ROWS_H_

#include <bit>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "engine/point.h"
#include "server/sqlite_db.h"
#include "server/store.h"

namespace clpsweep::server {

// Arrays as BLOBs of little-endian float64 ("f64[]") or int64 ("i64[]"),
// written and read byte by byte whatever the host's byte order, so every
// double comes back with its bits. A BLOB whose length is not a multiple of
// 8 is DATA_LOSS naming `column`.
std::string EncodeF64(absl::Span<const double> values);
std::string EncodeI64(absl::Span<const int64_t> values);
// The same bytes into *out (its capacity kept, for a buffer reused across
// rows), for the values or for a field of each item, get(item). Returns
// *out.
absl::string_view EncodeF64(absl::Span<const double> values, std::string* out);
template <typename Item, typename Get>
absl::string_view EncodeEachF64(absl::Span<const Item> items, Get get, std::string* out);
template <typename Item, typename Get>
absl::string_view EncodeEachI64(absl::Span<const Item> items, Get get, std::string* out);
absl::StatusOr<std::vector<double>> DecodeF64(absl::string_view bytes, absl::string_view column);
absl::StatusOr<std::vector<int64_t>> DecodeI64(absl::string_view bytes, absl::string_view column);

// results.status as stored; DATA_LOSS for a name the store never writes.
absl::StatusOr<engine::PointStatus> ParsePointStatus(absl::string_view name);

// INVALID_ARGUMENT for a result the schema cannot hold exactly: an unknown
// status, a NaN where a scalar goes (SQLite stores NaN as NULL), or paired
// arrays of different lengths.
absl::Status ValidateResult(absl::string_view key, const engine::PointResult& r);

// Queries whose rows are a point and its result (a LEFT JOIN: the result's
// columns are NULL for a point without one), ?1 the sweep, and for the page
// ?2 the index after which it starts and ?3 its most rows; for the point ?2
// its index.
extern const char kSelectSweepPoints[];
extern const char kSelectSweepPointsPage[];
extern const char kSelectSweepPoint[];
// The start of a query of the same rows by their place (schema 6's index
// sweep_points_by_place), ?1 the sweep: the caller appends its conditions
// on sp.w0, sp.rho and sp.r, and the order.
extern const char kSelectSweepPointsByPlace[];
// A result's result_joints rows, ?1 the point id, in joint order: with the
// arrays, or their scalars alone.
extern const char kSelectJointsWithArrays[];
extern const char kSelectJointsScalars[];

// The point of the current row of a kSelectSweepPoint* statement, or of a
// statement that selects the same first nine columns and link_scale,
// dls_lambda and gp_gain from column `axes_column` on.
inline constexpr int kPointAxesColumn = 34;  // of kSelectSweepPoint*: after sp.unreachable
absl::StatusOr<PointRef> ReadPointRef(const Statement& s, int axes_column = kPointAxesColumn);
// Whether that row has a result.
bool RowHasResult(const Statement& s);
// The row's sweep_points.point_id: its result's key in results,
// result_joints (kSelectJoints*) and result_lyapunov.
int64_t RowPointId(const Statement& s);
// Why the row's point is a hole (a sweep that skips unreachable points
// keeps them so: no job, no results row); empty for a point that runs.
std::string RowUnreachable(const Statement& s);
// The result of such a row, all but its joints and LYAPUNOV (rows of other
// tables), and how many joints it has; the settle steps only when
// with_arrays. REQUIRES: RowHasResult(s).
struct ResultRow {
  engine::PointResult result;
  int64_t joints = 0;
};
absl::StatusOr<ResultRow> ReadResultRow(const Statement& s, bool with_arrays);
// One result_joints row read by kSelectJoints*; the arrays only when
// with_arrays (the optionals stay present either way, with their scalars,
// so a caller still sees which analyses ran).
absl::StatusOr<engine::JointMetrics> ReadJoint(const Statement& s, bool with_arrays);

// The bytes of a result's arrays, as the export pages count them.
int64_t ArrayBytes(const engine::PointResult& r);

namespace rows_internal {
// Little-endian, whatever the host's order.
inline void StoreU64(uint64_t v, char* out) {
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((v >> (8 * i)) & 0xff);
}
}  // namespace rows_internal

template <typename Item, typename Get>
absl::string_view EncodeEachF64(absl::Span<const Item> items, Get get, std::string* out) {
  out->resize(8 * items.size());
  for (size_t i = 0; i < items.size(); ++i) {
    rows_internal::StoreU64(std::bit_cast<uint64_t>(static_cast<double>(get(items[i]))),
                            &(*out)[8 * i]);
  }
  return *out;
}

template <typename Item, typename Get>
absl::string_view EncodeEachI64(absl::Span<const Item> items, Get get, std::string* out) {
  out->resize(8 * items.size());
  for (size_t i = 0; i < items.size(); ++i) {
    rows_internal::StoreU64(static_cast<uint64_t>(static_cast<int64_t>(get(items[i]))),
                            &(*out)[8 * i]);
  }
  return *out;
}

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_STORE_ROWS_H_
