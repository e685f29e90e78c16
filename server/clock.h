// Time as the coordinator sees it, injected so tests can move it by hand.
#ifndef CLPSWEEP_SERVER_CLOCK_H_
#define CLPSWEEP_SERVER_CLOCK_H_

#include <atomic>
#include <chrono>

namespace clpsweep::server {

class Clock {
 public:
  virtual ~Clock() = default;
  virtual double Now() = 0;  // Unix seconds
};

class SystemClock : public Clock {
 public:
  double Now() override {
    return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
        .count();
  }
};

// A clock that only moves when told. Thread safe.
class FakeClock : public Clock {
 public:
  explicit FakeClock(double now = 1e9) : now_(now) {}
  double Now() override { return now_.load(); }
  void Advance(double seconds) { now_.store(now_.load() + seconds); }

 private:
  std::atomic<double> now_;
};

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_CLOCK_H_
