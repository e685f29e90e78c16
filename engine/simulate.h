// The trajectory of one arm under one redundancy resolver (SPEC section 3).
//
// One step per sample, t_n = n dt. The caller chooses which samples are kept
// (the analysis window) so memory is bounded by what the analyses need:
// k x (window + 1) doubles, nothing for the transient.
#ifndef CLPSWEEP_ENGINE_SIMULATE_H_
#define CLPSWEEP_ENGINE_SIMULATE_H_

#include <cstdint>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "engine/arm.h"
#include "engine/excitation.h"
#include "engine/samples.h"

namespace clpsweep::engine {

enum class ResolverKind {
  kClp,  // closed-loop pseudoinverse (the paper's (14), Fig. 2)
  kOlp,  // open-loop pseudoinverse
  kDls,  // damped least squares, closed loop
  kGp,   // CLP plus gradient projection of the manipulability
};

absl::string_view ResolverName(ResolverKind kind);                   // "clp", "olp", "dls", "gp"
absl::StatusOr<ResolverKind> ParseResolver(absl::string_view name);  // any case

struct ResolverOptions {
  ResolverKind kind = ResolverKind::kClp;
  double dls_lambda = 0.01;  // DLS damping lambda, m
  double gp_gain = 0.1;      // GP k0, rad per (m^2/rad) per step
};

// InvalidArgument when lambda or k0 is not finite and > 0.
absl::Status ValidateResolver(const ResolverOptions& options);

// x_ref(t) = (r + rho cos(w0 t), rho sin(w0 t)), m.
struct CircleReference {
  double r = 1.0;    // m
  double rho = 0.1;  // m
  double w0 = 3.0;   // rad/s

  Eigen::Vector2d At(double t) const;
};

// det(J J^T) at or below this (m^4) stops a run as SINGULAR.
inline constexpr double kSingularDet = 1e-10;

// Which instantiation of the step runs. kAuto takes a fixed-size kernel for
// the small arms it has one for, the dynamic one otherwise; kDynamic forces
// the dynamic one (for tests and benchmarks: the bits are the same).
enum class Kernel { kAuto, kDynamic };

struct SimulationRequest {
  Arm arm;
  CircleReference reference;
  ResolverOptions resolver;
  double dt = 0.001;       // s
  std::vector<double> q0;  // k initial joint angles, rad
  // Samples n in [window_start, window_start + window_samples) are the
  // analysis window; q is also kept at n = window_start + window_samples so
  // that every window sample has its velocity qd_n = (q_{n+1} - q_n) / dt.
  int64_t window_start = 0;
  int64_t window_samples = 0;
  bool record_q = true;  // false: window statistics only
  // Added to one channel of x_ref: empty, or one value per sample for
  // n = 0 .. window_start + window_samples.
  absl::Span<const double> excitation;
  Channel excitation_channel = Channel::kX;
  Kernel kernel = Kernel::kAuto;
};

// InvalidArgument for any request the simulation cannot run.
absl::Status ValidateSimulationRequest(const SimulationRequest& request);

enum class RunStatus { kOk, kSingular, kDiverged };
absl::string_view RunStatusName(RunStatus status);  // "OK", "SINGULAR", "DIVERGED"

// Statistics over the window samples (q_n for n in the window).
struct WindowStats {
  double tracking_error_max = 0;               // max |x_ref(t_n) - f(q_n)|, m
  double mu_min = 0, mu_mean = 0, mu_max = 0;  // manipulability, m^2
  double lambda_min_mean = 0;                  // mean of the smaller eigenvalue of J J^T, m^2
  double lambda_max_mean = 0;                  // mean of the larger one, m^2
};

struct SimulationResult {
  RunStatus status = RunStatus::kOk;
  // For SINGULAR and DIVERGED: the first sample at which the run stopped.
  int64_t stop_sample = -1;
  double stop_time = 0;  // s
  WindowStats stats;     // valid only when status == kOK
  int joints = 0;
  int64_t stride = 0;  // window_samples + 1 when q was recorded
  // Joint-major: q[j * stride + s] = q_j at sample window_start + s, rad.
  // Every element is set when status == kOk; q is empty otherwise.
  Samples q;

  absl::Span<const double> joint(int j) const {
    return absl::MakeConstSpan(q.data() + j * stride, stride);
  }
};

// Runs the request. A run that meets a singular posture or diverges is
// data, reported in the result's status; the returned Status is an error only
// for an invalid request. Allocates the recorded q once, before the loop;
// throws nothing but std::bad_alloc.
absl::StatusOr<SimulationResult> Simulate(const SimulationRequest& request);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_SIMULATE_H_
