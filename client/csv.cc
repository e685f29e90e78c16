#include "client/csv.h"

#include <fcntl.h>
#include <limits.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <algorithm>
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

// A line as a refusal quotes it: its first 40 bytes (never cut inside a
// UTF-8 character) with control characters as \xHH, so that a refusal is
// one short line whatever the file holds.
std::string Excerpt(absl::string_view line) {
  constexpr size_t kMaxBytes = 40;
  size_t n = std::min(line.size(), kMaxBytes);
  while (n > 0 && n < line.size() && (static_cast<unsigned char>(line[n]) & 0xC0) == 0x80) --n;
  std::string out;
  for (char c : line.substr(0, n)) {
    const unsigned char u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) {
      absl::StrAppend(&out, "\\x", absl::Hex(u, absl::kZeroPad2));
    } else {
      out.push_back(c);
    }
  }
  if (n < line.size()) out += "...";
  return out;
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
          absl::StrCat("line ", line_number, ": not a number in '", Excerpt(line), "'"));
    }
    if (!std::isfinite(x) || !std::isfinite(y)) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number, ": non-finite value in '", Excerpt(line), "'"));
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

namespace {

// Writes all of `contents` to fd, through short writes and interrupts.
bool WriteAll(int fd, absl::string_view contents) {
  while (!contents.empty()) {
    const ssize_t n = ::write(fd, contents.data(), contents.size());
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    contents.remove_prefix(static_cast<size_t>(n));
  }
  return true;
}

// Into what `path` names as it is (a FIFO, a device, a link to nothing yet,
// which is made), as a shell's `>` would: nothing to replace atomically.
absl::Status WriteThrough(const std::string& path, absl::string_view contents) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0) return ErrnoStatus(errno, "cannot write", path);
  bool ok = WriteAll(fd, contents);
  int error = errno;
  if (::close(fd) != 0 && ok) {
    ok = false;
    error = errno;
  }
  return ok ? absl::OkStatus() : ErrnoStatus(error, "cannot write", path);
}

}  // namespace

std::string CsvField(absl::string_view text) {
  if (text.find_first_of(",\"\n\r") == absl::string_view::npos) return std::string(text);
  std::string out = "\"";
  for (char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string CsvRow(const std::vector<std::string>& fields) {
  std::string out;
  for (size_t i = 0; i < fields.size(); ++i) {
    if (i > 0) out += ',';
    out += CsvField(fields[i]);
  }
  return out + "\n";
}

absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents) {
  struct stat named;
  const bool exists = ::stat(path.c_str(), &named) == 0;
  if (exists && S_ISDIR(named.st_mode)) {
    return absl::FailedPreconditionError(
        absl::StrCat("cannot write ", path, ": it is a directory"));
  }
  struct stat link;
  const bool is_link = ::lstat(path.c_str(), &link) == 0 && S_ISLNK(link.st_mode);
  if ((exists && !S_ISREG(named.st_mode)) || (is_link && !exists)) {
    return WriteThrough(path, contents);
  }
  // A regular file, or none yet: a whole new file beside it, renamed over
  // it. Through a symlink, the file it names is the one replaced.
  std::string target = path;
  if (is_link) {
    char resolved[PATH_MAX];
    if (::realpath(path.c_str(), resolved) == nullptr) {
      return ErrnoStatus(errno, "cannot write", path);
    }
    target = resolved;
  }
  static std::atomic<int> serial{0};
  const std::string temp = absl::StrCat(target, ".tmp.", ::getpid(), ".", serial.fetch_add(1));
  // 0666 less the umask for a new file; an existing one keeps its mode.
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
  if (fd < 0) return ErrnoStatus(errno, "cannot write", path);
  bool ok = !exists || ::fchmod(fd, named.st_mode & 07777) == 0;
  ok = ok && WriteAll(fd, contents);
  ok = ok && ::fsync(fd) == 0;
  int error = errno;
  if (::close(fd) != 0 && ok) {
    ok = false;
    error = errno;
  }
  if (ok && std::rename(temp.c_str(), target.c_str()) == 0) return absl::OkStatus();
  if (ok) error = errno;
  std::remove(temp.c_str());
  return ErrnoStatus(error, "cannot write", path);
}

}  // namespace clpsweep::client
