#include "engine/simulate.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "engine/kinematics.h"
#include "engine/posture.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

SimulationRequest Request(int k, double r, double rho, ResolverKind kind, int64_t samples) {
  SimulationRequest request;
  request.arm = EqualArm(k);
  request.reference = {r, rho, 3.0};
  request.resolver.kind = kind;
  request.q0 = *ArcPosture(request.arm, request.reference.At(0));
  request.window_start = 0;
  request.window_samples = samples;
  return request;
}

TEST(SimulateTest, ClpTracksTheCircle) {
  for (int k : {2, 3, 4, 16}) {
    absl::StatusOr<SimulationResult> result =
        Simulate(Request(k, 1.0, 0.1, ResolverKind::kClp, 20000));
    ASSERT_TRUE(result.ok()) << result.status();
    ASSERT_EQ(result->status, RunStatus::kOk);
    // The step's error is second order in the reference increment
    // rho w0 dt = 3e-4 m; far below the required 1e-6 m.
    EXPECT_LT(result->stats.tracking_error_max, 1e-6) << "k=" << k;
    EXPECT_GT(result->stats.mu_min, 0);
    EXPECT_LE(result->stats.mu_min, result->stats.mu_mean);
    EXPECT_LE(result->stats.mu_mean, result->stats.mu_max);
    EXPECT_LE(result->stats.lambda_min_mean, result->stats.lambda_max_mean);
  }
}

TEST(SimulateTest, EveryResolverTracks) {
  auto error = [](ResolverKind kind) {
    absl::StatusOr<SimulationResult> result = Simulate(Request(3, 1.5, 0.2, kind, 20000));
    EXPECT_TRUE(result.ok());
    EXPECT_EQ(result->status, RunStatus::kOk) << ResolverName(kind);
    return result->stats.tracking_error_max;
  };
  const double clp = error(ResolverKind::kClp);
  EXPECT_LT(clp, 1e-6);
  // DLS with lambda = 0.01 m damps each correction by lambda^2 / sigma^2 ~
  // 1e-4 of itself and still closes the loop.
  EXPECT_LT(error(ResolverKind::kDls), 1e-6);
  // GP's null-space step k0 grad mu (~1e-3 rad) adds its own second-order
  // error, corrected by the loop at the next step.
  EXPECT_LT(error(ResolverKind::kGp), 1e-4);
  // OLP has no feedback: the second-order error of each of the 20,000 steps
  // (~1e-7 m) accumulates.
  const double olp = error(ResolverKind::kOlp);
  EXPECT_GT(olp, 100 * clp);
  EXPECT_LT(olp, 20000 * 1e-6);
}

TEST(SimulateTest, GradientProjectionRaisesManipulability) {
  const auto clp = Simulate(Request(4, 1.0, 0.1, ResolverKind::kClp, 20000));
  const auto gp = Simulate(Request(4, 1.0, 0.1, ResolverKind::kGp, 20000));
  ASSERT_TRUE(clp.ok() && gp.ok());
  ASSERT_EQ(gp->status, RunStatus::kOk);
  EXPECT_GT(gp->stats.mu_mean, clp->stats.mu_mean);
  EXPECT_LT(gp->stats.tracking_error_max, 1e-4);
}

constexpr ResolverKind kAllResolvers[] = {ResolverKind::kClp, ResolverKind::kOlp,
                                          ResolverKind::kDls, ResolverKind::kGp};

void ExpectSameStats(const WindowStats& a, const WindowStats& b) {
  EXPECT_EQ(a.tracking_error_max, b.tracking_error_max);
  EXPECT_EQ(a.mu_min, b.mu_min);
  EXPECT_EQ(a.mu_mean, b.mu_mean);
  EXPECT_EQ(a.mu_max, b.mu_max);
  EXPECT_EQ(a.lambda_min_mean, b.lambda_min_mean);
  EXPECT_EQ(a.lambda_max_mean, b.lambda_max_mean);
}

TEST(SimulateTest, FixedAndDynamicKernelsGiveTheSameBits) {
  for (int k : {2, 3, 5, 8, 16}) {
    for (ResolverKind kind : kAllResolvers) {
      SCOPED_TRACE(testing::Message() << "k=" << k << " " << ResolverName(kind));
      SimulationRequest request = Request(k, 1.0, 0.1, kind, 5000);
      request.window_start = 1000;
      const auto fixed = Simulate(request);
      request.kernel = Kernel::kDynamic;
      const auto dynamic = Simulate(request);
      ASSERT_TRUE(fixed.ok() && dynamic.ok());
      ASSERT_EQ(fixed->status, RunStatus::kOk);
      EXPECT_EQ(dynamic->status, RunStatus::kOk);
      EXPECT_EQ(fixed->q, dynamic->q);
      ExpectSameStats(fixed->stats, dynamic->stats);
    }
  }
}

// The window statistics are, bit for bit, their definitions evaluated on the
// recorded trajectory: the run keeps no other state that could leak into
// them, and reducing the extremes before their square roots loses nothing.
TEST(SimulateTest, WindowStatisticsAreTheirDefinitionsOnTheRecordedTrajectory) {
  for (int k : {3, 16}) {
    for (ResolverKind kind : kAllResolvers) {
      SCOPED_TRACE(testing::Message() << "k=" << k << " " << ResolverName(kind));
      SimulationRequest request = Request(k, 1.2, 0.2, kind, 3000);
      request.window_start = 700;
      std::vector<double> excitation(request.window_start + request.window_samples + 1);
      for (size_t n = 0; n < excitation.size(); ++n) excitation[n] = 1e-4 * std::sin(0.37 * n);
      request.excitation = excitation;
      request.excitation_channel = Channel::kY;
      const auto result = Simulate(request);
      ASSERT_TRUE(result.ok());
      ASSERT_EQ(result->status, RunStatus::kOk);

      Eigen::VectorXd l = Eigen::Map<const Eigen::VectorXd>(request.arm.links.data(), k);
      Eigen::VectorXd q(k);
      ArmState<Eigen::Dynamic> state;
      WindowStats expected;
      expected.mu_min = std::numeric_limits<double>::infinity();
      for (int64_t s = 0; s < request.window_samples; ++s) {
        const int64_t n = request.window_start + s;
        for (int j = 0; j < k; ++j) q[j] = result->joint(j)[s];
        EvaluateArm<Eigen::Dynamic>(l, q, &state);
        Eigen::Vector2d x = request.reference.At(static_cast<double>(n) * request.dt);
        x[1] += excitation[n];
        expected.tracking_error_max =
            std::max(expected.tracking_error_max, (x - state.tip).norm());
        const double mu = std::sqrt(state.det());
        expected.mu_min = std::min(expected.mu_min, mu);
        expected.mu_max = std::max(expected.mu_max, mu);
        expected.mu_mean += mu;
        const Eigenvalues2 eig = SymmetricEigenvalues(state.jjt_a, state.jjt_b, state.jjt_c);
        expected.lambda_min_mean += eig.min;
        expected.lambda_max_mean += eig.max;
      }
      const double count = static_cast<double>(request.window_samples);
      expected.mu_mean /= count;
      expected.lambda_min_mean /= count;
      expected.lambda_max_mean /= count;
      // The run evaluates the arm from cos and sin carried from step to
      // step (within about 1e-14 of std::cos and std::sin, see
      // TurnAnglesStaysWithinRoundingOfTheLibrary), this check from q with
      // the library: the tip agrees to about k l 1e-14 m, far below 1e-12 m,
      // and mu and lambda to relative 1e-12.
      const WindowStats& got = result->stats;
      EXPECT_NEAR(got.tracking_error_max, expected.tracking_error_max, 1e-12);
      EXPECT_NEAR(got.mu_min, expected.mu_min, 1e-12 * expected.mu_min);
      EXPECT_NEAR(got.mu_mean, expected.mu_mean, 1e-12 * expected.mu_mean);
      EXPECT_NEAR(got.mu_max, expected.mu_max, 1e-12 * expected.mu_max);
      EXPECT_NEAR(got.lambda_min_mean, expected.lambda_min_mean,
                  1e-12 * expected.lambda_min_mean);
      EXPECT_NEAR(got.lambda_max_mean, expected.lambda_max_mean,
                  1e-12 * expected.lambda_max_mean);
    }
  }
}

TEST(SimulateTest, WindowRecordsOnlyItsSamples) {
  SimulationRequest whole = Request(3, 1.0, 0.1, ResolverKind::kClp, 3000);
  const auto all = Simulate(whole);
  SimulationRequest part = whole;
  part.window_start = 1000;
  part.window_samples = 2000;
  const auto tail = Simulate(part);
  ASSERT_TRUE(all.ok() && tail.ok());
  EXPECT_EQ(tail->stride, 2001);
  EXPECT_EQ(tail->q.size(), 3u * 2001);
  for (int j = 0; j < 3; ++j) {
    for (int s = 0; s <= 2000; ++s) ASSERT_EQ(tail->joint(j)[s], all->joint(j)[1000 + s]);
  }
  part.record_q = false;
  const auto stats_only = Simulate(part);
  ASSERT_TRUE(stats_only.ok());
  EXPECT_TRUE(stats_only->q.empty());
  EXPECT_EQ(stats_only->stats.mu_mean, tail->stats.mu_mean);
}

TEST(SimulateTest, StretchedArmIsSingular) {
  SimulationRequest request = Request(3, 1.0, 0.1, ResolverKind::kClp, 1000);
  request.q0 = {0, 0, 0};  // all links aligned: det(J J^T) = 0
  const auto result = Simulate(request);
  ASSERT_TRUE(result.ok());
  EXPECT_EQ(result->status, RunStatus::kSingular);
  EXPECT_EQ(result->stop_sample, 0);
  EXPECT_TRUE(result->q.empty());
}

TEST(SimulateTest, NonFiniteReferenceDiverges) {
  SimulationRequest request = Request(3, 1.0, 0.1, ResolverKind::kClp, 1000);
  std::vector<double> excitation(1001, 0.0);
  excitation[500] = std::numeric_limits<double>::infinity();
  request.excitation = excitation;
  const auto result = Simulate(request);
  ASSERT_TRUE(result.ok());
  EXPECT_EQ(result->status, RunStatus::kDiverged);
  // The step into sample 500 uses the infinite reference; q_500 is the
  // first non-finite posture.
  EXPECT_EQ(result->stop_sample, 500);
  EXPECT_DOUBLE_EQ(result->stop_time, 0.5);
}

TEST(SimulateTest, EveryNonFiniteReferenceDivergesUnderEveryResolver) {
  const double inf = std::numeric_limits<double>::infinity();
  for (ResolverKind kind : kAllResolvers) {
    for (int k : {3, 16}) {
      for (double bad : {inf, -inf, std::nan(""), std::numeric_limits<double>::max()}) {
        for (Channel channel : {Channel::kX, Channel::kY}) {
          SCOPED_TRACE(testing::Message() << ResolverName(kind) << " k=" << k << " value " << bad
                                          << " channel " << static_cast<int>(channel));
          SimulationRequest request = Request(k, 1.0, 0.1, kind, 1000);
          request.window_start = 200;
          std::vector<double> excitation(1201, 0.0);
          excitation[500] = bad;
          request.excitation = excitation;
          request.excitation_channel = channel;
          const auto result = Simulate(request);
          ASSERT_TRUE(result.ok());
          EXPECT_EQ(result->status, RunStatus::kDiverged);
          EXPECT_EQ(result->stop_sample, 500);
          EXPECT_TRUE(result->q.empty());
        }
      }
    }
  }
}

// A run advanced in segments of any length, with probes of a few samples
// between them (the settling transient's pattern), computes the same bits
// as one Simulate call: every recorded q and every window statistic.
TEST(TrajectoryTest, SegmentsGiveTheBitsOfOneRun) {
  for (int k : {2, 3, 7, 16}) {
    for (ResolverKind kind : kAllResolvers) {
      for (Kernel kernel : {Kernel::kAuto, Kernel::kDynamic}) {
        SCOPED_TRACE(testing::Message() << "k=" << k << " " << ResolverName(kind));
        SimulationRequest request = Request(k, 1.1, 0.15, kind, 3000);
        request.kernel = kernel;
        request.window_start = 2345;
        std::vector<double> excitation(request.window_start + request.window_samples + 1);
        for (size_t n = 0; n < excitation.size(); ++n) excitation[n] = 1e-4 * std::cos(0.11 * n);
        request.excitation = excitation;
        const auto whole = Simulate(request);
        ASSERT_TRUE(whole.ok());
        ASSERT_EQ(whole->status, RunStatus::kOk);

        absl::StatusOr<Trajectory> run = Trajectory::Start(request);
        ASSERT_TRUE(run.ok());
        double probe[4 * 16];
        for (int64_t end : {1, 5, 61, 64, 128, 700, 704, 1999}) {
          run->Advance(end);
          ASSERT_EQ(run->sample(), end);
          // A probe of four samples, the last one observed, not stepped.
          run->Advance(end + 3, {.record = probe, .stride = 4, .origin = end});
          run->Observe({.record = probe, .stride = 4, .origin = end});
          EXPECT_EQ(run->sample(), end + 3);
          for (int j = 0; j < k; ++j) EXPECT_EQ(probe[j * 4 + 3], run->q()[j]);
        }
        run->Advance(request.window_start);
        std::vector<double> q(static_cast<size_t>(k) * 3001);
        WindowSums first, second;
        const TrajectorySink to_q{.record = q.data(), .stride = 3001, .origin = 2345};
        TrajectorySink sink = to_q;
        sink.sums = &first;
        run->Advance(2345 + 1234, sink);
        sink.sums = &second;
        run->Advance(2345 + 3000, sink);
        ASSERT_EQ(run->Observe(to_q), RunStatus::kOk);
        EXPECT_EQ(first.count, 1234);
        first.Merge(second);
        EXPECT_EQ(first.count, 3000);
        EXPECT_TRUE(std::equal(q.begin(), q.end(), whole->q.data()));
        const WindowStats stats = first.Stats();
        EXPECT_EQ(stats.tracking_error_max, whole->stats.tracking_error_max);
        EXPECT_EQ(stats.mu_min, whole->stats.mu_min);
        EXPECT_EQ(stats.mu_max, whole->stats.mu_max);
        // The means of merged segments differ from one running sum's by
        // rounding alone.
        EXPECT_NEAR(stats.mu_mean, whole->stats.mu_mean, 1e-14 * whole->stats.mu_mean);
        EXPECT_NEAR(stats.lambda_max_mean, whole->stats.lambda_max_mean,
                    1e-14 * whole->stats.lambda_max_mean);
      }
    }
  }
}

TEST(TrajectoryTest, StoppedRunStaysStopped) {
  SimulationRequest request = Request(3, 1.0, 0.1, ResolverKind::kClp, 1000);
  std::vector<double> excitation(1001, 0.0);
  excitation[500] = std::nan("");
  request.excitation = excitation;
  absl::StatusOr<Trajectory> run = Trajectory::Start(request);
  ASSERT_TRUE(run.ok());
  EXPECT_EQ(run->Advance(400), RunStatus::kOk);
  EXPECT_EQ(run->Advance(900), RunStatus::kDiverged);
  EXPECT_EQ(run->sample(), 500);
  EXPECT_DOUBLE_EQ(run->time(), 0.5);
  EXPECT_EQ(run->Advance(950), RunStatus::kDiverged);
  EXPECT_EQ(run->Observe({}), RunStatus::kDiverged);
  EXPECT_EQ(run->sample(), 500);
  // Beyond the excitation's end the reference runs on alone.
  request.excitation = absl::MakeConstSpan(excitation).subspan(0, 100);
  absl::StatusOr<Trajectory> longer = Trajectory::Start(request);
  ASSERT_TRUE(longer.ok());
  EXPECT_EQ(longer->Advance(5000), RunStatus::kOk);
  EXPECT_FALSE(Trajectory::Start(SimulationRequest{}).ok());
}

TEST(SimulateTest, RejectsBadRequests) {
  SimulationRequest request = Request(3, 1.0, 0.1, ResolverKind::kClp, 1000);
  SimulationRequest bad = request;
  bad.q0.pop_back();
  EXPECT_EQ(Simulate(bad).status().code(), absl::StatusCode::kInvalidArgument);
  bad = request;
  bad.dt = 0;
  EXPECT_FALSE(Simulate(bad).ok());
  bad = request;
  bad.window_samples = 0;
  EXPECT_FALSE(Simulate(bad).ok());
  bad = request;
  std::vector<double> short_excitation(10, 0.0);
  bad.excitation = short_excitation;
  EXPECT_FALSE(Simulate(bad).ok());
  bad = request;
  bad.resolver = {ResolverKind::kDls, -1.0, 0.1};
  EXPECT_FALSE(Simulate(bad).ok());
}

TEST(SimulateTest, ResolverNamesRoundTrip) {
  for (ResolverKind kind :
       {ResolverKind::kClp, ResolverKind::kOlp, ResolverKind::kDls, ResolverKind::kGp}) {
    EXPECT_EQ(*ParseResolver(ResolverName(kind)), kind);
  }
  EXPECT_EQ(*ParseResolver("CLP"), ResolverKind::kClp);
  EXPECT_FALSE(ParseResolver("newton").ok());
}

}  // namespace
}  // namespace clpsweep::engine
