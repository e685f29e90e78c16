// CSV: reading two-column numeric files and writing rows with RFC 4180's
// quoting (files are written whole by common/file.h).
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

// A field as RFC 4180 writes it: as it is, unless it holds a comma, a
// double quote, CR or LF; then inside double quotes, each double quote
// doubled. The one escaping rule of every CSV the client writes.
std::string CsvField(absl::string_view text);

// The fields, each as CsvField writes it, joined by commas, and a LF.
std::string CsvRow(const std::vector<std::string>& fields);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_CSV_H_
