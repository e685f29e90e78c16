// The project's one logging facility: timestamped lines on stderr, written
// whole under a lock so lines from several threads never interleave.
// Log at the place where an error is handled, once.
#ifndef CLPSWEEP_COMMON_LOG_H_
#define CLPSWEEP_COMMON_LOG_H_

#include <cstddef>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace clpsweep {

enum class LogLevel { kInfo, kWarning, kError };

// Sets the program name printed on every line (default "clpsweep") and
// whether kInfo lines are printed (default yes).
void SetLogOptions(absl::string_view program, bool verbose);

// The longest message a log line holds, bytes.
inline constexpr size_t kMaxLogMessageBytes = 2048;

// What LogLine writes of `message`: its control characters escaped (\n as
// "\\n", others as "\\xHH"), so that text from a peer cannot start a line
// of its own, and cut at kMaxLogMessageBytes (never inside a UTF-8
// character) with "... (N bytes)" when longer.
std::string LogText(absl::string_view message);

void LogLine(LogLevel level, absl::string_view message);

template <typename... Args>
void LogInfo(const Args&... args) {
  LogLine(LogLevel::kInfo, absl::StrCat(args...));
}
template <typename... Args>
void LogWarning(const Args&... args) {
  LogLine(LogLevel::kWarning, absl::StrCat(args...));
}
template <typename... Args>
void LogError(const Args&... args) {
  LogLine(LogLevel::kError, absl::StrCat(args...));
}

}  // namespace clpsweep

#endif  // CLPSWEEP_COMMON_LOG_H_
