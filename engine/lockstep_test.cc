#include "engine/lockstep.h"

#include <bit>
#include <cmath>
#include <set>
#include <cstring>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "engine/fingerprint.h"
#include "engine/posture.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

constexpr ResolverKind kResolvers[] = {ResolverKind::kClp, ResolverKind::kOlp, ResolverKind::kDls,
                                       ResolverKind::kGp};

// One path and grouping; a path this CPU does not run is skipped, saying so.
class LockstepPathTest : public testing::TestWithParam<std::tuple<VectorIsa, int>> {
 protected:
  void SetUp() override {
    if (!VectorIsaSupported(isa())) {
      GTEST_SKIP() << "this CPU does not run the " << VectorIsaName(isa())
                   << " kernel; its bits are not checked here";
    }
  }
  VectorIsa isa() const { return std::get<0>(GetParam()); }
  LockstepOptions options() const { return {.isa = isa(), .groups = std::get<1>(GetParam())}; }
};

std::string PathName(const testing::TestParamInfo<std::tuple<VectorIsa, int>>& info) {
  return std::string(VectorIsaName(std::get<0>(info.param))) + "_groups" +
         std::to_string(std::get<1>(info.param));
}

INSTANTIATE_TEST_SUITE_P(Paths, LockstepPathTest,
                         testing::Combine(testing::Values(VectorIsa::kBaseline, VectorIsa::kAvx2,
                                                          VectorIsa::kAvx512),
                                          testing::Values(1, 2)),
                         PathName);

bool SameBits(double a, double b) {
  return std::bit_cast<uint64_t>(a) == std::bit_cast<uint64_t>(b);
}

void ExpectSameSums(const WindowSums& a, const WindowSums& b) {
  EXPECT_EQ(a.count, b.count);
  EXPECT_TRUE(SameBits(a.error2_max, b.error2_max));
  EXPECT_TRUE(SameBits(a.det_min, b.det_min));
  EXPECT_TRUE(SameBits(a.det_max, b.det_max));
  EXPECT_TRUE(SameBits(a.mu_sum, b.mu_sum));
  EXPECT_TRUE(SameBits(a.lambda_min_sum, b.lambda_min_sum));
  EXPECT_TRUE(SameBits(a.lambda_max_sum, b.lambda_max_sum));
}

// The runs a lane goes through, one after the other: arms of k joints under
// `kind`, each circle, speed, time step and length its own, some with
// unequal links; the third starts stretched out, so that it is SINGULAR at
// its first sample, which the lane meets in the middle of the others' runs;
// under GP the fourth diverges within 30 samples (an absurd gain), and the
// 2R arm under DLS goes SINGULAR at sample 177 on a circle out of its reach.
struct PlannedRun {
  TrajectoryRequest request;
  int64_t length = 0;  // samples before the lane lets it go
};

std::vector<PlannedRun> PlanRuns(int k, ResolverKind kind, int count, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(0, 1);
  std::vector<PlannedRun> runs;
  for (int i = 0; i < count; ++i) {
    PlannedRun run;
    TrajectoryRequest& request = run.request;
    request.arm = EqualArm(k);
    if (i % 3 == 1) {
      for (double& l : request.arm.links) l *= 0.8 + 0.4 * unit(rng);
    }
    request.resolver.kind = kind;
    request.resolver.dls_lambda = 0.02 + 0.05 * unit(rng);
    request.resolver.gp_gain = 0.05 + 0.1 * unit(rng);
    request.reference = {0.9 + 0.7 * unit(rng), 0.05 + 0.15 * unit(rng), 2.0 + 2.0 * unit(rng)};
    request.dt = i % 4 == 3 ? 0.002 : 0.001;
    if (i == 3 && kind == ResolverKind::kGp) request.resolver.gp_gain = 1e308;
    if (i == 1 && k == 2 && kind == ResolverKind::kDls) {
      request.reference = {2.8, 0.3, 3.0};
      request.resolver.dls_lambda = 0.01;
      request.arm = EqualArm(k);
    }
    const double reach = 0.95 * TotalLength(request.arm);
    const Eigen::Vector2d start = request.reference.At(0);
    request.q0 = *ArcPosture(request.arm, start.norm() < reach ? start : start * (reach / start.norm()));
    if (i == 2) request.q0.assign(k, 0.0);
    run.length = 200 + static_cast<int64_t>(2500 * unit(rng));
    runs.push_back(std::move(run));
  }
  return runs;
}

// What one lane has seen, from the lockstep batch and from Trajectory.
struct LaneRecord {
  std::vector<double> q;  // every recorded sample of the lane's runs, NaN where none
  WindowSums sums;
};

// Drives a batch and, lane by lane, one Trajectory per run through the same
// calls: segments of random lengths, with records, sums or neither, probes
// observed; lanes let their runs go at different samples and start the next
// at once. Every recorded q, every sum, every status and stop sample, and
// the final posture, bit for bit.
void CompareWithOnePointKernel(int k, ResolverKind kind, const LockstepOptions& options,
                               uint64_t seed) {
  SCOPED_TRACE(testing::Message() << k << "R " << ResolverName(kind) << " seed " << seed);
  absl::StatusOr<LockstepTrajectories> batch = LockstepTrajectories::Create(k, options);
  ASSERT_TRUE(batch.ok()) << batch.status();
  const int lanes = batch->lanes();
  std::mt19937_64 rng(seed);
  std::vector<std::vector<PlannedRun>> plans(lanes);
  for (int l = 0; l < lanes; ++l) plans[l] = PlanRuns(k, kind, l % 2 == 0 ? 4 : 3, rng);

  struct Lane {
    int next = 0;  // the run to start next
    std::optional<Trajectory> scalar;
    int64_t length = 0;
    std::vector<double> lockstep_q, scalar_q;  // k x (length + 1), NaN: not recorded
    WindowSums lockstep_sums, scalar_sums;
    int runs_stopped = 0;
  };
  std::vector<Lane> lane(lanes);
  int64_t recorded = 0;
  auto start = [&](int l) {
    Lane& s = lane[l];
    if (s.next >= static_cast<int>(plans[l].size())) return;
    const PlannedRun& run = plans[l][s.next++];
    ASSERT_TRUE(batch->Start(l, run.request).ok());
    absl::StatusOr<Trajectory> scalar = Trajectory::Start(run.request);
    ASSERT_TRUE(scalar.ok());
    s.scalar.emplace(*std::move(scalar));
    s.length = run.length;
    s.lockstep_q.assign(static_cast<size_t>(k) * (run.length + 1), std::nan(""));
    s.scalar_q = s.lockstep_q;
    s.lockstep_sums = s.scalar_sums = WindowSums{};
  };
  auto finish = [&](int l) {
    Lane& s = lane[l];
    EXPECT_EQ(batch->status(l), s.scalar->status());
    EXPECT_EQ(batch->sample(l), s.scalar->sample());
    EXPECT_TRUE(SameBits(batch->time(l), s.scalar->time()));
    if (batch->status(l) == RunStatus::kOk) {
      for (int j = 0; j < k; ++j) EXPECT_TRUE(SameBits(batch->q(l, j), s.scalar->q()[j]));
    } else {
      ++s.runs_stopped;
    }
    EXPECT_EQ(0, std::memcmp(s.lockstep_q.data(), s.scalar_q.data(),
                             s.lockstep_q.size() * sizeof(double)));
    for (double v : s.lockstep_q) recorded += !std::isnan(v);
    ExpectSameSums(s.lockstep_sums, s.scalar_sums);
    batch->Release(l);
    s.scalar.reset();
  };
  for (int l = 0; l < lanes; ++l) start(l);

  std::uniform_int_distribution<int> mode(0, 3);
  std::uniform_int_distribution<int64_t> segment(1, 300);
  std::vector<TrajectorySink> sinks(lanes), scalar_sinks(lanes);
  for (int round = 0; round < 100000; ++round) {
    bool any = false;
    for (int l = 0; l < lanes; ++l) any |= batch->busy(l);
    if (!any) break;
    // 0: no sinks at all (the transient's kernel); else each lane records,
    // sums, both or neither.
    const int how = mode(rng);
    int64_t steps = segment(rng);
    if (round % 7 == 0) steps = 3;  // a probe's length
    for (int l = 0; l < lanes; ++l) {
      sinks[l] = scalar_sinks[l] = {};
      if (!batch->busy(l) || how == 0) continue;
      Lane& s = lane[l];
      steps = std::min(steps, std::max<int64_t>(1, s.length - batch->sample(l)));
      const int lane_how = (how + l) % 4;
      if (lane_how & 1) {
        sinks[l].record = s.lockstep_q.data();
        scalar_sinks[l].record = s.scalar_q.data();
        sinks[l].stride = scalar_sinks[l].stride = s.length + 1;
      }
      if (lane_how & 2) {
        sinks[l].sums = &s.lockstep_sums;
        scalar_sinks[l].sums = &s.scalar_sums;
      }
    }
    for (int l = 0; l < lanes; ++l) {
      if (batch->busy(l) && sinks[l].record != nullptr) {
        // Keep the records inside the buffers.
        steps = std::min(steps, std::max<int64_t>(1, lane[l].length - batch->sample(l)));
      }
    }
    std::vector<int64_t> before(lanes);
    std::vector<RunStatus> was(lanes, RunStatus::kOk);
    for (int l = 0; l < lanes; ++l) {
      if (!batch->busy(l)) continue;
      before[l] = batch->sample(l);
      was[l] = batch->status(l);
    }
    const int64_t done = batch->Advance(steps, sinks);
    EXPECT_LE(done, steps);
    for (int l = 0; l < lanes; ++l) {
      if (!batch->busy(l)) continue;
      Lane& s = lane[l];
      // A lane that stopped did so at sample before + done, which the
      // one-point kernel finds when it is asked to pass that sample.
      const bool stopped_now = was[l] == RunStatus::kOk && batch->status(l) != RunStatus::kOk;
      if (s.scalar->status() == RunStatus::kOk) {
        s.scalar->Advance(before[l] + done + (stopped_now ? 1 : 0), scalar_sinks[l]);
      }
      EXPECT_EQ(batch->status(l), s.scalar->status());
      EXPECT_EQ(batch->sample(l), s.scalar->sample());
      // Now and then a probe's last sample, observed.
      if (round % 5 == l % 5 && batch->status(l) == RunStatus::kOk &&
          batch->sample(l) <= s.length) {
        TrajectorySink a{.record = s.lockstep_q.data(), .stride = s.length + 1};
        TrajectorySink b{.record = s.scalar_q.data(), .stride = s.length + 1};
        EXPECT_EQ(batch->Observe(l, a), s.scalar->Observe(b));
      }
      if (batch->status(l) != RunStatus::kOk || batch->sample(l) >= s.length) {
        finish(l);
        start(l);
      }
    }
  }
  int stopped = 0;
  for (int l = 0; l < lanes; ++l) {
    EXPECT_FALSE(batch->busy(l));
    stopped += lane[l].runs_stopped;
  }
  // The stretched runs did stop (one in every lane), and much was recorded.
  EXPECT_GE(stopped, lanes);
  EXPECT_GT(recorded, 200 * k * lanes);
}

TEST_P(LockstepPathTest, EveryLaneGivesTheOnePointKernelsBits) {
  uint64_t seed = 1;
  for (int k : {2, 3, 4, 7, 11, 16}) {
    for (ResolverKind kind : kResolvers) CompareWithOnePointKernel(k, kind, options(), seed++);
  }
}


// A queue over a vector of specs, results by index; it also counts the
// points handed out, so a test sees that each was taken once.
class VectorQueue final : public PointQueue {
 public:
  explicit VectorQueue(const std::vector<PointSpec>& specs)
      : specs_(specs), results_(specs.size()), done_(specs.size(), 0) {}

  bool Take(int group, const PointSpec** spec, int64_t* token) override {
    for (size_t i = 0; i < specs_.size(); ++i) {
      if (taken_.count(i) != 0) continue;
      if (group >= 0 && LockstepGroup(specs_[i]) != group) continue;
      taken_.insert(i);
      *spec = &specs_[i];
      *token = static_cast<int64_t>(i);
      return true;
    }
    return false;
  }
  void Done(int64_t token, PointResult result) override {
    results_[token] = std::move(result);
    ++done_[token];
  }

  const std::vector<PointResult>& results() const { return results_; }
  const std::vector<int>& done() const { return done_; }

 private:
  const std::vector<PointSpec>& specs_;
  std::set<size_t> taken_;
  std::vector<PointResult> results_;
  std::vector<int> done_;
};

// Points of every joint count the issue names, mixed in one queue: settling
// transients that end at different cycles (each r its own, a loose
// tolerance so they settle within tens of cycles, a short stall rule so
// some are judged CHAOTIC, a cap so some end UNSETTLED), so lanes finish at
// different samples and take the next point mid-run; each resolver; a
// point SINGULAR at its first sample; a FIXED transient; an invalid spec.
std::vector<PointSpec> MixedPoints() {
  std::vector<PointSpec> specs;
  for (int k : {2, 3, 4, 7, 16}) {
    for (int i = 0; i < 11; ++i) {
      PointSpec spec;
      spec.arm = EqualArm(k);
      const double reach = TotalLength(spec.arm);
      spec.r = (0.3 + 0.045 * i) * reach;
      spec.rho = 0.1 * reach / 3;
      spec.w0 = 6.0;
      spec.cycles = 6;
      spec.transient.tolerance = 1e-4;
      spec.transient.settle_cycles = 2;
      spec.transient.max_cycles = 40 + 7 * i;
      spec.transient.rule.stall_cycles = 25;
      spec.resolver.kind = kResolvers[i % 4];
      spec.resolver.gp_gain = 0.05;
      spec.analyses.dim_l_blocks = 3;
      if (i == 5) spec.transient = FixedTransient(3);
      if (i == 7) spec.q0.assign(k, 0.0);  // stretched out: SINGULAR at once
      specs.push_back(spec);
    }
  }
  PointSpec invalid = specs[3];
  invalid.rho = -1;
  specs.push_back(invalid);
  return specs;
}

// Every point's result, through every path, is the bits of RunPoint.
TEST_P(LockstepPathTest, EveryPointGivesRunPointsBits) {
  const std::vector<PointSpec> specs = MixedPoints();
  std::vector<uint64_t> expected;
  std::set<int> cycles;
  std::set<Regime> regimes;
  int singular = 0;
  for (const PointSpec& spec : specs) {
    const PointResult result = RunPoint(spec);
    expected.push_back(Fingerprint(result));
    if (result.status == PointStatus::kOk) {
      cycles.insert(result.transient_cycles);
      regimes.insert(result.regime);
    }
    singular += result.status == PointStatus::kSingular;
  }
  // The lanes did end at different times, for every reason there is.
  EXPECT_GE(cycles.size(), 10u);
  EXPECT_EQ(regimes.size(), 3u);
  EXPECT_GE(singular, 5);

  VectorQueue queue(specs);
  RunPointsInLockstep(queue, options());
  for (size_t i = 0; i < specs.size(); ++i) {
    EXPECT_EQ(queue.done()[i], 1) << i;
    EXPECT_EQ(Fingerprint(queue.results()[i]), expected[i])
        << i << ": " << specs[i].arm.joints() << "R "
        << PointStatusName(queue.results()[i].status) << " " << queue.results()[i].error;
  }
  EXPECT_EQ(queue.results().back().status, PointStatus::kFailed);
}

TEST(LockstepTest, PathsAndOptions) {
  const std::vector<VectorIsa> isas = SupportedVectorIsas();
  ASSERT_FALSE(isas.empty());
  EXPECT_EQ(isas.front(), VectorIsa::kBaseline);
  EXPECT_EQ(isas.back(), BestVectorIsa());
  for (VectorIsa isa : {VectorIsa::kBaseline, VectorIsa::kAvx2, VectorIsa::kAvx512}) {
    EXPECT_EQ(*ParseVectorIsa(VectorIsaName(isa)), isa);
    if (!VectorIsaSupported(isa)) {
      EXPECT_EQ(ValidateLockstepOptions({.isa = isa}).code(), absl::StatusCode::kFailedPrecondition);
      continue;
    }
    const int width = isa == VectorIsa::kBaseline ? 2 : isa == VectorIsa::kAvx2 ? 4 : 8;
    EXPECT_EQ(LockstepLanes({.isa = isa, .groups = 1}), width);
    EXPECT_EQ(LockstepLanes({.isa = isa, .groups = 2}), 2 * width);
  }
  EXPECT_FALSE(ParseVectorIsa("sse9").ok());
  EXPECT_FALSE(ValidateLockstepOptions({.isa = std::nullopt, .groups = 3}).ok());
  EXPECT_FALSE(LockstepTrajectories::Create(1).ok());
  EXPECT_FALSE(LockstepTrajectories::Create(kMaxJoints + 1).ok());
}

TEST(LockstepTest, StartRefusesWhatALaneCannotRun) {
  absl::StatusOr<LockstepTrajectories> batch = LockstepTrajectories::Create(3);
  ASSERT_TRUE(batch.ok());
  TrajectoryRequest request;
  request.arm = EqualArm(3);
  request.q0 = *ArcPosture(request.arm, request.reference.At(0));
  EXPECT_TRUE(batch->Start(0, request).ok());
  EXPECT_EQ(batch->Start(0, request).code(), absl::StatusCode::kFailedPrecondition);
  TrajectoryRequest four = request;
  four.arm = EqualArm(4);
  four.q0 = *ArcPosture(four.arm, four.reference.At(0));
  EXPECT_EQ(batch->Start(1, four).code(), absl::StatusCode::kInvalidArgument);
  std::vector<double> excitation(10, 0.0);
  TrajectoryRequest excited = request;
  excited.excitation = excitation;
  EXPECT_EQ(batch->Start(1, excited).code(), absl::StatusCode::kInvalidArgument);
  TrajectoryRequest bad = request;
  bad.dt = -1;
  EXPECT_EQ(batch->Start(1, bad).code(), absl::StatusCode::kInvalidArgument);
  batch->Release(0);
  EXPECT_FALSE(batch->busy(0));
  EXPECT_TRUE(batch->Start(0, request).ok());
}

}  // namespace
}  // namespace clpsweep::engine
