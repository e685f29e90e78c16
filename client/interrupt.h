// Ctrl-C during `clpsweep run`: what is kept, and how to go on.
#ifndef CLPSWEEP_CLIENT_INTERRUPT_H_
#define CLPSWEEP_CLIENT_INTERRUPT_H_

#include <cstdint>
#include <string>

namespace clpsweep::client {

// Until the process ends, SIGINT and SIGTERM end it at once with status 130
// (128 + SIGINT; 143 for SIGTERM) after one line on stderr:
//   clpsweep: interrupted: 41 of 168 points are kept in out/fig4/clpsweep.db;
//   run the same command again to resume (the points done come from the cache)
// Every result the store has committed stays (SQLite commits are atomic, and
// an interrupted one is rolled back when the file is next opened); the
// counts are the last that NoteProgress was told. `db` is the database's
// path. Not reentrant: call once.
void ExitOnInterrupt(const std::string& db);

// The progress the interrupt message reports. Async-signal-safe to read.
void NoteProgress(int64_t done, int64_t total);

// Whether the progress bar is on screen, so that the message starts on a
// line of its own.
void NoteBarShown(bool shown);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_INTERRUPT_H_
