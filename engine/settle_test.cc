#include "engine/settle.h"

#include <cmath>
#include <vector>

#include "engine/point.h"
#include "engine/posture.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

TEST(SettleTest, CubicWeightsInterpolateCubicsExactly) {
  // p(x) = 2 - x + 0.5 x^2 - 0.25 x^3 at x = -1, 0, 1, 2; the weights give
  // p(u) for any u, to rounding.
  auto p = [](double x) { return 2 - x + 0.5 * x * x - 0.25 * x * x * x; };
  for (double u : {0.0, 0.1, 0.5, 0.73, 0.999}) {
    const CubicWeights c = CubicSectionWeights(u);
    const double got = c.w[0] * p(-1) + c.w[1] * p(0) + c.w[2] * p(1) + c.w[3] * p(2);
    EXPECT_NEAR(got, p(u), 1e-15) << u;
    EXPECT_NEAR(c.w[0] + c.w[1] + c.w[2] + c.w[3], 1.0, 1e-15);
  }
  const CubicWeights at0 = CubicSectionWeights(0);
  EXPECT_EQ(at0.w[1], 1.0);
  EXPECT_EQ(at0.w[0], 0.0);
}

TEST(SettleTest, RejectsBadOptions) {
  const TransientOptions good;
  EXPECT_TRUE(ValidateTransientOptions(good).ok());
  auto expect_bad = [](TransientOptions o, const char* what) {
    const absl::Status s = ValidateTransientOptions(o);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << what;
    EXPECT_NE(s.message().find(what), absl::string_view::npos) << s.message();
  };
  TransientOptions o = good;
  o.tolerance = 0;
  expect_bad(o, "tolerance");
  o.tolerance = -1e-7;
  expect_bad(o, "tolerance");
  o.tolerance = std::nan("");
  expect_bad(o, "tolerance");
  o = good;
  o.max_cycles = 2;
  expect_bad(o, "at least the settle cycles");
  o = good;
  o.settle_cycles = 0;
  expect_bad(o, "settle cycles");
  o = good;
  o.fixed_cycles = -1;
  expect_bad(o, "transient cycles");
  o = good;
  o.rule.stall_cycles = 0;
  expect_bad(o, "stall");
}

TEST(SettleTest, NamesRoundTrip) {
  for (TransientMode m : {TransientMode::kFixed, TransientMode::kSettle}) {
    EXPECT_EQ(*ParseTransientMode(TransientModeName(m)), m);
  }
  for (Regime r : {Regime::kPeriodic, Regime::kChaotic, Regime::kUnsettled}) {
    EXPECT_EQ(*ParseRegime(RegimeName(r)), r);
  }
  EXPECT_FALSE(ParseTransientMode("forever").ok());
  EXPECT_FALSE(ParseRegime("quasi").ok());
}

// A linear contraction x_(m+1) = lambda x_m has steps d_m = d_1
// lambda^(m-1): the motion settles at the first cycle m with d_m <=
// tolerance, plus settle_cycles - 1, and the rule never calls it chaotic
// (every step is a new low).
TEST(SettleMonitorTest, ContractionSettlesWhenTheStepsFallBelowTheTolerance) {
  for (double lambda : {0.5, 0.97, 0.999}) {
    TransientOptions options;
    options.max_cycles = 100000;
    SettleMonitor monitor(options);
    const double d1 = 0.1;
    // ln(tol / d1) / ln(lambda) + 1, rounded up: the first m at or below.
    const int first_below =
        static_cast<int>(std::ceil(std::log(options.tolerance / d1) / std::log(lambda))) + 1;
    SettleMonitor::Verdict verdict = SettleMonitor::Verdict::kContinue;
    int m = 0;
    while (verdict == SettleMonitor::Verdict::kContinue && m < 100000) {
      ++m;
      verdict = monitor.Add(d1 * std::pow(lambda, m - 1));
    }
    EXPECT_EQ(verdict, SettleMonitor::Verdict::kSettled) << lambda;
    // Within one cycle of the closed form: pow's rounding may put a step a
    // hair either side of the tolerance.
    EXPECT_NEAR(m, first_below + options.settle_cycles - 1, 1) << lambda;
    EXPECT_EQ(monitor.stalled(), 0);
  }
}

// The logistic map at r = 4 is chaotic: its steps |x_m - x_(m-1)| wander
// over (0, 1) and set new lows ever more rarely, so the rule judges it not
// converging exactly stall_cycles cycles after its lowest step, and never
// settled.
TEST(SettleMonitorTest, LogisticMapIsJudgedNotConverging) {
  TransientOptions options;
  options.max_cycles = 1000000;
  options.rule.stall_cycles = 500;
  SettleMonitor monitor(options);
  double x = 0.1234, lowest = 1, lowest_at = 0;
  SettleMonitor::Verdict verdict = SettleMonitor::Verdict::kContinue;
  int m = 0;
  while (verdict == SettleMonitor::Verdict::kContinue && m < 1000000) {
    const double next = 4 * x * (1 - x);
    const double step = std::abs(next - x);
    x = next;
    ++m;
    if (step < lowest) {
      lowest = step;
      lowest_at = m;
    }
    verdict = monitor.Add(step);
  }
  EXPECT_EQ(verdict, SettleMonitor::Verdict::kNotConverging);
  EXPECT_EQ(m, lowest_at + 500);
  EXPECT_GE(m, 500);
}

// A step that stays put (a motion that neither settles nor moves on) is
// judged after stall_cycles; a NaN step is never a new low.
TEST(SettleMonitorTest, StallIsCountedFromTheLastLow) {
  TransientOptions options;
  options.rule.stall_cycles = 10;
  SettleMonitor monitor(options);
  for (int m = 1; m <= 5; ++m) EXPECT_EQ(monitor.Add(1.0 / m), SettleMonitor::Verdict::kContinue);
  for (int m = 6; m <= 14; ++m) {
    EXPECT_EQ(monitor.Add(m % 2 ? std::nan("") : 0.3), SettleMonitor::Verdict::kContinue) << m;
  }
  EXPECT_EQ(monitor.stalled(), 9);
  EXPECT_EQ(monitor.Add(0.25), SettleMonitor::Verdict::kNotConverging);
}

TrajectoryRequest ArmRequest(int k, double r, double rho) {
  TrajectoryRequest request;
  request.arm = EqualArm(k);
  request.reference = {r, rho, 3.0};
  request.q0 = *ArcPosture(request.arm, request.reference.At(0));
  return request;
}

// The non-redundant 2R arm has one posture per tip position (in its elbow
// branch), so its motion repeats from the first cycle: it settles in
// settle_cycles plus one. Its first step, from the exact q0 to the first
// return, holds the loop's lag behind the moving reference (a few 1e-8 rad);
// the later ones are at the rounding floor.
TEST(RunTransientTest, TwoLinkArmSettlesWithinAFewCycles) {
  for (double r : {0.5, 1.0, 2.0, 2.8}) {
    absl::StatusOr<Trajectory> run = Trajectory::Start(ArmRequest(2, r, 0.1));
    ASSERT_TRUE(run.ok());
    const TransientOptions options;
    const TransientOutcome t = RunTransient(*run, 3.0, 0.001, options, true);
    ASSERT_EQ(run->status(), RunStatus::kOk);
    EXPECT_TRUE(t.settled) << r;
    EXPECT_EQ(t.regime, Regime::kPeriodic);
    EXPECT_EQ(t.cycles, options.settle_cycles + 1) << r;
    ASSERT_EQ(t.steps.size(), static_cast<size_t>(options.settle_cycles));
    EXPECT_LT(t.steps[0], options.tolerance) << r;
    for (size_t m = 1; m < t.steps.size(); ++m) EXPECT_LT(t.steps[m], 1e-11) << r;
    EXPECT_EQ(t.last_step, t.steps.back());
    EXPECT_EQ(run->sample(), SamplesForCycles(t.cycles, 3.0, 0.001));
  }
}

// Fig. 3's point, the 3R arm at r = 1, rho = 0.1, drifts for ever (it has
// not settled in 10,000 cycles): the transient judges it CHAOTIC once its
// steps have set no new low for stall_cycles cycles, long before the
// maximum, and the steps it saw are those of a fixed transient as long.
TEST(RunTransientTest, FigureThreePointDoesNotSettle) {
  absl::StatusOr<Trajectory> run = Trajectory::Start(ArmRequest(3, 1.0, 0.1));
  ASSERT_TRUE(run.ok());
  const TransientOptions options;
  const TransientOutcome t = RunTransient(*run, 3.0, 0.001, options, true);
  ASSERT_EQ(run->status(), RunStatus::kOk);
  EXPECT_FALSE(t.settled);
  EXPECT_EQ(t.regime, Regime::kChaotic);
  EXPECT_GE(t.cycles, options.rule.stall_cycles);
  EXPECT_LT(t.cycles, options.max_cycles / 2);
  EXPECT_EQ(static_cast<int>(t.steps.size()), t.cycles - 1);
  for (double d : t.steps) EXPECT_GT(d, 1e-4);  // the arm moves by mrad a cycle

  absl::StatusOr<Trajectory> fixed = Trajectory::Start(ArmRequest(3, 1.0, 0.1));
  const TransientOutcome f = RunTransient(*fixed, 3.0, 0.001, FixedTransient(t.cycles), true);
  EXPECT_EQ(f.steps, t.steps);
  EXPECT_EQ(f.regime, Regime::kChaotic);
  EXPECT_EQ(f.cycles, t.cycles);
  // Both runs are now at the same sample in the same state.
  EXPECT_TRUE(std::equal(run->q().begin(), run->q().end(), fixed->q().begin()));
}

// A fixed transient stops where it is told, whatever it sees; what it saw
// still gives the regime. Ten cycles at r = 1.5 are far from settled.
TEST(RunTransientTest, FixedTransientRunsItsCycles) {
  for (int cycles : {0, 1, 2, 10}) {
    absl::StatusOr<Trajectory> run = Trajectory::Start(ArmRequest(3, 1.5, 0.1));
    const TransientOutcome t = RunTransient(*run, 3.0, 0.001, FixedTransient(cycles), true);
    EXPECT_EQ(t.cycles, cycles);
    EXPECT_EQ(run->sample(), SamplesForCycles(cycles, 3.0, 0.001));
    EXPECT_EQ(static_cast<int>(t.steps.size()), std::max(0, cycles - 1));
    EXPECT_FALSE(t.settled);
    EXPECT_EQ(t.regime, Regime::kUnsettled);
    EXPECT_EQ(t.last_step.has_value(), cycles >= 2);
  }
}

// The transient ends at the maximum when the motion neither settles nor
// stalls: 3R at r = 2, which converges over about 4,200 cycles.
TEST(RunTransientTest, SlowConvergenceIsUnsettledAtTheMaximum) {
  absl::StatusOr<Trajectory> run = Trajectory::Start(ArmRequest(3, 2.0, 0.1));
  TransientOptions options;
  options.max_cycles = 600;
  const TransientOutcome t = RunTransient(*run, 3.0, 0.001, options, true);
  EXPECT_EQ(t.cycles, 600);
  EXPECT_EQ(t.regime, Regime::kUnsettled);
  EXPECT_FALSE(t.settled);
  // Still converging: the last step is below the first by a wide margin.
  EXPECT_LT(t.steps.back(), 0.5 * t.steps.front());
}

}  // namespace
}  // namespace clpsweep::engine
