#include "engine/samples.h"

#include <thread>
#include <utility>

#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

// Just above the size from which blocks are kept.
constexpr size_t kLarge = samples_internal::kKeptFrom / sizeof(double) + 3;

TEST(SamplesTest, BehavesAsAVectorOfDoubles) {
  for (size_t size : {size_t{1000}, kLarge}) {
    Samples a(size);
    for (size_t i = 0; i < a.size(); ++i) a[i] = static_cast<double>(i) * 0.5;
    Samples b = a;  // a copy has the values
    EXPECT_EQ(a, b);
    Samples c = std::move(b);
    EXPECT_EQ(c, a);
    c.resize(10);
    c.push_back(7.0);
    ASSERT_EQ(c.size(), 11u);
    EXPECT_EQ(c[9], 4.5);
    EXPECT_EQ(c[10], 7.0);
  }
  Samples filled(5, 2.0);  // a value given: every element has it
  for (double v : filled) EXPECT_EQ(v, 2.0);
}

TEST(SamplesTest, ALargeBlockFreedByAThreadServesItsNextRequestOfThatSize) {
  const double* first;
  {
    Samples a(kLarge);
    a[0] = 1.0;
    first = a.data();
  }
  {
    Samples b(kLarge);  // the same size: the kept block
    EXPECT_EQ(b.data(), first);
    b[kLarge - 1] = 2.0;  // all of it usable
  }
  {
    Samples other(kLarge + 1);  // another size: not that block, which is still kept
    EXPECT_NE(other.data(), first);
  }
}

TEST(SamplesTest, AnotherThreadDoesNotGetThisThreadsBlocks) {
  const double* mine;
  {
    Samples a(kLarge);
    mine = a.data();
  }
  const double* theirs = nullptr;
  std::thread t([&] {
    Samples b(kLarge);
    b[0] = 3.0;
    theirs = b.data();
  });
  t.join();
  EXPECT_NE(theirs, mine);
  Samples again(kLarge);
  EXPECT_EQ(again.data(), mine);
}

TEST(SamplesTest, KeepsTheTwoMostRecentBlocks) {
  const double* blocks[3];
  {
    Samples s[3];
    for (int i = 0; i < 3; ++i) {
      s[i].resize(kLarge + static_cast<size_t>(i));
      blocks[i] = s[i].data();
    }
  }  // destroyed in reverse: sizes 2, 1, 0; the blocks of 1 and 0 stay kept
  Samples zero(kLarge);
  EXPECT_EQ(zero.data(), blocks[0]);
  Samples one(kLarge + 1);
  EXPECT_EQ(one.data(), blocks[1]);
}

}  // namespace
}  // namespace clpsweep::engine
