#include "common/number.h"

#include <charconv>
#include <system_error>

namespace clpsweep {

std::string RoundTrip(double v) {
  char buffer[32];  // the longest shortest form, -2.2250738585072014e-308, has 24
  const std::to_chars_result result = std::to_chars(buffer, buffer + sizeof(buffer), v);
  return std::string(buffer, result.ec == std::errc() ? result.ptr : buffer);
}

}  // namespace clpsweep
