// What the lockstep kernels share with engine/lockstep.cc: the lanes' state
// as a structure of arrays, and the table of compiled kernels of one
// instruction set. Internal to the engine; engine/lockstep.h is the API.
//
// This header is included by the translation units built for wider vector
// units (lockstep_avx2.cc, lockstep_avx512.cc), so it defines types and
// constants only: an inline function here would be compiled once per
// instruction set, and the linker could keep the AVX copy for every caller.
#ifndef CLPSWEEP_ENGINE_LOCKSTEP_INTERNAL_H_
#define CLPSWEEP_ENGINE_LOCKSTEP_INTERNAL_H_

#include <cstdint>

namespace clpsweep::engine::lockstep_internal {

// Copies of kMaxJoints (arm.h), kTrigAnchor and kMaxSeriesTurn
// (kinematics.h) and kSingularDet (simulate.h), whose headers the vector
// translation units do not include; lockstep.cc asserts that they agree.
inline constexpr int kJoints = 64;
inline constexpr int64_t kAnchor = 64;
inline constexpr double kMaxTurn = 1.0 / 32;
inline constexpr double kSingular = 1e-10;

// Lanes of one batch at most: two AVX-512 vectors.
inline constexpr int kMaxLanes = 16;

// Every lane's run, the constants and the state of Trajectory's kernel
// (simulate.cc) one lane per column: row j of q holds q_j of every lane.
// A kernel call reads and writes lanes [0, lanes) of it; bit l of a mask is
// lane l.
struct alignas(64) LaneData {
  alignas(64) double links[kJoints][kMaxLanes];  // l_j, m
  alignas(64) double q[kJoints][kMaxLanes];      // q_n, rad
  alignas(64) double ct[kJoints][kMaxLanes];     // cos th_j of q_n, when carried
  alignas(64) double st[kJoints][kMaxLanes];     // sin th_j
  alignas(64) double r[kMaxLanes];               // the circle's centre, m
  alignas(64) double rho[kMaxLanes];             // its radius, m
  alignas(64) double w0[kMaxLanes];              // rad/s
  alignas(64) double dt[kMaxLanes];              // s
  alignas(64) double damping[kMaxLanes];         // lambda^2 for DLS, else 0; m^2
  alignas(64) double gain[kMaxLanes];            // GP k0
  alignas(64) double ref_cos_minus_1[kMaxLanes];  // cos(w0 dt) - 1
  alignas(64) double ref_sin[kMaxLanes];          // sin(w0 dt)
  alignas(64) double ref_c[kMaxLanes];            // cos w0 t_n
  alignas(64) double ref_s[kMaxLanes];            // sin w0 t_n
  alignas(64) double x_now0[kMaxLanes];           // x_ref(t_n), m
  alignas(64) double x_now1[kMaxLanes];
  alignas(64) int64_t n[kMaxLanes];               // the sample reached

  // The sinks of one call. Lane l's q_j at the call's step s goes to
  // column[l][j * stride[l] + s * column_step[l]]; a lane that records
  // nothing writes into `scratch` with a step of 0. The window sums are
  // added to for every lane (for a lane without sums the caller discards
  // them); their counts are the caller's, which knows the steps run.
  double* column[kMaxLanes];
  int64_t stride[kMaxLanes];
  int64_t column_step[kMaxLanes];
  alignas(64) double error2_max[kMaxLanes];
  alignas(64) double det_min[kMaxLanes];
  alignas(64) double det_max[kMaxLanes];
  alignas(64) double mu_sum[kMaxLanes];
  alignas(64) double lambda_min_sum[kMaxLanes];
  alignas(64) double lambda_max_sum[kMaxLanes];
  alignas(64) double scratch[kJoints];

  int joints = 0;
  uint32_t active = 0;   // lanes that run
  uint32_t carried = 0;  // lanes whose ct, st are those of q_n
  uint32_t olp = 0;      // lanes under OLP: the error is the reference's step
  uint32_t gp = 0;       // lanes under GP: the null-space gradient term
  // Out: lanes that stopped in the call, at sample n, SINGULAR or, in
  // `diverged`, DIVERGED; they are no longer active.
  uint32_t stopped = 0;
  uint32_t diverged = 0;
};

// A kernel: advances the active lanes of `data` by up to `steps` samples
// (each from its own n), ending early after a sample at which a lane
// stopped. Returns the steps every lane still active took.
using KernelFn = int64_t (*)(LaneData& data, int64_t steps);

// The joint counts with a kernel of their own (those of simulate.cc), and
// the index of the one for any other count.
inline constexpr int kFixedJoints[] = {2, 3, 4, 5, 6, 7, 8, 16};
inline constexpr int kKernelSlots = 9;
inline constexpr int kMaxGroups = 2;  // vectors per lane quantity: 1 or 2

// The kernels of one instruction set, by [slot][groups - 1][gp][trace]:
// `gp` when any lane runs GP, `trace` when any lane records or sums.
struct KernelTable {
  int width = 0;  // doubles per vector
  KernelFn run[kKernelSlots][kMaxGroups][2][2] = {};
};

// Each defined in the translation unit of its instruction set.
const KernelTable& BaselineKernels();
const KernelTable& Avx2Kernels();
const KernelTable& Avx512Kernels();

}  // namespace clpsweep::engine::lockstep_internal

#endif  // CLPSWEEP_ENGINE_LOCKSTEP_INTERNAL_H_
