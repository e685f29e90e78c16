// The transient (docs/MODEL.md section 3b): how long a run is simulated and
// discarded before its analysis window opens, and what it tells about the
// motion.
//
// Above r_s a CLP arm converges to a periodic orbit, slowly (hundreds to
// thousands of cycles); below it the joints drift for ever. The motion is
// watched through its Poincare returns P_m = q(t = m 2 pi / w0), one a
// cycle, and the per-cycle step d_m = max_i |P_m,i - P_(m-1),i|:
//
// - FIXED runs exactly fixed_cycles cycles (the paper's way, Nt = 10).
// - SETTLE runs cycle by cycle until the motion has settled (d_m <= tolerance
//   for settle_cycles consecutive cycles), or the settle rule judges it not
//   converging, or max_cycles have run.
//
// The regime of the motion: PERIODIC (settled), CHAOTIC (judged not
// converging) or UNSETTLED (still converging when the transient ended).
//
// "Not converging" is decided from the trend of ln d_m (SettleRule below);
// docs/TRANSIENT.md gives its design and its error rates over the fig4 range.
//
// Thread safety: the functions keep no state; a SettleMonitor belongs to one
// run. Nothing here throws but std::bad_alloc; the same inputs give the same
// bits.
#ifndef CLPSWEEP_ENGINE_SETTLE_H_
#define CLPSWEEP_ENGINE_SETTLE_H_

#include <cstdint>
#include <limits>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "engine/simulate.h"

namespace clpsweep::engine {

enum class TransientMode { kFixed, kSettle };
absl::string_view TransientModeName(TransientMode mode);                   // "fixed", "settle"
absl::StatusOr<TransientMode> ParseTransientMode(absl::string_view name);  // any case

enum class Regime { kPeriodic, kChaotic, kUnsettled };
absl::string_view RegimeName(Regime regime);                 // "PERIODIC", "CHAOTIC", "UNSETTLED"
absl::StatusOr<Regime> ParseRegime(absl::string_view name);  // any case

// The judgement that a motion is not converging. A converging motion's
// d_m falls to new lows cycle after cycle (smoothly: d_m changes little from
// one cycle to the next), and a chaotic one's wanders between bounds, so the
// motion is judged not converging once d_m has set no new low for
// stall_cycles consecutive cycles. A motion that converges only after a
// chaotic transient longer than that is judged CHAOTIC too: near r_s such
// transients last for hundreds of cycles, and their length has no bound as r
// approaches r_s, so no finite rule avoids the error there (docs/TRANSIENT.md
// measures it over the fig4 range).
struct SettleRule {
  int stall_cycles = 700;
};

struct TransientOptions {
  TransientMode mode = TransientMode::kSettle;
  int fixed_cycles = 10;    // FIXED: Nt
  double tolerance = 1e-7;  // SETTLE: d_m <= this, rad, ...
  int settle_cycles = 3;    // ... for this many consecutive cycles
  int max_cycles = 3000;    // SETTLE: the transient's most cycles
  SettleRule rule;
};

// FIXED for this many cycles, the other options at their defaults.
TransientOptions FixedTransient(int cycles);

// OK when the options can be run: fixed_cycles >= 0; tolerance finite and
// > 0; 1 <= settle_cycles <= max_cycles; stall_cycles >= 1. InvalidArgument
// naming the first offence otherwise. The limit on the total length of a
// point is the point's (ValidatePointSpec).
absl::Status ValidateTransientOptions(const TransientOptions& options);

// The transient's cycles at most: fixed_cycles or max_cycles.
int MaxTransientCycles(const TransientOptions& options);

// The settle rule applied to a sequence of per-cycle steps d_1, d_2, ...
class SettleMonitor {
 public:
  enum class Verdict { kContinue, kSettled, kNotConverging };

  explicit SettleMonitor(const TransientOptions& options);

  // Takes d_m for the next cycle m (rad, >= 0; NaN counts as large) and
  // returns the verdict on the steps so far: kSettled once the last
  // settle_cycles steps are all <= tolerance; kNotConverging when the rule
  // judges so (and the motion has not settled); kContinue otherwise.
  Verdict Add(double step);

  int cycles() const { return cycles_; }
  // Cycles since d_m last set a new low.
  int stalled() const { return cycles_ - lowest_at_; }

 private:
  TransientOptions options_;
  int cycles_ = 0;
  int below_ = 0;  // consecutive steps <= tolerance
  double lowest_ = std::numeric_limits<double>::infinity();
  int lowest_at_ = 0;
};

// Cubic (4-point Lagrange) weights for the value at fraction u in [0, 1)
// between samples i and i + 1, from samples i - 1 .. i + 2. Linear
// interpolation errs by up to dt^2 |q''| / 8, about 1e-7 rad at the
// defaults, and since the section falls at a different phase between
// samples every cycle, that error alone would read as a drift of a
// repeating arm. The cubic's error is O(dt^4 |q^(4)|), below 1e-12 rad.
struct CubicWeights {
  double w[4];
};
CubicWeights CubicSectionWeights(double u);

struct TransientOutcome {
  // Cycles run before the window: it opens at sample
  // SamplesForCycles(cycles), which the run has reached.
  int cycles = 0;
  bool settled = false;
  Regime regime = Regime::kUnsettled;
  // The last per-cycle step d_m seen, rad; empty when the transient was too
  // short for one.
  std::optional<double> last_step;
  // d_1, d_2, ... when asked for.
  std::vector<double> steps;
};

// Samples in `cycles` cycles: round(cycles 2 pi / (w0 dt)).
int64_t SamplesForCycles(double cycles, double w0, double dt);

// The transient of one run as the samples it looks at, for a caller that
// advances the run itself (RunTransient below, and the lockstep kernel,
// which advances several runs together): while !done(), the run is to be
// advanced to first_sample(), its q recorded at the four samples
// first_sample() .. first_sample() + 3 (the last one observed, not stepped
// from) and handed to Take(); once done(), the run is to be advanced to
// window_sample(), where the window opens, and Finish() gives the outcome.
// The same probes taken give the same bits, whoever advanced the run.
class TransientProbes {
 public:
  // q0: the run's sample 0, rad. REQUIRES: ValidateTransientOptions(options)
  // is OK; 2 pi / (w0 dt) >= 4.
  TransientProbes(absl::Span<const double> q0, double w0, double dt,
                  const TransientOptions& options, bool keep_steps);

  bool done() const { return done_; }
  // REQUIRES: !done().
  int64_t first_sample() const { return first_sample_; }
  // q at the four samples, joint-major: probe[4 j + i] = q_j at sample
  // first_sample() + i. REQUIRES: !done(); probe.size() == 4 k.
  void Take(absl::Span<const double> probe);
  // REQUIRES: done().
  int64_t window_sample() const;
  // The outcome; for a run that stopped before done(), what was seen so
  // far (cycles 0, not settled, UNSETTLED). Call once.
  TransientOutcome Finish();

 private:
  void Plan();  // first_sample_ for cycle m_, or done_

  int k_;
  double w0_, dt_, period_;
  bool fixed_, keep_steps_;
  int last_cycle_;
  SettleMonitor monitor_;
  std::vector<double> previous_;  // P_(m-1)
  int m_ = 1;                     // the cycle whose section is probed next
  double section_ = 0;            // m_ period_, samples
  int64_t first_sample_ = 0;
  bool done_ = false;
  SettleMonitor::Verdict verdict_ = SettleMonitor::Verdict::kContinue;
  bool judged_chaotic_ = false;
  int end_cycle_;
  TransientOutcome outcome_;
};

// Runs the transient of `run`, which must be at sample 0 and follow a
// circle of w0 (rad/s) at step dt (s), and leaves it at the window's first
// sample. When
// keep_steps, the outcome lists every d_m. If the run stops (SINGULAR or
// DIVERGED), so does the transient: run.status() says so and the outcome
// holds what was seen.
// REQUIRES: ValidateTransientOptions(options) is OK; 2 pi / (w0 dt) >= 4.
TransientOutcome RunTransient(Trajectory& run, double w0, double dt,
                              const TransientOptions& options, bool keep_steps);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_SETTLE_H_
