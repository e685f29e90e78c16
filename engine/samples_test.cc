#include "engine/samples.h"

#include <cstdint>
#include <thread>
#include <utility>
#include <vector>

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

TEST(SamplesTest, ALargeBlockFreedServesTheNextRequestOfThatSize) {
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
    Samples other(kLarge + 4096);  // another size: not that block, still kept
    EXPECT_NE(other.data(), first);
  }
  Samples again(kLarge);
  EXPECT_EQ(again.data(), first);
}

TEST(SamplesTest, LargeBlocksStartOnAPage) {
  // As fftw_malloc's blocks are aligned at least: the spectrum's kept plans
  // run on these.
  Samples a(kLarge);
  EXPECT_EQ(reinterpret_cast<uintptr_t>(a.data()) % 4096, 0u);
}

TEST(SamplesTest, ABlockFreedByOneThreadServesAnother) {
  // A worker's compute threads are new to the process; the blocks of the
  // threads before them are theirs to take.
  const double* theirs = nullptr;
  std::thread t([&] {
    Samples b(kLarge);
    b[0] = 3.0;
    theirs = b.data();
  });
  t.join();
  Samples mine(kLarge);
  EXPECT_EQ(mine.data(), theirs);
}

TEST(SamplesTest, KeepsTheMostRecentBlocksUpToItsCapacity) {
  const size_t capacity = samples_internal::KeptCapacity();
  ASSERT_GE(capacity, 2u);
  // Sizes a page apart, so that no two share a block.
  auto size = [](size_t i) { return kLarge + i * (4096 / sizeof(double)); };
  std::vector<const double*> blocks;
  {
    std::vector<Samples> s(capacity + 1);
    for (size_t i = 0; i < s.size(); ++i) {
      s[i].resize(size(i));
      s[i][size(i) - 1] = 1.0;
      blocks.push_back(s[i].data());
    }
    for (Samples& freed : s) Samples().swap(freed);  // block 0 first: the oldest, dropped
  }
  EXPECT_EQ(samples_internal::KeptCount(), capacity);
  for (size_t i = capacity; i >= 1; --i) {
    Samples again(size(i));
    EXPECT_EQ(again.data(), blocks[i]) << i;
  }
}

}  // namespace
}  // namespace clpsweep::engine
