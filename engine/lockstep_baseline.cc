// The lockstep kernels for the baseline instruction set (SSE2 on x86-64),
// which every CPU the build targets has: the path taken when no wider one
// is there, and the one every other path is tested against.
#include <immintrin.h>

#include <cfloat>
#include <cmath>
#include <cstdint>

#include "engine/lockstep_internal.h"

namespace clpsweep::engine::lockstep_internal {
namespace baseline {
namespace {
#include "engine/lockstep_kernel.inc"
}  // namespace
}  // namespace baseline

const KernelTable& BaselineKernels() {
  static const KernelTable table = baseline::MakeTable();
  return table;
}

}  // namespace clpsweep::engine::lockstep_internal
