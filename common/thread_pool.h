// A fixed set of threads that run posted tasks in the order they were posted.
//
// The coordinator runs its RPC handlers' bodies here rather than on gRPC's
// callback threads: those are few (about one per core) and are also the
// threads that read requests and write replies, so a handler waiting on a
// SQLite commit would stall every other call. With the bodies here, many
// writes wait on the store at once and share its group commits.
#ifndef CLPSWEEP_COMMON_THREAD_POOL_H_
#define CLPSWEEP_COMMON_THREAD_POOL_H_

#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "absl/functional/any_invocable.h"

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
      std::lock_guard<std::mutex> lock(mutex_);
      exit_ = true;
    }
    cv_.notify_all();
    for (std::thread& t : threads_) t.join();
  }

  // Queues task to run on one of the threads. Tasks start in posting order;
  // with more than one thread they may finish in any order.
  void Post(absl::AnyInvocable<void() &&> task) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      tasks_.push_back(std::move(task));
    }
    cv_.notify_one();
  }

  int size() const { return static_cast<int>(threads_.size()); }

 private:
  void Loop() {
    std::unique_lock<std::mutex> lock(mutex_);
    while (true) {
      cv_.wait(lock, [this] { return exit_ || !tasks_.empty(); });
      if (tasks_.empty()) return;  // exit_ with nothing left to run
      absl::AnyInvocable<void()&&> task = std::move(tasks_.front());
      tasks_.pop_front();
      lock.unlock();
      std::move(task)();
      lock.lock();
    }
  }

  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<absl::AnyInvocable<void() &&>> tasks_;  // guarded by mutex_
  bool exit_ = false;                                // guarded by mutex_
  std::vector<std::thread> threads_;
};

}  // namespace clpsweep

#endif  // CLPSWEEP_COMMON_THREAD_POOL_H_
