// Sample buffers: the recorded joint angles and the velocities of a point,
// written in full before they are read and of the same sizes point after
// point. Two costs of a plain std::vector<double> are avoided:
// - sizing one filled it with zeros before the simulation or the velocity
//   loop wrote the same memory (a tenth of a default 3R point's time);
// - a fresh block costs a page fault per 4 KiB on first touch: 134 MB of
//   joint angles a default 16R point, a third of its simulation on the
//   reference machine, since glibc maps every block of 32 MiB or more afresh
//   and unmaps it when freed; and which smaller blocks glibc reuses depends
//   on the thread's arena. Blocks of kKeptFrom bytes or more are therefore
//   mapped on their own, page-aligned, and the process keeps the last
//   KeptCapacity() freed for the next request of the same size, from any
//   thread (a worker's compute threads are new to its process).
#ifndef CLPSWEEP_ENGINE_SAMPLES_H_
#define CLPSWEEP_ENGINE_SAMPLES_H_

#include <cstddef>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace clpsweep::engine {

namespace samples_internal {

// Blocks of this size or more are kept (see above); smaller ones go to and
// from operator new as std::allocator's do. Every buffer the size of a
// record is above it but for records of a few cycles: once blocks this
// large no longer pass through glibc, its mmap and trim thresholds stop
// rising, and a buffer left to it is unmapped or trimmed when freed and
// faulted in afresh by the next point (a 100-cycle point's velocities and
// transforms, 1.7 MB each, slowed a one-thread batch 2.2 times with 4 MiB).
inline constexpr size_t kKeptFrom = size_t{256} << 10;

void* TakeKept(size_t bytes);                       // a kept block of the size, or a new one
void GiveKept(void* block, size_t bytes) noexcept;  // keeps it; past capacity the oldest goes
size_t KeptCapacity();                              // blocks kept at most: four per hardware thread
size_t KeptCount();                                 // blocks kept now

}  // namespace samples_internal

// std::allocator's behaviour, except that an element constructed without a
// value is default-initialised (left as it is, for a double) instead of
// zeroed, and the largest blocks are kept by the process (above).
template <typename T>
class SampleAllocator {
 public:
  using value_type = T;

  SampleAllocator() noexcept = default;
  template <typename U>
  SampleAllocator(const SampleAllocator<U>&) noexcept {}  // NOLINT: rebinding

  T* allocate(size_t n) {
    if (n > static_cast<size_t>(-1) / sizeof(T)) throw std::bad_array_new_length();
    const size_t bytes = n * sizeof(T);
    if (bytes >= samples_internal::kKeptFrom) {
      return static_cast<T*>(samples_internal::TakeKept(bytes));
    }
    return static_cast<T*>(::operator new(bytes));
  }
  void deallocate(T* p, size_t n) noexcept {
    const size_t bytes = n * sizeof(T);
    if (bytes >= samples_internal::kKeptFrom) {
      samples_internal::GiveKept(p, bytes);
    } else {
      ::operator delete(p);
    }
  }

  template <typename U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
    ::new (static_cast<void*>(p)) U;
  }
  template <typename U, typename... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

template <typename T, typename U>
bool operator==(const SampleAllocator<T>&, const SampleAllocator<U>&) noexcept {
  return true;
}

// A vector of samples whose resize() and sized constructor leave the new
// elements unset: write each one before reading it.
using Samples = std::vector<double, SampleAllocator<double>>;

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_SAMPLES_H_
