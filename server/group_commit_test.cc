#include "server/group_commit.h"

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "gtest/gtest.h"

namespace clpsweep::server {
namespace {

// A connection that records every statement and the calls' own writes (as
// "W:<name>") in one log, keeps what a committed transaction held, and can
// be told to fail a statement or to end the transaction by itself, as
// SQLite does on a full disk.
class FakeConnection : public TransactionalConnection {
 public:
  absl::Status Exec(const char* sql) override {
    const std::string s = sql;
    log_.push_back(s);
    if (s == fail_next_) {
      fail_next_.clear();
      return absl::UnavailableError(absl::StrCat("fake: ", s, " failed"));
    }
    if (s == "BEGIN IMMEDIATE") {
      in_transaction_ = true;
      pending_.clear();
      savepoint_start_ = 0;
    } else if (s == "SAVEPOINT store_call") {
      savepoint_start_ = pending_.size();
    } else if (s == "ROLLBACK TO store_call") {
      pending_.resize(savepoint_start_);
    } else if (s == "COMMIT") {
      committed_.insert(committed_.end(), pending_.begin(), pending_.end());
      pending_.clear();
      in_transaction_ = false;
      ++commits_;
    } else if (s == "ROLLBACK") {
      pending_.clear();
      in_transaction_ = false;
    }
    return absl::OkStatus();
  }
  bool InTransaction() const override { return in_transaction_; }
  int64_t Changes() const override { return writes_; }

  // A call's write, inside the transaction.
  void Write(const std::string& name) {
    EXPECT_TRUE(in_transaction_) << name << " wrote outside a transaction";
    log_.push_back("W:" + name);
    pending_.push_back(name);
    ++writes_;
  }
  // The database gives up the transaction, as SQLite does on SQLITE_FULL.
  void AbandonTransaction() {
    pending_.clear();
    in_transaction_ = false;
  }

  std::string fail_next_;  // the statement that fails, once
  std::vector<std::string> log_;
  std::vector<std::string> committed_;
  int commits_ = 0;

 private:
  bool in_transaction_ = false;
  int64_t writes_ = 0;
  std::vector<std::string> pending_;
  size_t savepoint_start_ = 0;
};

class GroupCommitTest : public ::testing::Test {
 protected:
  absl::Mutex mu_;
  FakeConnection conn_;
};

int Count(const std::vector<std::string>& log, const std::string& line) {
  return static_cast<int>(std::count(log.begin(), log.end(), line));
}

TEST_F(GroupCommitTest, ALoneCallIsOneTransaction) {
  GroupCommit group(&conn_, &mu_, 64);
  const absl::Status s = group.Run([&] {
    mu_.AssertHeld();
    conn_.Write("a");
    return absl::OkStatus();
  });
  EXPECT_TRUE(s.ok()) << s;
  EXPECT_EQ(conn_.log_, (std::vector<std::string>{"BEGIN IMMEDIATE", "W:a", "COMMIT"}));
  EXPECT_EQ(conn_.committed_, std::vector<std::string>{"a"});
}

// A call that fails after writing is undone with the transaction, and runs
// again in a savepoint of its own, which it is rolled back to.
TEST_F(GroupCommitTest, AFailedCallIsUndoneAloneAndReturnsItsError) {
  GroupCommit group(&conn_, &mu_, 64);
  int runs = 0;
  const absl::Status bad = group.Run([&] {
    ++runs;
    conn_.Write("half");
    return absl::InvalidArgumentError("no");
  });
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.message(), "no");
  EXPECT_TRUE(conn_.committed_.empty());
  EXPECT_EQ(runs, 2);
  EXPECT_EQ(conn_.log_,
            (std::vector<std::string>{"BEGIN IMMEDIATE", "W:half", "ROLLBACK", "BEGIN IMMEDIATE",
                                      "SAVEPOINT store_call", "W:half", "ROLLBACK TO store_call",
                                      "RELEASE store_call", "COMMIT"}));
}

// A call that fails before writing has nothing to undo: the others commit
// without a savepoint or a second run.
TEST_F(GroupCommitTest, ACallThatFailsBeforeWritingNeedsNoUndo) {
  GroupCommit group(&conn_, &mu_, 64);
  std::vector<int> runs(4);
  std::vector<std::function<absl::Status()>> bodies;
  for (int i = 0; i < 4; ++i) {
    bodies.push_back([&, i] {
      ++runs[i];
      if (i == 1) return absl::FailedPreconditionError("stale lease");
      conn_.Write(std::to_string(i));
      return absl::OkStatus();
    });
  }
  const std::vector<absl::FunctionRef<absl::Status()>> calls(bodies.begin(), bodies.end());
  const std::vector<absl::Status> status = group.RunAll(calls);
  for (int i : {0, 2, 3}) EXPECT_TRUE(status[i].ok()) << i << ": " << status[i];
  EXPECT_EQ(status[1].code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(runs, (std::vector<int>{1, 1, 1, 1}));
  EXPECT_EQ(conn_.log_,
            (std::vector<std::string>{"BEGIN IMMEDIATE", "W:0", "W:2", "W:3", "COMMIT"}));
  EXPECT_EQ(conn_.committed_, (std::vector<std::string>{"0", "2", "3"}));
}

// Calls given together (RunAll) are queued together: one transaction, one
// COMMIT; one that fails after writing makes the group run again, each
// call in a savepoint of its own, so that it is undone alone and its
// status is in its place. The next group goes without savepoints again.
TEST_F(GroupCommitTest, CallsGivenTogetherShareOneCommitAndFailAlone) {
  GroupCommit group(&conn_, &mu_, 64);
  std::vector<std::function<absl::Status()>> bodies;
  for (int i = 0; i < 4; ++i) {
    bodies.push_back([&, i] {
      mu_.AssertHeld();
      conn_.Write(std::to_string(i));
      return i == 1 ? absl::FailedPreconditionError("stale") : absl::OkStatus();
    });
  }
  const std::vector<absl::FunctionRef<absl::Status()>> calls(bodies.begin(), bodies.end());
  const std::vector<absl::Status> status = group.RunAll(calls);
  ASSERT_EQ(status.size(), 4u);
  for (int i : {0, 2, 3}) EXPECT_TRUE(status[i].ok()) << i << ": " << status[i];
  EXPECT_EQ(status[1].code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(conn_.commits_, 1);
  EXPECT_EQ(conn_.committed_, (std::vector<std::string>{"0", "2", "3"}));
  EXPECT_EQ(Count(conn_.log_, "ROLLBACK"), 1);  // after 0 and 1 ran
  EXPECT_EQ(Count(conn_.log_, "SAVEPOINT store_call"), 4);
  EXPECT_EQ(Count(conn_.log_, "ROLLBACK TO store_call"), 1);

  conn_.log_.clear();
  EXPECT_TRUE(group
                  .Run([&] {
                    conn_.Write("next");
                    return absl::OkStatus();
                  })
                  .ok());
  EXPECT_EQ(conn_.log_, (std::vector<std::string>{"BEGIN IMMEDIATE", "W:next", "COMMIT"}));
}

// More calls given together than a group holds take as many groups.
TEST_F(GroupCommitTest, CallsGivenTogetherPastAGroupTakeMoreCommits) {
  GroupCommit group(&conn_, &mu_, 3);
  std::vector<std::function<absl::Status()>> bodies;
  for (int i = 0; i < 7; ++i) {
    bodies.push_back([&, i] {
      conn_.Write(std::to_string(i));
      return absl::OkStatus();
    });
  }
  const std::vector<absl::FunctionRef<absl::Status()>> calls(bodies.begin(), bodies.end());
  const std::vector<absl::Status> status = group.RunAll(calls);
  for (const absl::Status& s : status) EXPECT_TRUE(s.ok()) << s;
  EXPECT_EQ(conn_.commits_, 3);  // 3 + 3 + 1
  EXPECT_EQ(conn_.committed_, (std::vector<std::string>{"0", "1", "2", "3", "4", "5", "6"}));
}

// Calls that queue while a group runs join its transaction: one COMMIT for
// all, their bodies in arrival order, a failed one undone alone (the ones
// before it and itself run again, each in a savepoint).
TEST_F(GroupCommitTest, CallsQueuedMeanwhileShareOneCommit) {
  GroupCommit group(&conn_, &mu_, 64);
  absl::Notification first_running, release_first;
  std::vector<absl::Status> status(5);
  std::vector<std::thread> threads;
  std::atomic<int> runs_of_first{0};
  threads.emplace_back([&] {
    status[0] = group.Run([&] {
      conn_.Write("0");
      if (runs_of_first++ == 0) {
        first_running.Notify();
        release_first.WaitForNotification();
      }
      return absl::OkStatus();
    });
  });
  first_running.WaitForNotification();
  for (int i = 1; i < 5; ++i) {
    threads.emplace_back([&, i] {
      status[i] = group.Run([&, i] {
        conn_.Write(std::to_string(i));
        return i == 2 ? absl::AbortedError("two") : absl::OkStatus();
      });
    });
    // One at a time, so that the order of arrival is known.
    while (group.Queued() < static_cast<size_t>(i)) std::this_thread::yield();
  }
  release_first.Notify();
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(conn_.commits_, 1);
  EXPECT_EQ(conn_.committed_, (std::vector<std::string>{"0", "1", "3", "4"}));
  for (int i : {0, 1, 3, 4}) EXPECT_TRUE(status[i].ok()) << i << ": " << status[i];
  EXPECT_EQ(status[2].code(), absl::StatusCode::kAborted);
  std::vector<std::string> writes;
  for (const std::string& line : conn_.log_) {
    if (line.rfind("W:", 0) == 0) writes.push_back(line.substr(2));
  }
  EXPECT_EQ(writes, (std::vector<std::string>{"0", "1", "2", "0", "1", "2", "3", "4"}));
}

TEST_F(GroupCommitTest, AGroupHoldsAtMostMaxCalls) {
  GroupCommit group(&conn_, &mu_, 2);
  absl::Notification first_running, release_first;
  std::vector<std::thread> threads;
  threads.emplace_back([&] {
    EXPECT_TRUE(group
                    .Run([&] {
                      conn_.Write("0");
                      first_running.Notify();
                      release_first.WaitForNotification();
                      return absl::OkStatus();
                    })
                    .ok());
  });
  first_running.WaitForNotification();
  for (int i = 1; i < 5; ++i) {
    threads.emplace_back([&, i] {
      EXPECT_TRUE(group
                      .Run([&, i] {
                        conn_.Write(std::to_string(i));
                        return absl::OkStatus();
                      })
                      .ok());
    });
    while (group.Queued() < static_cast<size_t>(i)) std::this_thread::yield();
  }
  release_first.Notify();
  for (std::thread& t : threads) t.join();
  // 0 and 1 in the first group, then {2, 3} and {4} (or 2 alone and then
  // 3 and 4, as the leaders take them): never more than two calls a commit.
  EXPECT_GE(conn_.commits_, 3);
  EXPECT_EQ(conn_.committed_.size(), 5u);
  int in_transaction = 0;
  for (const std::string& line : conn_.log_) {
    if (line == "BEGIN IMMEDIATE") in_transaction = 0;
    if (line.rfind("W:", 0) == 0) {
      EXPECT_LE(++in_transaction, 2) << "a group of more than two";
    }
  }
}

// When the database ends the transaction by itself, the call that was
// running gets the error, and the calls the transaction held run again in
// a new one, which commits.
TEST_F(GroupCommitTest, AnAbandonedTransactionRunsItsOtherCallsAgain) {
  GroupCommit group(&conn_, &mu_, 64);
  absl::Notification first_running, release_first;
  std::atomic<int> runs_of_first{0};
  std::vector<absl::Status> status(3);
  std::thread first([&] {
    status[0] = group.Run([&] {
      conn_.Write("0");
      if (runs_of_first++ == 0) {
        first_running.Notify();
        release_first.WaitForNotification();
      }
      return absl::OkStatus();
    });
  });
  first_running.WaitForNotification();
  std::thread full([&] {
    status[1] = group.Run([&] {
      conn_.Write("full");
      conn_.AbandonTransaction();
      return absl::ResourceExhaustedError("disk full");
    });
  });
  while (group.Queued() < 1) std::this_thread::yield();
  std::thread last([&] {
    status[2] = group.Run([&] {
      conn_.Write("2");
      return absl::OkStatus();
    });
  });
  while (group.Queued() < 2) std::this_thread::yield();
  release_first.Notify();
  first.join();
  full.join();
  last.join();
  EXPECT_TRUE(status[0].ok()) << status[0];
  EXPECT_EQ(status[1].code(), absl::StatusCode::kResourceExhausted);
  EXPECT_TRUE(status[2].ok()) << status[2];
  EXPECT_EQ(runs_of_first.load(), 2);
  EXPECT_EQ(conn_.committed_, (std::vector<std::string>{"0", "2"}));
  EXPECT_EQ(conn_.commits_, 1);
}

TEST_F(GroupCommitTest, AFailedCommitIsEveryCallsError) {
  GroupCommit group(&conn_, &mu_, 64);
  conn_.fail_next_ = "COMMIT";
  const absl::Status s = group.Run([&] {
    conn_.Write("a");
    return absl::OkStatus();
  });
  EXPECT_EQ(s.code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(s.message(), "fake: COMMIT failed");
  EXPECT_TRUE(conn_.committed_.empty());
  EXPECT_EQ(conn_.log_.back(), "ROLLBACK");
}

TEST_F(GroupCommitTest, AFailedBeginIsTheCallsErrorAndNothingRuns) {
  GroupCommit group(&conn_, &mu_, 64);
  conn_.fail_next_ = "BEGIN IMMEDIATE";
  bool ran = false;
  const absl::Status s = group.Run([&] {
    ran = true;
    return absl::OkStatus();
  });
  EXPECT_EQ(s.code(), absl::StatusCode::kUnavailable);
  EXPECT_FALSE(ran);
}

}  // namespace
}  // namespace clpsweep::server
