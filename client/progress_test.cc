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

TEST(ProgressTest, CountsEveryStatusApart) {
  // fig4's ending: 168 done, one of them the SINGULAR 2R point at r = 0.1.
  v1::SweepStatus s;
  s.set_points_total(168);
  s.set_points_done(168);
  s.set_points_singular(1);
  s.set_points_cached(4);
  const PointCounts c = CountsOf(s);
  EXPECT_EQ(c.ok, 167);
  EXPECT_EQ(CountsText(c), "167 OK, 1 SINGULAR, 0 DIVERGED, 0 FAILED");
  EXPECT_EQ(ProgressLine(7, c, "in 3.0s", "DONE"),
            "sweep 7: DONE 168/168 points (167 OK, 1 SINGULAR, 0 DIVERGED, 0 FAILED; 4 cached) "
            "in 3.0s");
  s.set_points_diverged(2);
  s.set_points_failed(3);
  EXPECT_EQ(CountsText(CountsOf(s)), "162 OK, 1 SINGULAR, 2 DIVERGED, 3 FAILED");
  // The holes of a sweep that skips unreachable points are done, not OK,
  // and said once there are any.
  s.set_points_unreachable(10);
  const PointCounts holes = CountsOf(s);
  EXPECT_EQ(holes.ok, 152);
  EXPECT_EQ(holes.unreachable, 10);
  EXPECT_EQ(CountsText(holes), "152 OK, 1 SINGULAR, 2 DIVERGED, 3 FAILED, 10 UNREACHABLE");
  EXPECT_NE(ProgressBar(holes, "in 1.0s", "DONE", 200).find(" UNREACHABLE 10 "),
            std::string::npos);
}

TEST(ProgressTest, TheBarRedrawsOneLineThatFitsTheTerminal) {
  PointCounts c;
  c.total = 168;
  c.done = 84;
  c.ok = 83;
  c.singular = 1;
  const std::string bar = ProgressBar(c, "3.2/s ETA 27s", "RUNNING", 120);
  EXPECT_EQ(bar,
            "\r[###############...............] 84/168 OK 83 SINGULAR 1  3.2/s ETA 27s  RUNNING"
            "\033[K");
  // No newline: the next one overwrites it.
  EXPECT_EQ(bar.find('\n'), std::string::npos);
  // A narrower terminal gets a shorter bar, and the line stays within it
  // ("\r" and "\033[K" print nothing); the bar keeps 10 cells at least.
  const std::string narrow = ProgressBar(c, "3.2/s ETA 27s", "RUNNING", 70);
  EXPECT_LE(narrow.size() - 1 - 3, 69u);
  EXPECT_EQ(narrow.substr(0, 22), "\r[#########..........]");
  EXPECT_EQ(ProgressBar(c, "3.2/s ETA 27s", "RUNNING", 20).substr(0, 13), "\r[#####.....]");
  // Statuses with no point stay out of the bar.
  c.singular = 0;
  c.ok = 84;
  EXPECT_EQ(ProgressBar(c, "-/s ETA ?", "RUNNING", 200).find("SINGULAR"), std::string::npos);
}

}  // namespace
}  // namespace clpsweep::client
