#include "client/progress.h"

#include "gtest/gtest.h"

namespace clpsweep::client {
namespace {

TEST(PaceTest, RateAndTimeLeftFromThePointsDoneWhileWatched) {
  // 30 points in 10 s since the watch began at 20 of 100: 3/s, 50 left.
  EXPECT_EQ(Pace(20, 50, 100, 10.0, false), "3.0/s ETA 17s");
  // The time left is rounded up: 1 point at 3/s is not "0s".
  EXPECT_EQ(Pace(20, 99, 100, 10.0 * 79 / 30, false), "3.0/s ETA 1s");
}

TEST(PaceTest, UnknownBeforeAPointIsDoneOrInTheFirstMoments) {
  EXPECT_EQ(Pace(20, 20, 100, 30.0, false), "-/s ETA ?");  // none done while watched
  EXPECT_EQ(Pace(0, 5, 100, 0.1, false), "-/s ETA ?");     // too soon to tell
}

TEST(PaceTest, AnEndedSweepShowsItsRateAndDuration) {
  EXPECT_EQ(Pace(0, 21, 21, 0.3, true), "70.0/s in 0.3s");
  // Watched only after it had ended (every point cached, say): no rate.
  EXPECT_EQ(Pace(21, 21, 21, 0.01, true), "in 0.0s");
}

}  // namespace
}  // namespace clpsweep::client
