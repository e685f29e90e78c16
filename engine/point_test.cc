#include "engine/point.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include "Eigen/Eigenvalues"
#include "engine/fingerprint.h"
#include "engine/kinematics.h"
#include "engine/posture.h"
#include "engine/tangent.h"
#include "engine/version.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

PointSpec Spec(int k, double r, double rho, int cycles) {
  PointSpec spec;
  spec.arm = EqualArm(k);
  spec.r = r;
  spec.rho = rho;
  spec.cycles = cycles;
  spec.transient = FixedTransient(10);
  return spec;
}

void ExpectAllFinite(const PointResult& result) {
  for (double v : {result.tracking_error_max, result.mu_min, result.mu_mean, result.mu_max,
                   result.drift_norm, result.lambda1, result.lambda2}) {
    EXPECT_TRUE(std::isfinite(v));
  }
  if (result.dim_l) {
    EXPECT_TRUE(std::isfinite(*result.dim_l));
  }
  for (const JointMetrics& j : result.joints) {
    EXPECT_TRUE(std::isfinite(j.drift) && std::isfinite(j.dc));
    if (j.dim_c) {
      EXPECT_TRUE(std::isfinite(j.dim_c->dim) && std::isfinite(j.dim_c->r2));
    }
    if (j.spectrum) {
      for (double m : j.spectrum->magnitude) ASSERT_TRUE(std::isfinite(m));
    }
  }
}

// The paper's reference case: a non-redundant arm under CLP repeats its
// joint motion, so its phase planes are closed curves of dimension 1.
TEST(PointTest, NonRedundantArmRepeats) {
  const PointResult result = RunPoint(Spec(2, 1.0, 0.1, 100));
  ASSERT_EQ(result.status, PointStatus::kOk) << result.error;
  ExpectAllFinite(result);
  EXPECT_LT(result.drift_norm, 1e-9);
  for (const JointMetrics& joint : result.joints) {
    EXPECT_LT(joint.drift, 1e-9);
    ASSERT_TRUE(joint.dim_c);
    EXPECT_NEAR(joint.dim_c->dim, 1.0, 0.08);
    // q is periodic, so N dt dc = |q(end) - q(start)| is at most the motion
    // over the fraction of a cycle the window holds beyond 100 whole ones:
    // under a sample, |qd| dt < 1e-3 rad, over N dt = 209 s.
    EXPECT_LT(joint.dc, 1e-5);
  }
}

// Fig. 3: the 3R arm at r = 1, rho = 0.1 drifts and fills its phase planes.
TEST(PointTest, RedundantArmDriftsAndIsFractal) {
  const PointResult result = RunPoint(Spec(3, 1.0, 0.1, 500));
  ASSERT_EQ(result.status, PointStatus::kOk) << result.error;
  ExpectAllFinite(result);
  EXPECT_GT(result.drift_norm, 1e-4);
  // N dt spans 500 periods plus 0.45 of a sample, and the window starts 0.05
  // of a sample after the section 10 T: 500 sections inside, 499 differences.
  EXPECT_EQ(result.drift_cycles, 499);
  ASSERT_EQ(result.joints.size(), 3u);
  for (const JointMetrics& joint : result.joints) {
    EXPECT_GT(joint.drift, 1e-4);
    ASSERT_TRUE(joint.dim_c);
    EXPECT_GT(joint.dim_c->dim, 1.3);
    EXPECT_EQ(joint.dim_c->counts.size(), 9u);  // j = 2..10
    ASSERT_TRUE(joint.spectrum);
    ASSERT_TRUE(joint.phase_plane);
    EXPECT_LE(joint.phase_plane->q.size(), 20000u);
    EXPECT_GT(joint.phase_plane->q.size(), 19000u);
  }
  ASSERT_TRUE(result.dim_l);
  // CLP's error per step is second order in dq = J# e, so it grows as
  // 1 / sigma_min^2 where the drifting arm passes close to singular
  // postures: 1.4e-6 m over these 500 cycles, against 1e-7 m on the first few.
  EXPECT_LT(result.tracking_error_max, 1e-5);
}

// Above r_s the 3R arm converges to a periodic orbit (at r = 1.1 within
// about 360 cycles): a settling transient finds it, and the window after it
// repeats, so its phase planes are closed curves of dimension near 1 and
// its drift, still shrinking, is below the tolerance it settled to. Ten
// fixed cycles measure the convergence instead.
TEST(PointTest, SettledPointIsPeriodicWithADimensionNearOne) {
  PointSpec spec = Spec(3, 1.1, 0.1, 50);
  spec.transient = TransientOptions{};
  const PointResult settled = RunPoint(spec);
  ASSERT_EQ(settled.status, PointStatus::kOk) << settled.error;
  EXPECT_TRUE(settled.settled);
  EXPECT_EQ(settled.regime, Regime::kPeriodic);
  EXPECT_GT(settled.transient_cycles, 300);
  EXPECT_LT(settled.transient_cycles, 400);
  ASSERT_TRUE(settled.settle_step);
  EXPECT_LE(*settled.settle_step, spec.transient.tolerance);
  EXPECT_EQ(static_cast<int>(settled.settle_steps.size()), settled.transient_cycles - 1);
  EXPECT_LT(settled.drift_norm, spec.transient.tolerance);
  for (const JointMetrics& joint : settled.joints) {
    ASSERT_TRUE(joint.dim_c);
    EXPECT_LT(joint.dim_c->dim, 1.1);
  }
  spec.transient = FixedTransient(10);
  const PointResult early = RunPoint(spec);
  ASSERT_EQ(early.status, PointStatus::kOk);
  EXPECT_FALSE(early.settled);
  EXPECT_EQ(early.regime, Regime::kUnsettled);
  EXPECT_EQ(early.transient_cycles, 10);
  EXPECT_GT(early.drift_norm, 1e-4);
  EXPECT_GT(early.joints[0].dim_c->dim, 1.3);
}

// The paper's r_s for the 3R arm, at the defaults: at r = 1.0 m the motion
// drifts for ever (it has not settled after 10,000 cycles) and the settling
// transient calls it CHAOTIC; at 1.05 m it converges (within 1,400 cycles),
// and its window is a closed curve. So r_s lies in (1.0, 1.05] m, within
// 0.05 m of the paper's 1.0.
TEST(PointTest, ThreeLinkRegimeChangesBetweenOneAndOnePointZeroFiveMetres) {
  PointSpec spec = Spec(3, 1.0, 0.1, 50);
  spec.transient = TransientOptions{};
  const PointResult below = RunPoint(spec);
  ASSERT_EQ(below.status, PointStatus::kOk);
  EXPECT_EQ(below.regime, Regime::kChaotic);
  EXPECT_GT(below.joints[0].dim_c->dim, 1.4);
  spec.r = 1.05;
  const PointResult above = RunPoint(spec);
  ASSERT_EQ(above.status, PointStatus::kOk);
  EXPECT_EQ(above.regime, Regime::kPeriodic);
  EXPECT_LT(above.transient_cycles, 1500);
  for (const JointMetrics& joint : above.joints) EXPECT_LT(joint.dim_c->dim, 1.2);
}

TEST(PointTest, LyapunovDimensionByHand) {
  // lambda1 lambda2 = 1 gives ln lambda1 = -ln lambda2, dim_L = 2.
  EXPECT_NEAR(*LyapunovDimension((3 - std::sqrt(5.0)) / 2, (3 + std::sqrt(5.0)) / 2), 2.0, 1e-15);
  EXPECT_NEAR(*LyapunovDimension(0.5, 4.0), 1.5, 1e-15);  // 1 - ln(1/2)/ln 4
  EXPECT_FALSE(LyapunovDimension(0.5, 1.0).ok());
  EXPECT_FALSE(LyapunovDimension(0.0, 2.0).ok());
}

// The window of a point (3 joints, its q0, after `transient` fixed cycles,
// `cycles` long) run again, and the means of J J^T's eigenvalues over its
// samples [from, to), by Eigen's solver from the recorded angles.
struct EigenvalueMeans {
  double lmin = 0, lmax = 0;
};
EigenvalueMeans ByEigenSolver(const PointSpec& spec, const PointResult& result, int transient,
                              double from, double to) {
  SimulationRequest request;
  request.arm = spec.arm;
  request.reference = {spec.r, spec.rho, spec.w0};
  request.q0 = result.q0;
  request.window_start = SamplesForCycles(transient, spec.w0, spec.dt);
  request.window_samples = SamplesForCycles(spec.cycles, spec.w0, spec.dt);
  const auto sim = Simulate(request);
  EXPECT_TRUE(sim.ok());
  const int64_t n = request.window_samples;
  const int64_t first = static_cast<int64_t>(from * n), last = static_cast<int64_t>(to * n);
  const int k = spec.arm.joints();
  Eigen::VectorXd l = Eigen::Map<const Eigen::VectorXd>(spec.arm.links.data(), k);
  EigenvalueMeans means;
  for (int64_t s = first; s < last; ++s) {
    Eigen::VectorXd q(k);
    for (int j = 0; j < k; ++j) q[j] = sim->joint(j)[s];
    ArmState<Eigen::Dynamic> state;
    EvaluateArm<Eigen::Dynamic>(l, q, &state);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> solver(state.jacobian *
                                                          state.jacobian.transpose());
    means.lmin += solver.eigenvalues()[0];
    means.lmax += solver.eigenvalues()[1];
  }
  means.lmin /= static_cast<double>(last - first);
  means.lmax /= static_cast<double>(last - first);
  return means;
}

TEST(PointTest, EigenvalueMeansMatchAnIndependentSolver) {
  // Rerun the window with the same q0 and recompute the means of the
  // eigenvalues of J J^T from the recorded angles with Eigen's solver.
  PointSpec spec = Spec(3, 1.0, 0.1, 5);
  spec.transient = FixedTransient(1);
  const PointResult result = RunPoint(spec);
  ASSERT_EQ(result.status, PointStatus::kOk);
  const EigenvalueMeans means = ByEigenSolver(spec, result, 1, 0, 1);
  EXPECT_NEAR(result.lambda1, means.lmin, 1e-12 * means.lmax);
  EXPECT_NEAR(result.lambda2, means.lmax, 1e-12 * means.lmax);
  EXPECT_NEAR(*result.dim_l, 1 - std::log(means.lmin) / std::log(means.lmax), 1e-10);
}

// dim_L of each block of the window by hand: the window rerun from the
// point's q0 and transient, the eigenvalue means taken over each block
// [b N / B, (b + 1) N / B) from the recorded angles, dim_L = 1 - ln l1 / ln l2,
// and the spread's sample standard deviation.
TEST(PointTest, DimLBlocksMatchAHandComputation) {
  PointSpec spec = Spec(3, 1.0, 0.1, 20);
  spec.transient = FixedTransient(3);
  spec.analyses.dim_l_blocks = 4;
  const PointResult result = RunPoint(spec);
  ASSERT_EQ(result.status, PointStatus::kOk);
  ASSERT_TRUE(result.dim_l_blocks);
  ASSERT_EQ(result.dim_l_blocks->values.size(), 4u);
  std::vector<double> dims;
  for (int b = 0; b < 4; ++b) {
    // Block b is [b N / 4, (b + 1) N / 4): N = 41,888 is a multiple of 4.
    const EigenvalueMeans means = ByEigenSolver(spec, result, 3, b / 4.0, (b + 1) / 4.0);
    dims.push_back(1 - std::log(means.lmin) / std::log(means.lmax));
    EXPECT_NEAR(result.dim_l_blocks->values[b], dims.back(), 1e-10) << b;
  }
  const double mean = (dims[0] + dims[1] + dims[2] + dims[3]) / 4;
  double ss = 0;
  for (double d : dims) ss += (d - mean) * (d - mean);
  EXPECT_NEAR(result.dim_l_blocks->std, std::sqrt(ss / 3), 1e-10);
  EXPECT_EQ(result.dim_l_blocks->min, *std::min_element(result.dim_l_blocks->values.begin(),
                                                        result.dim_l_blocks->values.end()));
  EXPECT_EQ(result.dim_l_blocks->max, *std::max_element(result.dim_l_blocks->values.begin(),
                                                        result.dim_l_blocks->values.end()));
  // The blocks' spread is real: the window's dim_L wanders (docs/MODEL.md section 4).
  EXPECT_GT(result.dim_l_blocks->max - result.dim_l_blocks->min, 0.01);
}

TEST(PointTest, PoincareDriftOfALinearRamp) {
  // q_j(t) = c_j t plus a periodic part sampled exactly on the sections:
  // the drift per cycle is |c_j| T, whatever the interpolation.
  const double w0 = 3.0, dt = 0.001, period = 2 * M_PI / w0;
  SimulationResult sim;
  sim.joints = 2;
  const int64_t start = 2094, n = SamplesForCycles(20, w0, dt);
  sim.stride = n + 1;
  sim.q.resize(2 * sim.stride);
  const double c[2] = {0.01, -0.3};
  for (int j = 0; j < 2; ++j) {
    for (int64_t s = 0; s <= n; ++s) sim.q[j * sim.stride + s] = c[j] * (start + s) * dt;
  }
  double norm = 0;
  int cycles = 0;
  const std::vector<double> drift = PoincareDrift(sim, start, dt, w0, &norm, &cycles);
  // The window spans [2.094, 43.982] s: sections T .. 20T, 19 differences.
  EXPECT_EQ(cycles, 19);
  EXPECT_NEAR(drift[0], 0.01 * period, 1e-12);
  EXPECT_NEAR(drift[1], 0.3 * period, 1e-12);
  EXPECT_NEAR(norm, std::hypot(0.01, 0.3) * period, 1e-12);
}

TEST(PointTest, SingularAndFailedPointsCarryNoMetrics) {
  PointSpec spec = Spec(3, 1.0, 0.1, 5);
  spec.q0 = {0, 0, 0};
  PointResult result = RunPoint(spec);
  EXPECT_EQ(result.status, PointStatus::kSingular);
  EXPECT_FALSE(result.error.empty());
  EXPECT_TRUE(result.joints.empty());
  EXPECT_FALSE(result.dim_l);

  spec = Spec(3, 2.95, 0.1, 5);  // unreachable
  result = RunPoint(spec);
  EXPECT_EQ(result.status, PointStatus::kFailed);
  EXPECT_NE(result.error.find("unreachable"), std::string::npos) << result.error;
}

TEST(PointTest, ValidationNamesTheOffence) {
  PointSpec spec = Spec(3, 1.0, 0.1, 5);
  EXPECT_TRUE(ValidatePointSpec(spec).ok());
  PointSpec bad = spec;
  bad.arm = EqualArm(1);
  EXPECT_FALSE(ValidatePointSpec(bad).ok());
  bad = spec;
  bad.cycles = 0;
  EXPECT_FALSE(ValidatePointSpec(bad).ok());
  bad = spec;
  bad.w0 = std::nan("");
  EXPECT_FALSE(ValidatePointSpec(bad).ok());
  bad = spec;
  bad.dt = 1.0;  // 2 samples a cycle
  EXPECT_FALSE(ValidatePointSpec(bad).ok());
  bad = spec;
  bad.q0 = {0.1, 0.2};
  EXPECT_FALSE(ValidatePointSpec(bad).ok());
  bad = spec;
  bad.analyses.box.j_max = 40;
  EXPECT_FALSE(ValidatePointSpec(bad).ok());
  bad = spec;
  bad.rho = 0;
  EXPECT_EQ(ValidatePointSpec(bad).code(), absl::StatusCode::kInvalidArgument);
}

TEST(PointTest, AnOverflowingWorkspaceIsRefusedUpFront) {
  PointSpec spec = Spec(3, 1.0, 0.1, 5);
  spec.arm.links = {1e308, 1e308, 1e308};
  spec.arm.masses.clear();
  EXPECT_EQ(ValidatePointSpec(spec).code(), absl::StatusCode::kInvalidArgument);
}

// Values no arm of this kind can have are refused with the cap they break,
// before any arithmetic on them (Nt + Nc, say, would overflow an int).
TEST(PointTest, RefusesUnphysicalValuesNamingTheCap) {
  const PointSpec spec = Spec(3, 1.0, 0.1, 5);
  ASSERT_TRUE(ValidatePointSpec(spec).ok());
  const std::vector<std::pair<std::string, std::function<void(PointSpec*)>>> cases = {
      {"w0", [](PointSpec* p) { p->w0 = 2 * kMaxW0; }},
      {"dt", [](PointSpec* p) { p->dt = 2 * kMaxDt; }},
      {"r", [](PointSpec* p) { p->r = 2 * kMaxReach; }},
      {"rho", [](PointSpec* p) { p->rho = 2 * kMaxReach; }},
      {"cycles", [](PointSpec* p) { p->cycles = kMaxCycles + 1; }},
      {"transient cycles",
       [](PointSpec* p) { p->transient = FixedTransient(std::numeric_limits<int>::max()); }},
      {"phase plane",
       [](PointSpec* p) { p->analyses.phase_plane_points = std::numeric_limits<int64_t>::max(); }},
  };
  for (const auto& [what, spoil] : cases) {
    PointSpec point = spec;
    spoil(&point);
    const absl::Status s = ValidatePointSpec(point);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << what;
    EXPECT_NE(s.message().find(what), std::string::npos) << what << ": " << s;
    EXPECT_NE(s.message().find("at most"), std::string::npos) << what << ": " << s;
  }
}

TEST(PointTest, DoubletExperimentMeasuresAResponse) {
  PointSpec spec = Spec(3, 2.0, 0.1, 50);
  spec.experiment.excitation.kind = ExcitationKind::kDoublet;
  const PointResult result = RunPoint(spec);
  ASSERT_EQ(result.status, PointStatus::kOk) << result.error;
  for (const JointMetrics& joint : result.joints) {
    ASSERT_TRUE(joint.response);
    EXPECT_GT(joint.response->bands.size(), 50u);
    for (const ResponseBand& band : joint.response->bands) {
      EXPECT_TRUE(std::isfinite(band.g.real()) && std::isfinite(band.g.imag()));
      EXPECT_GT(band.w, 0);
      EXPECT_LE(band.w, 100.0);
    }
    ASSERT_TRUE(joint.response->fit) << joint.response->fit_error;
    EXPECT_GT(joint.response->fit->model.alpha, 0);
    EXPECT_LE(joint.response->fit->model.alpha, 2);
  }
}

// LYAPUNOV in a point is Benettin's method on the tangent maps of the
// point's own window: the same numbers as running it by hand on a recorded
// window from the same transient, per second and per cycle by the exact
// scales, and a Kaplan-Yorke dimension of those exponents.
TEST(PointTest, LyapunovIsTheSpectrumOfThePointsWindow) {
  PointSpec spec = Spec(3, 1.2, 0.1, 4);
  spec.analyses.lyapunov = true;
  spec.analyses.lyapunov_options.convergence_points = 8;
  const PointResult result = RunPoint(spec);
  ASSERT_EQ(result.status, PointStatus::kOk) << result.error;
  ASSERT_TRUE(result.lyapunov);
  const LyapunovResult& l = *result.lyapunov;

  SimulationRequest request;
  request.arm = spec.arm;
  request.reference = {spec.r, spec.rho, spec.w0};
  request.resolver = spec.resolver;
  request.q0 = *ArcPosture(request.arm, request.reference.At(0));
  request.window_start = SamplesForCycles(10, spec.w0, spec.dt);
  request.window_samples = SamplesForCycles(spec.cycles, spec.w0, spec.dt);
  const SimulationResult sim = *Simulate(request);
  WindowTangents tangents(spec.arm, spec.resolver, {spec.r, spec.rho, spec.w0}, spec.dt, sim,
                          request.window_start);
  const absl::StatusOr<LyapunovSpectrum> by_hand =
      Benettin(tangents, spec.analyses.lyapunov_options);
  ASSERT_TRUE(by_hand.ok()) << by_hand.status();
  // The point's window is the same run advanced in segments (the same bits,
  // simulate.h): the exponents agree to the last bit.
  EXPECT_EQ(l.spectrum.exponents, by_hand->exponents);
  EXPECT_EQ(l.spectrum.block_std, by_hand->block_std);
  EXPECT_EQ(l.spectrum.convergence_steps.size(), 8u);
  EXPECT_EQ(l.spectrum.convergence.size(), 8u * 3);
  EXPECT_EQ(l.spectrum.kaplan_yorke, KaplanYorke(l.spectrum.exponents));

  const double per_cycle = 2 * std::numbers::pi / (spec.w0 * spec.dt);
  const std::vector<double> second = l.ExponentsPerSecond(), cycle = l.ExponentsPerCycle();
  for (int j = 0; j < 3; ++j) {
    EXPECT_EQ(second[j], l.spectrum.exponents[j] / spec.dt);
    EXPECT_DOUBLE_EQ(cycle[j], l.spectrum.exponents[j] * per_cycle);
  }
  // The task-space directions contract by orders of magnitude each step.
  EXPECT_LT(l.spectrum.exponents[2], -3);
}

// Off by default: a point without it has none, and its other numbers are the
// same bits whether LYAPUNOV ran or not.
TEST(PointTest, LyapunovIsOffByDefaultAndChangesNothingElse) {
  PointSpec spec = Spec(3, 1.0, 0.1, 3);
  const PointResult plain = RunPoint(spec);
  EXPECT_FALSE(plain.lyapunov);
  spec.analyses.lyapunov = true;
  PointResult with = RunPoint(spec);
  ASSERT_TRUE(with.lyapunov);
  with.lyapunov.reset();
  EXPECT_EQ(Fingerprint(with), Fingerprint(plain));
}

// m <= 0, and a window too short for one re-orthonormalisation in each
// block, are refused before anything runs, with the reason.
TEST(PointTest, LyapunovRefusesBadOptions) {
  PointSpec spec = Spec(3, 1.0, 0.1, 1);  // 2094 steps
  spec.analyses.lyapunov = true;
  spec.analyses.lyapunov_options.reorthonormalize_every = 0;
  absl::Status s = ValidatePointSpec(spec);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("re-orthonormalisations must be >= 1"), std::string::npos) << s;
  PointResult result = RunPoint(spec);
  EXPECT_EQ(result.status, PointStatus::kFailed);
  EXPECT_FALSE(result.lyapunov);
  spec.analyses.lyapunov_options.reorthonormalize_every = 300;  // 10 blocks need 3000 steps
  s = ValidatePointSpec(spec);
  EXPECT_NE(s.message().find("too short"), std::string::npos) << s;
  spec.analyses.lyapunov_options.reorthonormalize_every = 209;  // 2090 steps: it fits
  EXPECT_TRUE(ValidatePointSpec(spec).ok());
  spec.analyses.lyapunov_options.convergence_points = kMaxConvergencePoints + 1;
  EXPECT_FALSE(ValidatePointSpec(spec).ok());
  spec.analyses.lyapunov_options.convergence_points = 100;
  spec.analyses.lyapunov_options.blocks = kMaxLyapunovBlocks + 1;
  EXPECT_FALSE(ValidatePointSpec(spec).ok());
  // Off, the options are not looked at.
  spec.analyses.lyapunov = false;
  spec.analyses.lyapunov_options.reorthonormalize_every = 0;
  EXPECT_TRUE(ValidatePointSpec(spec).ok());
}

TEST(PointTest, SamePointTwiceGivesTheSameBits) {
  PointSpec spec = Spec(4, 1.5, 0.1, 20);
  spec.experiment.excitation.kind = ExcitationKind::kWhiteNoise;
  EXPECT_EQ(Fingerprint(RunPoint(spec)), Fingerprint(RunPoint(spec)));
}

// Pins the engine's numbers to its version: if this fails after a change
// that alters any produced number, bump EngineVersion() and record the new
// fingerprint here, so that no stale cached result is served.
// Two doublet points: 3 cycles, whose record of 6,283 = 61 * 103 samples
// FFTW transforms, and 11 cycles, whose 23,038 = 2 * 11519 samples go
// through the chirp-z transform (engine/dft.h); and a settling transient.
TEST(PointTest, EngineVersionPinsTheNumbers) {
  EXPECT_EQ(EngineVersion(), "clpsweep-engine/5");
  PointSpec spec = Spec(3, 1.0, 0.1, 3);
  spec.transient = FixedTransient(1);
  spec.experiment.excitation.kind = ExcitationKind::kDoublet;
  const uint64_t fingerprint = Fingerprint(RunPoint(spec));
  EXPECT_EQ(fingerprint, 0x4148b9972b983672ull) << std::hex << "fingerprint 0x" << fingerprint;
  spec.cycles = 11;
  const uint64_t chirp_z = Fingerprint(RunPoint(spec));
  EXPECT_EQ(chirp_z, 0xbf8e2842cb8bcfddull) << std::hex << "fingerprint 0x" << chirp_z;
  PointSpec settle = Spec(3, 1.1, 0.1, 3);
  settle.transient = TransientOptions{};
  const PointResult settled = RunPoint(settle);
  EXPECT_EQ(settled.regime, Regime::kPeriodic);
  const uint64_t settling = Fingerprint(settled);
  EXPECT_EQ(settling, 0x41068163f292c9c2ull) << std::hex << "fingerprint 0x" << settling;
  // LYAPUNOV, new in engine 4 and off by default (the pins above are those
  // of engine 4 before it, unchanged in engine 5, which changed LYAPUNOV's
  // rounding alone: its tangent map matrix-free, its trigonometry carried,
  // its QR by classical Gram-Schmidt).
  spec = Spec(3, 1.0, 0.1, 3);
  spec.transient = FixedTransient(1);
  spec.analyses.lyapunov = true;
  const uint64_t lyapunov = Fingerprint(RunPoint(spec));
  EXPECT_EQ(lyapunov, 0xe911211f0313fc42ull) << std::hex << "fingerprint 0x" << lyapunov;
  // And at 16 joints, whose QR takes its projections by rows (engine 5's
  // numbers, recorded with the QR before it did).
  spec = Spec(16, 1.0, 0.1, 3);
  spec.transient = FixedTransient(1);
  spec.analyses.lyapunov = true;
  const uint64_t lyapunov16 = Fingerprint(RunPoint(spec));
  EXPECT_EQ(lyapunov16, 0xca9b9188a80c82e0ull) << std::hex << "fingerprint 0x" << lyapunov16;
}

}  // namespace
}  // namespace clpsweep::engine
