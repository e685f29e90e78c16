#include "client/csv.h"

#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace clpsweep::client {
namespace {

bool ParseDouble(absl::string_view field, double* value) {
  field = absl::StripAsciiWhitespace(field);
  if (field.empty()) return false;
  if (field.front() == '+') field.remove_prefix(1);
  const char* end = field.data() + field.size();
  auto [ptr, ec] = std::from_chars(field.data(), end, *value);
  return ec == std::errc() && ptr == end;
}

absl::Status ErrnoStatus(int error, absl::string_view what, const std::string& path) {
  const std::string message = absl::StrCat(what, " ", path, ": ", std::strerror(error));
  if (error == ENOENT) return absl::NotFoundError(message);
  if (error == EACCES || error == EPERM) return absl::PermissionDeniedError(message);
  return absl::UnavailableError(message);
}

}  // namespace

absl::StatusOr<XyData> ParseXyCsv(absl::string_view text) {
  XyData data;
  bool first = true;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (absl::StripAsciiWhitespace(line).empty()) continue;
    std::vector<absl::string_view> fields = absl::StrSplit(line, ',');
    double x = 0, y = 0;
    const bool numeric_first = ParseDouble(fields[0], &x);
    if (first && !numeric_first) {  // a header line
      first = false;
      continue;
    }
    first = false;
    if (fields.size() != 2) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number, ": expected 2 fields, got ", fields.size()));
    }
    if (!numeric_first || !ParseDouble(fields[1], &y)) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number, ": not a number in '", line, "'"));
    }
    if (!std::isfinite(x) || !std::isfinite(y)) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number, ": non-finite value in '", line, "'"));
    }
    data.x.push_back(x);
    data.y.push_back(y);
  }
  if (data.x.empty()) return absl::InvalidArgumentError("no data rows");
  return data;
}

absl::StatusOr<XyData> ReadXyCsv(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return ErrnoStatus(errno, "cannot read", path);
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) return ErrnoStatus(errno, "cannot read", path);
  absl::StatusOr<XyData> data = ParseXyCsv(buffer.str());
  if (!data.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", data.status().message()));
  }
  return data;
}

absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents) {
  const std::string temp = absl::StrCat(path, ".tmp.", ::getpid());
  FILE* file = std::fopen(temp.c_str(), "wb");
  if (file == nullptr) return ErrnoStatus(errno, "cannot write", path);
  bool ok = std::fwrite(contents.data(), 1, contents.size(), file) == contents.size();
  ok = std::fflush(file) == 0 && ok;
  ok = ::fsync(::fileno(file)) == 0 && ok;
  const int error = errno;
  ok = std::fclose(file) == 0 && ok;
  if (!ok || std::rename(temp.c_str(), path.c_str()) != 0) {
    const int failure = ok ? errno : error;
    std::remove(temp.c_str());
    return ErrnoStatus(failure, "cannot write", path);
  }
  return absl::OkStatus();
}

}  // namespace clpsweep::client
