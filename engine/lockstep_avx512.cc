// The lockstep kernels for AVX-512: eight lanes a vector. Built with
// -mavx512f -mavx512dq and nothing more (no -mfma, which AVX-512F's own
// fused instructions would otherwise be chosen under: -ffp-contract=off and
// the kernel's separate multiplies and adds keep them out), and called only
// when the CPU has both (lockstep.cc). As in lockstep_avx2.cc, everything
// here is in an anonymous namespace.
#include <immintrin.h>

#include <cfloat>
#include <cmath>
#include <cstdint>

#include "engine/lockstep_internal.h"

#if !defined(__AVX512F__)
#error "lockstep_avx512.cc is built with -mavx512f"
#endif

namespace clpsweep::engine::lockstep_internal {
namespace avx512 {
namespace {
#include "engine/lockstep_kernel.inc"
}  // namespace
}  // namespace avx512

const KernelTable& Avx512Kernels() {
  static const KernelTable table = avx512::MakeTable();
  return table;
}

}  // namespace clpsweep::engine::lockstep_internal
