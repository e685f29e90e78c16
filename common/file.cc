#include "common/file.h"

#include <fcntl.h>
#include <limits.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>

#include "absl/strings/str_cat.h"

namespace clpsweep {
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
  if (fd < 0) return ErrnoError(errno, absl::StrCat("cannot write ", path));
  bool ok = WriteAll(fd, contents);
  int error = errno;
  if (::close(fd) != 0 && ok) {
    ok = false;
    error = errno;
  }
  return ok ? absl::OkStatus() : ErrnoError(error, absl::StrCat("cannot write ", path));
}

}  // namespace

absl::Status ErrnoError(int error, absl::string_view what) {
  const std::string message = absl::StrCat(what, ": ", std::strerror(error));
  if (error == ENOENT) return absl::NotFoundError(message);
  if (error == EACCES || error == EPERM) return absl::PermissionDeniedError(message);
  return absl::UnavailableError(message);
}

absl::StatusOr<std::string> ReadFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return ErrnoError(errno, absl::StrCat("cannot read ", path));
  struct stat info;
  if (::fstat(fd, &info) == 0 && S_ISDIR(info.st_mode)) {
    ::close(fd);
    return absl::FailedPreconditionError(absl::StrCat("cannot read ", path, ": it is a directory"));
  }
  std::string contents;
  char buffer[1 << 16];
  while (true) {
    const ssize_t n = ::read(fd, buffer, sizeof buffer);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const int error = errno;
      ::close(fd);
      return ErrnoError(error, absl::StrCat("cannot read ", path));
    }
    if (n == 0) break;
    contents.append(buffer, static_cast<size_t>(n));
  }
  ::close(fd);
  return contents;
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
      return ErrnoError(errno, absl::StrCat("cannot write ", path));
    }
    target = resolved;
  }
  static std::atomic<int> serial{0};
  const std::string temp = absl::StrCat(target, ".tmp.", ::getpid(), ".", serial.fetch_add(1));
  // 0666 less the umask for a new file; an existing one keeps its mode.
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
  if (fd < 0) return ErrnoError(errno, absl::StrCat("cannot write ", path));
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
  return ErrnoError(error, absl::StrCat("cannot write ", path));
}

}  // namespace clpsweep
