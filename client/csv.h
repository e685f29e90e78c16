// Reading two-column numeric CSV files and writing files all-or-nothing.
#ifndef CLPSWEEP_CLIENT_CSV_H_
#define CLPSWEEP_CLIENT_CSV_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace clpsweep::client {

struct XyData {
  std::vector<double> x, y;
};

// Parses CSV text of two numeric columns separated by a comma (spaces around
// fields are ignored; blank lines are skipped). The first non-blank line may
// be a header, recognised by its first field not being a number. Every other
// line must hold exactly two finite numbers: InvalidArgument naming the line
// otherwise, and for text with no data row.
absl::StatusOr<XyData> ParseXyCsv(absl::string_view text);

// Reads `path` and parses it as above; NotFound / PermissionDenied when the
// file cannot be read, with the path in the message.
absl::StatusOr<XyData> ReadXyCsv(const std::string& path);

// Writes `contents` to a temporary file beside `path`, flushes it, then
// renames it over `path`: readers see the old file or the whole new one,
// never a part. On error nothing is left behind.
absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_CSV_H_
