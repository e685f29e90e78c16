#include "server/group_commit.h"

#include <algorithm>
#include <cstddef>
#include <utility>
#include <vector>

namespace clpsweep::server {

GroupCommit::GroupCommit(TransactionalConnection* connection, absl::Mutex* connection_mu,
                         size_t max_calls)
    : connection_(connection),
      connection_mu_(connection_mu),
      max_calls_(std::max<size_t>(max_calls, 1)) {}

absl::Status GroupCommit::Run(absl::FunctionRef<absl::Status()> call) { return RunAll({call})[0]; }

std::vector<absl::Status> GroupCommit::RunAll(
    absl::Span<const absl::FunctionRef<absl::Status()>> calls) {
  std::vector<Pending> writes;
  writes.reserve(calls.size());
  for (absl::FunctionRef<absl::Status()> call : calls) writes.emplace_back(call);
  queue_mu_.Lock();
  for (Pending& w : writes) queue_.push_back(&w);
  const auto all_done = [&writes] {
    return std::all_of(writes.begin(), writes.end(), [](const Pending& w) { return w.done; });
  };
  while (!all_done()) {
    if (leading_) {
      queue_cv_.Wait(&queue_mu_);
      continue;
    }
    // Lead a group: ours and every call queued before them commit.
    leading_ = true;
    queue_mu_.Unlock();
    std::vector<Pending*> group;
    {
      absl::MutexLock connection_lock(connection_mu_);
      group = CommitGroup();
    }
    queue_mu_.Lock();
    for (Pending* w : group) w->done = true;
    leading_ = false;
    queue_cv_.SignalAll();
  }
  queue_mu_.Unlock();
  std::vector<absl::Status> statuses;
  statuses.reserve(writes.size());
  for (Pending& w : writes) statuses.push_back(std::move(w.status));
  return statuses;
}

size_t GroupCommit::Queued() {
  absl::MutexLock lock(&queue_mu_);
  return queue_.size();
}

std::vector<GroupCommit::Pending*> GroupCommit::TakeQueued(size_t max) {
  absl::MutexLock lock(&queue_mu_);
  const size_t n = std::min(max, queue_.size());
  std::vector<Pending*> taken(queue_.begin(), queue_.begin() + static_cast<ptrdiff_t>(n));
  queue_.erase(queue_.begin(), queue_.begin() + static_cast<ptrdiff_t>(n));
  return taken;
}

std::vector<GroupCommit::Pending*> GroupCommit::CommitGroup() {
  std::vector<Pending*> group = TakeQueued(max_calls_);
  std::vector<Pending*> to_run = group;  // in this transaction, in order
  bool savepoints = false;               // each call in a savepoint of its own
  while (true) {
    if (absl::Status begin = connection_->Exec("BEGIN IMMEDIATE"); !begin.ok()) {
      for (Pending* w : to_run) w->status = begin;
      return group;
    }
    std::vector<Pending*> applied;  // their changes are in the transaction
    size_t next = 0;
    bool again = false;  // the transaction is undone: its calls run again
    // Ends the transaction after a failure that leaves it unusable (SQLite
    // rolls a transaction back by itself on some errors, SQLITE_FULL for
    // one): `w` gets `status`, and what the transaction held is undone.
    auto abandon = [&](Pending* w, absl::Status status) {
      w->status = status.ok() ? absl::UnavailableError("the database rolled the transaction back")
                              : std::move(status);
      if (connection_->InTransaction()) connection_->Exec("ROLLBACK").IgnoreError();
      again = true;
    };
    while (!again) {
      if (next == to_run.size()) {
        // Calls that arrived while these ran join the same commit.
        std::vector<Pending*> more = TakeQueued(max_calls_ - group.size());
        if (more.empty()) break;
        group.insert(group.end(), more.begin(), more.end());
        to_run.insert(to_run.end(), more.begin(), more.end());
      }
      Pending* w = to_run[next++];
      if (savepoints) {
        if (absl::Status savepoint = connection_->Exec("SAVEPOINT store_call"); !savepoint.ok()) {
          abandon(w, savepoint);
          break;
        }
      }
      const int64_t changes = connection_->Changes();
      absl::Status status = w->body();
      if (!connection_->InTransaction()) {
        abandon(w, status);
      } else if (status.ok()) {
        if (!savepoints) {
          applied.push_back(w);
        } else if (absl::Status release = connection_->Exec("RELEASE store_call"); !release.ok()) {
          abandon(w, release);
        } else {
          applied.push_back(w);
        }
      } else if (savepoints) {
        // The call failed: undo its writes and keep the others'.
        absl::Status undo = connection_->Exec("ROLLBACK TO store_call");
        if (undo.ok()) undo = connection_->Exec("RELEASE store_call");
        if (undo.ok()) {
          w->status = status;
        } else {
          abandon(w, status);
        }
      } else if (connection_->Changes() == changes) {
        w->status = status;  // failed before changing anything: nothing to undo
      } else {
        // Failed after changing rows, which only the whole transaction can
        // undo: the calls run again, this one with them, each in a
        // savepoint.
        connection_->Exec("ROLLBACK").IgnoreError();
        savepoints = true;
        --next;
        again = true;
      }
    }
    if (again) {
      // What the transaction held is undone: its calls run again in a new
      // one, then those not run yet. Each pass settles at least one call
      // (the one that failed, in a savepoint or by abandoning the
      // transaction) or turns savepoints on, so this ends.
      std::vector<Pending*> rerun = std::move(applied);
      rerun.insert(rerun.end(), to_run.begin() + static_cast<ptrdiff_t>(next), to_run.end());
      to_run = std::move(rerun);
      if (to_run.empty()) return group;
      continue;
    }
    absl::Status commit = connection_->Exec("COMMIT");
    if (!commit.ok() && connection_->InTransaction()) connection_->Exec("ROLLBACK").IgnoreError();
    for (Pending* w : applied) w->status = commit;
    return group;
  }
}

}  // namespace clpsweep::server
