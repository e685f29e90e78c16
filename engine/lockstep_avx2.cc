// The lockstep kernels for AVX2: four lanes a vector. Built with -mavx2 and
// nothing more (no -mfma: a fused multiply-add would change bits), and
// called only when the CPU has AVX2 (lockstep.cc). Everything compiled
// here is in an anonymous namespace, so no function built for AVX2 can be
// linked into a baseline caller.
#include <immintrin.h>

#include <cfloat>
#include <cmath>
#include <cstdint>

#include "engine/lockstep_internal.h"

#if !defined(__AVX2__) || defined(__FMA__)
#error "lockstep_avx2.cc is built with -mavx2 and without -mfma"
#endif

namespace clpsweep::engine::lockstep_internal {
namespace avx2 {
namespace {
#include "engine/lockstep_kernel.inc"
}  // namespace
}  // namespace avx2

const KernelTable& Avx2Kernels() {
  static const KernelTable table = avx2::MakeTable();
  return table;
}

}  // namespace clpsweep::engine::lockstep_internal
