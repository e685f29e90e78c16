// Storage of n doubles for code compiled for a size: on the stack when the
// size N (> 0) is known when compiled, a vector sized at run time when N is
// kAnyJoints. The engine's kernels that are templates over the joint count
// (engine/tangent.h, engine/benettin.h) keep their per-joint values in it.
#ifndef CLPSWEEP_ENGINE_JOINT_VALUES_H_
#define CLPSWEEP_ENGINE_JOINT_VALUES_H_

#include <array>
#include <cstddef>
#include <type_traits>
#include <vector>

namespace clpsweep::engine {

// A size (a joint count) not known when compiled: taken at run time.
inline constexpr int kAnyJoints = -1;

template <int N, class T = double>
using JointValues = std::conditional_t<(N > 0), std::array<T, (N > 0 ? N : 1)>, std::vector<T>>;

// Sets every value to `value`; a vector gets n of them (an array has N).
template <int N, class T>
void SizeTo(JointValues<N, T>& v, size_t n, T value = T()) {
  if constexpr (N > 0) {
    v.fill(value);
  } else {
    v.assign(n, value);
  }
}

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_JOINT_VALUES_H_
