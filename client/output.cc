#include "client/output.h"

#include <unistd.h>

#include <cerrno>

namespace clpsweep::client {
namespace {

constexpr size_t kBufferBytes = 1 << 16;

}  // namespace

FdOutputBuffer::FdOutputBuffer(int fd) : fd_(fd) { buffer_.reserve(kBufferBytes); }

FdOutputBuffer::~FdOutputBuffer() { Drain(); }

bool FdOutputBuffer::Drain() {
  if (error_ != 0) return false;
  size_t written = 0;
  while (written < buffer_.size()) {
    const ssize_t n = ::write(fd_, buffer_.data() + written, buffer_.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      error_ = n < 0 ? errno : EIO;
      buffer_.clear();
      return false;
    }
    written += static_cast<size_t>(n);
  }
  buffer_.clear();
  return true;
}

FdOutputBuffer::int_type FdOutputBuffer::overflow(int_type c) {
  if (traits_type::eq_int_type(c, traits_type::eof())) return Drain() ? 0 : traits_type::eof();
  const char ch = traits_type::to_char_type(c);
  return xsputn(&ch, 1) == 1 ? c : traits_type::eof();
}

std::streamsize FdOutputBuffer::xsputn(const char* s, std::streamsize n) {
  if (error_ != 0) return 0;
  buffer_.append(s, static_cast<size_t>(n));
  if (buffer_.size() >= kBufferBytes && !Drain()) return 0;
  return n;
}

int FdOutputBuffer::sync() { return Drain() ? 0 : -1; }

}  // namespace clpsweep::client
