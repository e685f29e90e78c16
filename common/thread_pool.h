// A fixed set of threads that run posted tasks in the order they were posted.
//
// The coordinator runs its RPC handlers' bodies here rather than on gRPC's
// callback threads: those are few (about one per core) and are also the
// threads that read requests and write replies, so a handler waiting on a
// SQLite commit would stall every other call. With the bodies here, many
// writes wait on the store at once and share its group commits.
#ifndef CLPSWEEP_COMMON_THREAD_POOL_H_
#define CLPSWEEP_COMMON_THREAD_POOL_H_

#include <deque>
#include <thread>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/functional/any_invocable.h"
#include "absl/synchronization/mutex.h"

namespace clpsweep {

class ThreadPool {
 public:
  // threads >= 1.
  explicit ThreadPool(int threads) {
    threads_.reserve(static_cast<size_t>(threads));
    for (int i = 0; i < threads; ++i) threads_.emplace_back([this] { Loop(); });
  }

  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  // Runs every task already posted, then joins the threads.
  ~ThreadPool() {
    {
      absl::MutexLock lock(&mutex_);
      exit_ = true;
    }
    cv_.SignalAll();
    for (std::thread& t : threads_) t.join();
  }

  // Queues task to run on one of the threads. Tasks start in posting order;
  // with more than one thread they may finish in any order.
  void Post(absl::AnyInvocable<void() &&> task) {
    {
      absl::MutexLock lock(&mutex_);
      tasks_.push_back(std::move(task));
    }
    cv_.Signal();
  }

  int size() const { return static_cast<int>(threads_.size()); }

 private:
  void Loop() {
    absl::MutexLock lock(&mutex_);
    while (true) {
      while (!exit_ && tasks_.empty()) cv_.Wait(&mutex_);
      if (tasks_.empty()) return;  // exit_ with nothing left to run
      absl::AnyInvocable<void()&&> task = std::move(tasks_.front());
      tasks_.pop_front();
      mutex_.Unlock();
      std::move(task)();
      mutex_.Lock();
    }
  }

  absl::Mutex mutex_;
  absl::CondVar cv_;
  std::deque<absl::AnyInvocable<void() &&>> tasks_ ABSL_GUARDED_BY(mutex_);
  bool exit_ ABSL_GUARDED_BY(mutex_) = false;
  std::vector<std::thread> threads_;
};

}  // namespace clpsweep

#endif  // CLPSWEEP_COMMON_THREAD_POOL_H_
