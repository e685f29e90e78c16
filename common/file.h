// Files read and written whole, and errno as a Status: one way for every
// program to touch a file and to say what failed.
#ifndef CLPSWEEP_COMMON_FILE_H_
#define CLPSWEEP_COMMON_FILE_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace clpsweep {

// "WHAT: strerror(error)" as a Status: NOT_FOUND for ENOENT,
// PERMISSION_DENIED for EACCES and EPERM, UNAVAILABLE for the rest (a full
// disk, an I/O error: a later try may succeed).
absl::Status ErrnoError(int error, absl::string_view what);

// The whole file; "cannot read PATH: reason" as ErrnoError maps it, and
// FAILED_PRECONDITION for a directory.
absl::StatusOr<std::string> ReadFile(const std::string& path);

// Writes `contents` to what `path` names. A regular file (or none yet) is
// replaced whole: the bytes go to a new file beside it, synced, then renamed
// over it, so readers see the old file or the whole new one, never a part,
// and it keeps its mode; through a symlink, the file it names is replaced
// and the link stays. Anything else (a FIFO, a device such as /dev/stdout,
// a link to nothing yet) is written into as it is, as a shell's `>` would.
// A directory is refused. On error nothing is left behind, and the error
// says what failed (ENOSPC, say).
absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents);

}  // namespace clpsweep

#endif  // CLPSWEEP_COMMON_FILE_H_
