// Group commit: concurrent write calls share one transaction and one sync.
//
// A call queues, and the first one to find no group running leads one. It
// runs the queued calls in arrival order in one BEGIN IMMEDIATE
// transaction, takes in those that queue up while they run (at most
// max_calls in a group, so the first of them waits for at most that many
// others), and commits once; no call returns before the COMMIT that holds
// it has returned. A call that fails changes nothing: one that failed
// before changing a row has nothing to undo, and the others go on; one that
// failed after changing rows has the transaction rolled back, and the
// group runs again, each call inside a savepoint of its own, so that a
// failed one is rolled back to its savepoint alone. (Savepoints cost every
// call a copy of each page it touches first, and calls rarely fail once
// they have written, so the group takes them only when one does.) So every
// call is still atomic, and durable once it returns OK when the connection
// syncs at each commit, while concurrent writers share one commit and one
// sync instead of paying one each. A lone writer waits for nobody.
//
// When the database abandons a transaction by itself (SQLite rolls back on
// SQLITE_FULL, for one), the call that was running gets its error and the
// calls the transaction held run again in a fresh one. So a call's body may
// run more than once, and must touch nothing but the database and its own
// result.
//
// Nothing here knows what the calls write; the store (sqlite_store.cc) is
// its one user.
#ifndef CLPSWEEP_SERVER_GROUP_COMMIT_H_
#define CLPSWEEP_SERVER_GROUP_COMMIT_H_

#include <cstddef>
#include <cstdint>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "absl/types/span.h"

namespace clpsweep::server {

// What a group needs of its connection.
class TransactionalConnection {
 public:
  virtual ~TransactionalConnection() = default;
  // Runs a statement that returns no rows: BEGIN IMMEDIATE, SAVEPOINT,
  // RELEASE, ROLLBACK TO, COMMIT, ROLLBACK.
  virtual absl::Status Exec(const char* sql) = 0;
  // False once the database has ended the transaction (or before BEGIN).
  virtual bool InTransaction() const = 0;
  // Rows changed so far by the statements that completed (one that fails
  // undoes itself), never less than before: a call under which this did
  // not move changed nothing.
  virtual int64_t Changes() const = 0;
};

class GroupCommit {
 public:
  // The connection is used only with *connection_mu held, which a group's
  // leader takes for the whole group. REQUIRES: both outlive this object;
  // max_calls >= 1.
  GroupCommit(TransactionalConnection* connection, absl::Mutex* connection_mu, size_t max_calls);

  // Runs call in a group transaction and returns what it returned once that
  // transaction has committed; the commit's error instead if the commit
  // failed. Call it without holding *connection_mu; call runs with it held.
  absl::Status Run(absl::FunctionRef<absl::Status()> call) ABSL_LOCKS_EXCLUDED(queue_mu_);
  // Run for each call, queued together in their order, so that they share
  // a group when no more than max_calls are queued; each is atomic on its
  // own. Their statuses, in order, once every one has committed.
  std::vector<absl::Status> RunAll(absl::Span<const absl::FunctionRef<absl::Status()>> calls)
      ABSL_LOCKS_EXCLUDED(queue_mu_);

  // Calls queued and not yet taken into a group (for tests and metrics).
  size_t Queued() ABSL_LOCKS_EXCLUDED(queue_mu_);

 private:
  struct Pending {
    explicit Pending(absl::FunctionRef<absl::Status()> run) : body(run) {}
    absl::FunctionRef<absl::Status()> body;
    absl::Status status;  // its outcome, set by the group's leader
    bool done = false;    // guarded by queue_mu_
  };

  // Takes up to `max` calls from the front of the queue.
  std::vector<Pending*> TakeQueued(size_t max) ABSL_LOCKS_EXCLUDED(queue_mu_);
  // Takes the queued calls and runs them in one transaction with those that
  // queue up meanwhile; sets each one's status and returns them all.
  std::vector<Pending*> CommitGroup() ABSL_EXCLUSIVE_LOCKS_REQUIRED(*connection_mu_);

  TransactionalConnection* const connection_;
  absl::Mutex* const connection_mu_;
  const size_t max_calls_;

  // Never held while waiting for *connection_mu_.
  absl::Mutex queue_mu_;
  absl::CondVar queue_cv_;
  std::vector<Pending*> queue_ ABSL_GUARDED_BY(queue_mu_);  // waiting for the next group
  bool leading_ ABSL_GUARDED_BY(queue_mu_) = false;         // a thread is running a group
};

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_GROUP_COMMIT_H_
