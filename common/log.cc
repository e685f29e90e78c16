#include "common/log.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <mutex>
#include <string>

#include "absl/strings/str_format.h"

namespace clpsweep {
namespace {

struct LogState {
  std::mutex mutex;
  std::string program = "clpsweep";
  bool verbose = true;
};

LogState& State() {
  static LogState* state = new LogState;
  return *state;
}

}  // namespace

void SetLogOptions(absl::string_view program, bool verbose) {
  LogState& state = State();
  std::lock_guard<std::mutex> lock(state.mutex);
  state.program = std::string(program);
  state.verbose = verbose;
}

std::string LogText(absl::string_view message) {
  std::string out;
  out.reserve(std::min(message.size(), kMaxLogMessageBytes) + 32);
  size_t i = 0;
  for (; i < message.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(message[i]);
    std::string piece;
    if (c == '\n') {
      piece = "\\n";
    } else if (c == '\r') {
      piece = "\\r";
    } else if (c == '\t') {
      piece = "\\t";
    } else if (c < 0x20 || c == 0x7f) {
      piece = absl::StrFormat("\\x%02x", c);
    } else {
      piece = std::string(1, static_cast<char>(c));
    }
    // Never cut a UTF-8 character: a continuation byte goes with its lead.
    size_t end = i + 1;
    while (c >= 0xc0 && end < message.size() &&
           (static_cast<unsigned char>(message[end]) & 0xc0) == 0x80) {
      piece.push_back(message[end++]);
    }
    if (out.size() + piece.size() > kMaxLogMessageBytes) break;
    out += piece;
    i = end - 1;
  }
  if (i < message.size()) absl::StrAppend(&out, "... (", message.size(), " bytes)");
  return out;
}

void LogLine(LogLevel level, absl::string_view message) {
  LogState& state = State();
  std::lock_guard<std::mutex> lock(state.mutex);
  if (level == LogLevel::kInfo && !state.verbose) return;
  const auto now = std::chrono::system_clock::now();
  const std::time_t seconds = std::chrono::system_clock::to_time_t(now);
  const int millis = static_cast<int>(
      std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000);
  std::tm utc;
  gmtime_r(&seconds, &utc);
  const char* tag = level == LogLevel::kInfo ? "I" : level == LogLevel::kWarning ? "W" : "E";
  const std::string line = absl::StrFormat(
      "%s %04d-%02d-%02dT%02d:%02d:%02d.%03dZ %s: %s\n", tag, utc.tm_year + 1900, utc.tm_mon + 1,
      utc.tm_mday, utc.tm_hour, utc.tm_min, utc.tm_sec, millis, state.program, LogText(message));
  std::fwrite(line.data(), 1, line.size(), stderr);
  std::fflush(stderr);
}

}  // namespace clpsweep
