// One sweep point: its full specification and every metric computed for it
// (docs/MODEL.md sections 2-5). This is the unit the service stores, caches and
// hands to workers.
#ifndef CLPSWEEP_ENGINE_POINT_H_
#define CLPSWEEP_ENGINE_POINT_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "engine/arm.h"
#include "engine/boxdim.h"
#include "engine/excitation.h"
#include "engine/fit.h"
#include "engine/freqresp.h"
#include "engine/lyapunov.h"
#include "engine/settle.h"
#include "engine/simulate.h"
#include "engine/spectrum.h"

namespace clpsweep::engine {

// Which analyses a point runs on top of the scalar metrics (tracking error,
// manipulability, drift, dim_L and DC are always computed: they cost nothing
// beyond the simulation).
struct AnalysisOptions {
  bool dimensions = true;   // dim_C per joint
  bool spectrum = true;     // |X_i| against w/w0
  bool phase_plane = true;  // the decimated (q_i, qd_i) curve
  BoxCountOptions box;
  SpectrumOptions spectrum_options;
  int64_t phase_plane_points = 20000;  // at most this many points per joint
  // dim_L is also computed over this many equal blocks of the window, whose
  // spread is its uncertainty (docs/MODEL.md section 4). 2 .. kMaxDimLBlocks.
  int dim_l_blocks = 10;
  // The Lyapunov spectrum of the resolver's map along the window (off by
  // default: it costs about k + 1 simulations; docs/MODEL.md section 4b).
  bool lyapunov = false;
  LyapunovOptions lyapunov_options;  // m, blocks and convergence points
};

inline constexpr int kMaxDimLBlocks = 1000;
// Bounds on what one point's LYAPUNOV stores: blocks and convergence points.
inline constexpr int kMaxLyapunovBlocks = 1000;
inline constexpr int kMaxConvergencePoints = 10000;

// The frequency-response experiment of docs/MODEL.md section 5 (off when the
// excitation kind is kNone).
struct ResponseExperiment {
  ExcitationOptions excitation;
  ResponseOptions response;
  bool fit = true;  // fit (21) to each joint's measured |G|
  // The record's length in cycles; 0: the point's cycles (Nc). The doublet
  // response has no low-frequency plateau, so its fitted alpha depends on it
  // (docs/REPRODUCTION.md).
  int record_cycles = 0;
};

struct PointSpec {
  Arm arm = EqualArm(3);
  ResolverOptions resolver;
  double r = 1.0, rho = 0.1, w0 = 3.0;  // m, m, rad/s
  double dt = 0.001;                    // s
  TransientOptions transient;           // docs/MODEL.md section 3b: SETTLE by default
  int cycles = 500;                     // Nc
  std::vector<double> q0;               // empty: the arc posture
  AnalysisOptions analyses;
  ResponseExperiment experiment;
};

// Upper bounds on a point, so one request cannot ask for unbounded work.
inline constexpr int kMaxCycles = 100000;  // Nc, and Nt too
inline constexpr int64_t kMaxSamples = int64_t{1} << 30;
// Physical caps: no arm of at most kMaxJoints links of kMaxLinkLength reaches
// farther than kMaxReach (r and rho, m), and a circle followed faster than
// kMaxW0 (rad/s) or sampled less often than every kMaxDt (s) is not a
// trajectory these arms follow. Each is checked before any arithmetic on the
// value, so none can overflow.
inline constexpr double kMaxReach = kMaxJoints * kMaxLinkLength;
inline constexpr double kMaxW0 = 1e4;
inline constexpr double kMaxDt = 1.0;

// OK when the point can be run: a valid arm, reachable (r, rho), positive
// finite w0 and dt, valid transient options, 1 <= Nc <= kMaxCycles, at most
// kMaxSamples samples in the longest transient and the window, the physical
// caps above, valid analysis and experiment options, q0 empty or one finite
// angle per joint. InvalidArgument naming the first offence (and the cap,
// for a value past one) otherwise.
absl::Status ValidatePointSpec(const PointSpec& spec);

// What ValidatePointSpec checks, but whether the arm reaches the circle
// (CheckCircle instead of CheckReachable). A spec that passes this and fails
// ValidatePointSpec is valid but unreachable, and that error says why.
absl::Status ValidatePointSpecBesidesReach(const PointSpec& spec);

// kUnreachable: the arm cannot reach the point's circle, so it was never run
// (a sweep that skips such points stores them so, error the reason).
enum class PointStatus { kOk, kSingular, kDiverged, kFailed, kUnreachable };
absl::string_view PointStatusName(PointStatus status);  // "OK", "SINGULAR", ...

struct PhasePlane {
  std::vector<double> q;   // rad
  std::vector<double> qd;  // rad/s
};

struct JointResponse {
  std::vector<ResponseBand> bands;   // the measured G per band
  std::optional<FractionalFit> fit;  // (21); empty if the fit failed or was off
  std::string fit_error;             // why the fit is empty
};

struct JointMetrics {
  double drift = 0;                   // mean |q_i(m+1) - q_i(m)| per cycle, rad
  double dc = 0;                      // |X_i(0)| = |mean qd_i|, rad/s
  std::optional<BoxDimension> dim_c;  // with its (eps, N) pairs and R^2
  std::optional<Spectrum> spectrum;
  std::optional<PhasePlane> phase_plane;
  std::optional<JointResponse> response;
};

// A statistic over equal blocks of the window, and its spread.
struct BlockSpread {
  std::vector<double> values;        // one per block, in order
  double min = 0, max = 0, std = 0;  // std: the sample standard deviation (n - 1)
};

// The LYAPUNOV analysis: the spectrum per step, with the scales to per second
// and per cycle (so every form is exact from what is stored).
struct LyapunovResult {
  LyapunovSpectrum spectrum;    // per step (ln a step), block_std and convergence too
  double step_seconds = 0;      // dt, s
  double steps_per_cycle = 0;   // 2 pi / (w0 dt)
  double PerSecond(double per_step) const { return per_step / step_seconds; }
  double PerCycle(double per_step) const { return per_step * steps_per_cycle; }
  std::vector<double> ExponentsPerSecond() const;
  std::vector<double> ExponentsPerCycle() const;
};

struct PointResult {
  PointStatus status = PointStatus::kFailed;
  std::string error;       // for FAILED, SINGULAR and DIVERGED: what happened
  double stop_time = 0;    // for SINGULAR and DIVERGED: when, s
  std::vector<double> q0;  // the initial posture used, rad

  double tracking_error_max = 0;               // m
  double mu_min = 0, mu_mean = 0, mu_max = 0;  // m^2
  double drift_norm = 0;                       // mean |q(m+1) - q(m)|_2 per cycle, rad
  int drift_cycles = 0;                        // Poincare differences averaged
  double lambda1 = 0, lambda2 = 0;             // means of the eigenvalues of J J^T, m^2
  std::optional<double> dim_l;                 // (19); empty with a reason when undefined
  std::string dim_l_reason;
  // dim_L over equal blocks of the window; empty when a block's is undefined.
  std::optional<BlockSpread> dim_l_blocks;

  // The transient (docs/MODEL.md section 3b).
  int transient_cycles = 0;            // cycles run before the window
  bool settled = false;                // d_m <= tolerance for settle_cycles cycles
  Regime regime = Regime::kUnsettled;  // PERIODIC, CHAOTIC or UNSETTLED
  std::optional<double> settle_step;   // the last d_m seen, rad; empty: none was
  std::vector<double> settle_steps;    // d_1, d_2, ..., rad

  std::vector<JointMetrics> joints;

  // LYAPUNOV, when it was asked for.
  std::optional<LyapunovResult> lyapunov;
};

// Runs every analysis of `spec`. Never fails as a call: an invalid spec or an
// analysis error gives status FAILED with the reason, a singular or divergent
// run SINGULAR or DIVERGED; no metric is ever NaN. Safe to call from many
// threads at once; throws nothing but std::bad_alloc.
PointResult RunPoint(const PointSpec& spec);

// The drift of docs/MODEL.md section 4: q sampled at t = m 2 pi / w0, for the section
// times inside the recorded window, by cubic interpolation between samples
// (linear within one sample of the window's edges; see point.cc for why
// plain linear interpolation is not enough); returns
// the mean |dq| per joint and writes the mean norm and count. Exposed for
// tests.
// REQUIRES: sim recorded q; window_start, dt and w0 those of the run.
std::vector<double> PoincareDrift(const SimulationResult& sim, int64_t window_start, double dt,
                                  double w0, double* norm, int* cycles);

// The dim_L of (19) from the eigenvalue means; InvalidArgument with the reason
// when lambda2 == 1 (ln lambda2 == 0) or either is not positive.
absl::StatusOr<double> LyapunovDimension(double lambda1, double lambda2);

// dim_L of each block from its window sums, with their spread; empty when a
// block's dim_L is undefined. REQUIRES: at least 2 blocks, each with count >= 1.
std::optional<BlockSpread> BlockLyapunovDimensions(absl::Span<const WindowSums> blocks);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_POINT_H_
