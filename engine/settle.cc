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

TransientOutcome RunTransient(Trajectory& run, double w0, double dt,
                              const TransientOptions& options, bool keep_steps) {
  const int k = run.joints();
  const double period = 2.0 * std::numbers::pi / (w0 * dt);
  const bool fixed = options.mode == TransientMode::kFixed;
  const int last_cycle = MaxTransientCycles(options);
  // The window opens at the start of cycle `end_cycle`; the transient looks
  // at sections 1 .. end_cycle - 1, each through the four samples around it,
  // all before the window (for 4 or more samples a cycle, floor(m P) + 2 <
  // round((m + 1) P)).
  TransientOutcome outcome;
  SettleMonitor monitor(options);
  std::vector<double> previous(run.q().begin(), run.q().end());  // P_0 = q_0
  std::vector<double> probe(4 * static_cast<size_t>(k));
  SettleMonitor::Verdict verdict = SettleMonitor::Verdict::kContinue;
  bool judged_chaotic = false;
  int end_cycle = last_cycle;
  for (int m = 1; m < last_cycle; ++m) {
    const double section = static_cast<double>(m) * period;
    const int64_t i = static_cast<int64_t>(std::floor(section));
    const TrajectorySink to_probe{.record = probe.data(), .stride = 4, .origin = i - 1};
    run.Advance(i - 1);
    run.Advance(i + 2, to_probe);
    if (run.Observe(to_probe) != RunStatus::kOk) return outcome;
    const CubicWeights c = CubicSectionWeights(section - static_cast<double>(i));
    double step = 0;
    for (int j = 0; j < k; ++j) {
      const double* y = probe.data() + 4 * j;
      const double p = c.w[0] * y[0] + c.w[1] * y[1] + c.w[2] * y[2] + c.w[3] * y[3];
      step = std::max(step, std::abs(p - previous[j]));
      previous[j] = p;
    }
    outcome.last_step = step;
    if (keep_steps) outcome.steps.push_back(step);
    verdict = monitor.Add(step);
    judged_chaotic |= verdict == SettleMonitor::Verdict::kNotConverging;
    if (!fixed && verdict != SettleMonitor::Verdict::kContinue) {
      end_cycle = m + 1;
      break;
    }
  }
  outcome.settled = verdict == SettleMonitor::Verdict::kSettled;
  outcome.regime = outcome.settled  ? Regime::kPeriodic
                   : judged_chaotic ? Regime::kChaotic
                                    : Regime::kUnsettled;
  outcome.cycles = end_cycle;
  run.Advance(SamplesForCycles(end_cycle, w0, dt));
  return outcome;
}

}  // namespace clpsweep::engine
