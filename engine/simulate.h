// The trajectory of one arm under one redundancy resolver (docs/MODEL.md section 3).
//
// One step per sample, t_n = n dt. The caller chooses which samples are kept
// (the analysis window) so memory is bounded by what the analyses need:
// k x (window + 1) doubles, nothing for the transient.
#ifndef CLPSWEEP_ENGINE_SIMULATE_H_
#define CLPSWEEP_ENGINE_SIMULATE_H_

#include <cstdint>
#include <limits>
#include <memory>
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

// A run's inputs, without the choice of which samples are kept.
struct TrajectoryRequest {
  Arm arm;
  CircleReference reference;
  ResolverOptions resolver;
  double dt = 0.001;       // s
  std::vector<double> q0;  // k initial joint angles, rad
  // Added to one channel of x_ref(t_n) for n < excitation.size(); beyond it
  // the reference alone. The span must outlive the run.
  absl::Span<const double> excitation;
  Channel excitation_channel = Channel::kX;
  Kernel kernel = Kernel::kAuto;
};

// InvalidArgument for any trajectory that cannot be run.
absl::Status ValidateTrajectoryRequest(const TrajectoryRequest& request);

struct SimulationRequest : TrajectoryRequest {
  // Samples n in [window_start, window_start + window_samples) are the
  // analysis window; q is also kept at n = window_start + window_samples so
  // that every window sample has its velocity qd_n = (q_{n+1} - q_n) / dt.
  int64_t window_start = 0;
  int64_t window_samples = 0;
  bool record_q = true;  // false: window statistics only
  // The excitation, when given, covers n = 0 .. window_start + window_samples.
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

// The running sums behind WindowStats, over the samples handed to them;
// sums of consecutive segments merge into the sums of the whole.
struct WindowSums {
  int64_t count = 0;
  double error2_max = 0;  // max |x_ref - f(q)|^2, m^2
  double det_min = std::numeric_limits<double>::infinity(), det_max = 0;  // det(J J^T), m^4
  double mu_sum = 0, lambda_min_sum = 0, lambda_max_sum = 0;

  void Merge(const WindowSums& other);
  // The statistics of the samples summed. REQUIRES: count > 0.
  WindowStats Stats() const;
};

// What a segment of a run keeps of each sample q_n it passes.
struct TrajectorySink {
  // When set, q_j at sample n goes to record[j * stride + (n - origin)].
  double* record = nullptr;
  int64_t stride = 0;
  int64_t origin = 0;
  // When set, the window statistics of every sample passed are added here.
  WindowSums* sums = nullptr;
};

// One run, advanced in segments: the state after Advance(a) then
// Advance(b) is, bit for bit, the state after Advance(b) alone, so a caller
// decides from what it has seen (the settling of the transient, say) how far
// to go next without changing a bit of what it records.
//
// The run starts at sample 0 in q0. Advance(end) passes each sample n from
// sample() to end - 1: it evaluates the arm at q_n, stops the run if the
// posture is singular (det(J J^T) <= kSingularDet) or a value is not finite,
// hands q_n to the sink, and steps to q_{n+1}. A stopped run stays stopped:
// later calls do nothing.
//
// Not thread safe; a Trajectory is used by one thread at a time. Throws
// nothing but std::bad_alloc.
class Trajectory {
 public:
  // InvalidArgument when the request is invalid (ValidateTrajectoryRequest).
  // The excitation span is referenced, not copied.
  static absl::StatusOr<Trajectory> Start(const TrajectoryRequest& request);

  Trajectory(Trajectory&&) noexcept;
  Trajectory& operator=(Trajectory&&) noexcept;
  ~Trajectory();

  // The run's status: kOk until a sample stopped it.
  RunStatus status() const;
  // The sample reached: the state is q_n for n = sample(). For a stopped run,
  // the sample that stopped it.
  int64_t sample() const;
  double time() const;  // sample() dt, s
  int joints() const;
  // q_n for n = sample(), rad.
  absl::Span<const double> q() const;

  // Passes samples sample() .. end - 1 (nothing when end <= sample()).
  // Returns status().
  RunStatus Advance(int64_t end, const TrajectorySink& sink = {});
  // Evaluates the arm at q_n, n = sample(), without stepping: stops the run
  // as Advance would, then records q_n to the sink (no statistics), so that a
  // recorded window can end on a sample whose velocity it needs. Returns
  // status().
  RunStatus Observe(const TrajectorySink& sink);

  class Impl;

 private:
  explicit Trajectory(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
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

// Records the window that opens at run.sample(): q at its `samples`
// samples and at the one after (the last velocity needs it), and the window
// statistics, summed over blocks.size() equal blocks (block b holds samples
// [b N / B, (b + 1) N / B) of the window, into blocks[b]) and merged into the
// result's stats. A run that stops in the window gives a result with its
// status and no q. The result's window starts at the run's sample; it is
// left after the window's last sample.
// REQUIRES: samples >= 1; 1 <= blocks.size() <= samples.
SimulationResult RecordWindow(Trajectory& run, int64_t samples, bool record_q,
                              absl::Span<WindowSums> blocks);

// Runs the request: a Trajectory advanced to the window, then through it.
// A run that meets a singular posture or diverges is data, reported in the
// result's status; the returned Status is an error only for an invalid
// request. Allocates the recorded q once, before the loop; throws nothing but
// std::bad_alloc.
absl::StatusOr<SimulationResult> Simulate(const SimulationRequest& request);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_SIMULATE_H_
