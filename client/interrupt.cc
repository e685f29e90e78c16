#include "client/interrupt.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cstring>

namespace clpsweep::client {
namespace {

std::atomic<int64_t> g_done{-1}, g_total{-1};
std::atomic<bool> g_bar{false};
// The database's path, copied once before the handler is installed.
char g_db[4096];

// Appends the decimal digits of v (async-signal-safe: no locale, no heap).
char* AppendInt(char* out, int64_t v) {
  char digits[24];
  int n = 0;
  if (v < 0) v = 0;
  do {
    digits[n++] = static_cast<char>('0' + v % 10);
    v /= 10;
  } while (v > 0);
  while (n > 0) *out++ = digits[--n];
  return out;
}

char* AppendText(char* out, const char* text) {
  const size_t n = std::strlen(text);
  std::memcpy(out, text, n);
  return out + n;
}

void OnInterrupt(int signal) {
  char line[8192];
  char* p = line;
  if (g_bar.load()) p = AppendText(p, "\n");
  p = AppendText(p, "clpsweep: interrupted: ");
  if (g_total.load() >= 0) {
    p = AppendInt(p, g_done.load());
    p = AppendText(p, " of ");
    p = AppendInt(p, g_total.load());
    p = AppendText(p, " points are kept in ");
  } else {
    p = AppendText(p, "every point finished is kept in ");
  }
  p = AppendText(p, g_db);
  p = AppendText(p,
                 "; run the same command again to resume (the points done come from the "
                 "cache)\n");
  ssize_t ignored = write(STDERR_FILENO, line, p - line);
  (void)ignored;
  _exit(128 + signal);
}

}  // namespace

void ExitOnInterrupt(const std::string& db) {
  std::strncpy(g_db, db.c_str(), sizeof(g_db) - 1);
  struct sigaction action {};
  action.sa_handler = OnInterrupt;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

void NoteProgress(int64_t done, int64_t total) {
  g_done.store(done);
  g_total.store(total);
}

void NoteBarShown(bool shown) { g_bar.store(shown); }

}  // namespace clpsweep::client
