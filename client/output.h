// Standard output as the commands write it: a buffered stream over a file
// descriptor that remembers why a write failed, so that a full disk or a
// closed pipe is reported with its reason and a non-zero exit.
#ifndef CLPSWEEP_CLIENT_OUTPUT_H_
#define CLPSWEEP_CLIENT_OUTPUT_H_

#include <streambuf>
#include <string>

namespace clpsweep::client {

class FdOutputBuffer : public std::streambuf {
 public:
  // Writes to `fd`, which the buffer does not own or close.
  explicit FdOutputBuffer(int fd);
  ~FdOutputBuffer() override;
  FdOutputBuffer(const FdOutputBuffer&) = delete;
  FdOutputBuffer& operator=(const FdOutputBuffer&) = delete;

  // The errno of the first write that failed; 0 while none has.
  int error() const { return error_; }

 protected:
  int_type overflow(int_type c) override;
  std::streamsize xsputn(const char* s, std::streamsize n) override;
  int sync() override;

 private:
  // Writes out what is buffered; false (and error_ set) when it cannot.
  bool Drain();

  const int fd_;
  std::string buffer_;
  int error_ = 0;
};

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_OUTPUT_H_
