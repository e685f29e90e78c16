// CSV: reading two-column numeric files, writing rows with RFC 4180's
// quoting, and writing files all-or-nothing.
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

// Writes `contents` to what `path` names. A regular file (or none yet) is
// replaced whole: the bytes go to a new file beside it, synced, then renamed
// over it, so readers see the old file or the whole new one, never a part,
// and it keeps its mode; through a symlink, the file it names is replaced
// and the link stays. Anything else (a FIFO, a device such as /dev/stdout,
// a link to nothing yet) is written into as it is, as a shell's `>` would.
// A directory is refused. On error nothing is left behind, and the error
// says what failed (ENOSPC, say).
absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_CSV_H_
