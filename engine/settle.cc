#include "engine/settle.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"

namespace clpsweep::engine {

absl::string_view TransientModeName(TransientMode mode) {
  switch (mode) {
    case TransientMode::kFixed:
      return "fixed";
    case TransientMode::kSettle:
      return "settle";
  }
  return "unknown";
}

absl::StatusOr<TransientMode> ParseTransientMode(absl::string_view name) {
  const std::string lower = absl::AsciiStrToLower(name);
  if (lower == "fixed") return TransientMode::kFixed;
  if (lower == "settle") return TransientMode::kSettle;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown transient mode '", name, "' (expected fixed or settle)"));
}

absl::string_view RegimeName(Regime regime) {
  switch (regime) {
    case Regime::kPeriodic:
      return "PERIODIC";
    case Regime::kChaotic:
      return "CHAOTIC";
    case Regime::kUnsettled:
      return "UNSETTLED";
  }
  return "UNKNOWN";
}

absl::StatusOr<Regime> ParseRegime(absl::string_view name) {
  const std::string upper = absl::AsciiStrToUpper(name);
  if (upper == "PERIODIC") return Regime::kPeriodic;
  if (upper == "CHAOTIC") return Regime::kChaotic;
  if (upper == "UNSETTLED") return Regime::kUnsettled;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown regime '", name, "' (expected PERIODIC, CHAOTIC or UNSETTLED)"));
}

TransientOptions FixedTransient(int cycles) {
  TransientOptions options;
  options.mode = TransientMode::kFixed;
  options.fixed_cycles = cycles;
  return options;
}

absl::Status ValidateTransientOptions(const TransientOptions& o) {
  if (o.fixed_cycles < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("transient cycles must be >= 0, got ", o.fixed_cycles));
  }
  if (!(std::isfinite(o.tolerance) && o.tolerance > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the settle tolerance must be finite and > 0 rad, got ", o.tolerance));
  }
  if (o.settle_cycles < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("settle cycles must be >= 1, got ", o.settle_cycles));
  }
  if (o.max_cycles < o.settle_cycles) {
    return absl::InvalidArgumentError(absl::StrCat("the most transient cycles (", o.max_cycles,
                                                   ") must be at least the settle cycles (",
                                                   o.settle_cycles, ")"));
  }
  if (o.rule.stall_cycles < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("the stall cycles must be >= 1, got ", o.rule.stall_cycles));
  }
  return absl::OkStatus();
}

int MaxTransientCycles(const TransientOptions& options) {
  return options.mode == TransientMode::kFixed ? options.fixed_cycles : options.max_cycles;
}

SettleMonitor::SettleMonitor(const TransientOptions& options) : options_(options) {}

SettleMonitor::Verdict SettleMonitor::Add(double step) {
  ++cycles_;
  if (step < lowest_) {
    lowest_ = step;
    lowest_at_ = cycles_;
  }
  below_ = step <= options_.tolerance ? below_ + 1 : 0;
  if (below_ >= options_.settle_cycles) return Verdict::kSettled;
  return stalled() >= options_.rule.stall_cycles ? Verdict::kNotConverging : Verdict::kContinue;
}

CubicWeights CubicSectionWeights(double u) {
  return {{-u * (u - 1) * (u - 2) / 6, (u + 1) * (u - 1) * (u - 2) / 2, -(u + 1) * u * (u - 2) / 2,
           (u + 1) * u * (u - 1) / 6}};
}

int64_t SamplesForCycles(double cycles, double w0, double dt) {
  return std::llround(cycles * 2.0 * std::numbers::pi / (w0 * dt));
}

TransientProbes::TransientProbes(absl::Span<const double> q0, double w0, double dt,
                                 const TransientOptions& options, bool keep_steps)
    : k_(static_cast<int>(q0.size())),
      w0_(w0),
      dt_(dt),
      period_(2.0 * std::numbers::pi / (w0 * dt)),
      fixed_(options.mode == TransientMode::kFixed),
      keep_steps_(keep_steps),
      last_cycle_(MaxTransientCycles(options)),
      monitor_(options),
      previous_(q0.begin(), q0.end()),  // P_0 = q_0
      end_cycle_(last_cycle_) {
  Plan();
}

// The window opens at the start of cycle `end_cycle_`; the transient looks
// at sections 1 .. end_cycle_ - 1, each through the four samples around it,
// all before the window (for 4 or more samples a cycle, floor(m P) + 2 <
// round((m + 1) P)).
void TransientProbes::Plan() {
  if (done_ || m_ >= last_cycle_) {
    done_ = true;
    return;
  }
  section_ = static_cast<double>(m_) * period_;
  first_sample_ = static_cast<int64_t>(std::floor(section_)) - 1;
}

void TransientProbes::Take(absl::Span<const double> probe) {
  const CubicWeights c = CubicSectionWeights(section_ - static_cast<double>(first_sample_ + 1));
  double step = 0;
  for (int j = 0; j < k_; ++j) {
    const double* y = probe.data() + 4 * j;
    const double p = c.w[0] * y[0] + c.w[1] * y[1] + c.w[2] * y[2] + c.w[3] * y[3];
    step = std::max(step, std::abs(p - previous_[j]));
    previous_[j] = p;
  }
  outcome_.last_step = step;
  if (keep_steps_) outcome_.steps.push_back(step);
  verdict_ = monitor_.Add(step);
  judged_chaotic_ |= verdict_ == SettleMonitor::Verdict::kNotConverging;
  if (!fixed_ && verdict_ != SettleMonitor::Verdict::kContinue) {
    end_cycle_ = m_ + 1;
    done_ = true;
    return;
  }
  ++m_;
  Plan();
}

int64_t TransientProbes::window_sample() const { return SamplesForCycles(end_cycle_, w0_, dt_); }

TransientOutcome TransientProbes::Finish() {
  if (done_) {
    outcome_.settled = verdict_ == SettleMonitor::Verdict::kSettled;
    outcome_.regime = outcome_.settled  ? Regime::kPeriodic
                      : judged_chaotic_ ? Regime::kChaotic
                                        : Regime::kUnsettled;
    outcome_.cycles = end_cycle_;
  }
  return std::move(outcome_);
}

TransientOutcome RunTransient(Trajectory& run, double w0, double dt,
                              const TransientOptions& options, bool keep_steps) {
  const int k = run.joints();
  TransientProbes probes(run.q(), w0, dt, options, keep_steps);
  std::vector<double> probe(4 * static_cast<size_t>(k));
  while (!probes.done()) {
    const int64_t first = probes.first_sample();
    const TrajectorySink to_probe{.record = probe.data(), .stride = 4, .origin = first};
    run.Advance(first);
    run.Advance(first + 3, to_probe);
    if (run.Observe(to_probe) != RunStatus::kOk) return probes.Finish();
    probes.Take(probe);
  }
  run.Advance(probes.window_sample());
  return probes.Finish();
}

}  // namespace clpsweep::engine
