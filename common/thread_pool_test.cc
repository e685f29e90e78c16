#include "common/thread_pool.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <vector>

#include "gtest/gtest.h"

namespace clpsweep {
namespace {

TEST(ThreadPoolTest, RunsEveryPostedTaskBeforeItIsDestroyed) {
  std::atomic<int> ran{0};
  {
    ThreadPool pool(3);
    for (int i = 0; i < 1000; ++i) pool.Post([&ran] { ran.fetch_add(1); });
  }
  EXPECT_EQ(ran.load(), 1000);
}

TEST(ThreadPoolTest, RunsAsManyTasksAtOnceAsItHasThreads) {
  // Each task waits until `threads` tasks are inside at once: that can only
  // happen if every thread runs one. A pool with fewer threads would wait
  // here until the timeout and fail.
  constexpr int kThreads = 4;
  std::mutex mutex;
  std::condition_variable cv;
  int inside = 0;
  int peak = 0;
  {
    ThreadPool pool(kThreads);
    EXPECT_EQ(pool.size(), kThreads);
    for (int i = 0; i < kThreads; ++i) {
      pool.Post([&] {
        std::unique_lock<std::mutex> lock(mutex);
        ++inside;
        peak = std::max(peak, inside);
        cv.notify_all();
        cv.wait_for(lock, std::chrono::seconds(20), [&] { return inside == kThreads; });
      });
    }
  }
  EXPECT_EQ(peak, kThreads);
}

TEST(ThreadPoolTest, OneThreadRunsTasksInPostingOrder) {
  std::vector<int> order;
  {
    ThreadPool pool(1);
    for (int i = 0; i < 100; ++i) pool.Post([&order, i] { order.push_back(i); });
  }
  ASSERT_EQ(order.size(), 100u);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(order[static_cast<size_t>(i)], i);
}

TEST(ThreadPoolTest, TakesMoveOnlyTasks) {
  auto value = std::make_unique<int>(7);
  int seen = 0;
  {
    ThreadPool pool(1);
    pool.Post([v = std::move(value), &seen]() mutable { seen = *v; });
  }
  EXPECT_EQ(seen, 7);
}

}  // namespace
}  // namespace clpsweep
