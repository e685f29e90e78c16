#include "common/log.h"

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
      utc.tm_mday, utc.tm_hour, utc.tm_min, utc.tm_sec, millis, state.program, message);
  std::fwrite(line.data(), 1, line.size(), stderr);
  std::fflush(stderr);
}

}  // namespace clpsweep
