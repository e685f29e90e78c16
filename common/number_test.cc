#include "common/number.h"

#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

#include "gtest/gtest.h"

namespace clpsweep {
namespace {

TEST(RoundTripTest, ShortestDecimals) {
  EXPECT_EQ(RoundTrip(0.3), "0.3");
  EXPECT_EQ(RoundTrip(0.1 + 0.2), "0.30000000000000004");
  EXPECT_EQ(RoundTrip(3.0), "3");
  EXPECT_EQ(RoundTrip(-0.0), "-0");
  EXPECT_EQ(RoundTrip(1e-7), "1e-07");
  EXPECT_EQ(RoundTrip(std::numeric_limits<double>::denorm_min()), "5e-324");
  EXPECT_EQ(RoundTrip(std::numeric_limits<double>::infinity()), "inf");
}

// Every double reads back bit for bit, random bit patterns included.
TEST(RoundTripTest, ReadsBackToTheSameBits) {
  std::mt19937_64 rng(3);
  for (int i = 0; i < 100000; ++i) {
    const double v = std::bit_cast<double>(rng());
    if (!std::isfinite(v)) continue;
    const std::string text = RoundTrip(v);
    double back = 0;
    const auto result = std::from_chars(text.data(), text.data() + text.size(), back);
    ASSERT_EQ(result.ec, std::errc()) << text;
    ASSERT_EQ(std::bit_cast<uint64_t>(back), std::bit_cast<uint64_t>(v)) << text;
  }
}

}  // namespace
}  // namespace clpsweep
