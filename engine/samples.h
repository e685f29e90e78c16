// Sample buffers that are written in full before they are read, so that
// sizing one does not first fill it with zeros: for a default 3R point that
// fill was a pass over 33 MB before the simulation wrote the same memory.
#ifndef CLPSWEEP_ENGINE_SAMPLES_H_
#define CLPSWEEP_ENGINE_SAMPLES_H_

#include <memory>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace clpsweep::engine {

// std::allocator, except that an element constructed without a value is
// default-initialised (left as it is, for a double) instead of zeroed.
template <typename T>
class DefaultInitAllocator : public std::allocator<T> {
 public:
  using value_type = T;
  template <typename U>
  struct rebind {
    using other = DefaultInitAllocator<U>;
  };

  DefaultInitAllocator() noexcept = default;
  template <typename U>
  DefaultInitAllocator(const DefaultInitAllocator<U>&) noexcept {}  // NOLINT: rebinding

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
bool operator==(const DefaultInitAllocator<T>&, const DefaultInitAllocator<U>&) noexcept {
  return true;
}

// A vector of samples whose resize() and sized constructor leave the new
// elements unset: write each one before reading it.
using Samples = std::vector<double, DefaultInitAllocator<double>>;

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_SAMPLES_H_
