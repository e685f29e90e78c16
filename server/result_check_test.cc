#include "server/result_check.h"

#include <string>
#include <vector>

#include "engine/point.h"
#include "gtest/gtest.h"

namespace clpsweep::server {
namespace {

engine::PointSpec Spec(int k, double r, int cycles) {
  engine::PointSpec spec;
  spec.arm = engine::EqualArm(k);
  spec.r = r;
  spec.rho = 0.1;
  spec.cycles = cycles;
  spec.transient = engine::FixedTransient(1);
  return spec;
}

// Points of every shape the engine makes, with what it computed for them.
std::vector<engine::PointSpec> Specs() {
  std::vector<engine::PointSpec> specs;
  specs.push_back(Spec(3, 1.0, 5));  // dimensions, spectrum, phase plane
  engine::PointSpec some = Spec(4, 1.5, 7);
  some.analyses.phase_plane = false;
  some.analyses.spectrum_options.decimation = 3;
  some.analyses.spectrum_options.f_max = 4;
  some.analyses.box = {3, 8};
  specs.push_back(some);
  engine::PointSpec dense = Spec(3, 1.0, 2);
  dense.analyses.phase_plane_points = 1 << 24;  // more than the window's samples
  dense.analyses.spectrum_options.f_max = 1e6;  // every bin
  dense.q0 = {0.3, -0.0, 1.2};
  specs.push_back(dense);
  engine::PointSpec doublet = Spec(3, 2.0, 20);
  doublet.experiment.excitation.kind = engine::ExcitationKind::kDoublet;
  doublet.experiment.response.bands = 30;
  specs.push_back(doublet);
  engine::PointSpec noise = Spec(4, 2.0, 20);
  noise.experiment.excitation.kind = engine::ExcitationKind::kWhiteNoise;
  noise.analyses.dimensions = false;
  specs.push_back(noise);
  engine::PointSpec singular = Spec(3, 1.0, 5);
  singular.q0 = {0, 0, 0};
  specs.push_back(singular);
  specs.push_back(Spec(3, 2.95, 5));  // unreachable: FAILED
  return specs;
}

TEST(CheckResultFitsPointTest, WhatTheEngineComputesFits) {
  const std::vector<engine::PointSpec> specs = Specs();
  const engine::PointStatus kOk = engine::PointStatus::kOk;
  const std::vector<engine::PointStatus> statuses = {
      kOk, kOk, kOk, kOk, kOk, engine::PointStatus::kSingular, engine::PointStatus::kFailed};
  for (size_t i = 0; i < specs.size(); ++i) {
    const engine::PointSpec& spec = specs[i];
    const engine::PointResult result = engine::RunPoint(spec);
    EXPECT_EQ(result.status, statuses[i]) << i << ": " << result.error;
    EXPECT_TRUE(CheckResultFitsPoint(spec, result).ok())
        << engine::PointStatusName(result.status) << " " << spec.arm.joints() << "R r=" << spec.r
        << ": " << CheckResultFitsPoint(spec, result);
  }
}

TEST(CheckResultFitsPointTest, ARunOfTheSameShapeButAnotherPointDoesNot) {
  const std::vector<engine::PointSpec> specs = Specs();
  const engine::PointResult three = engine::RunPoint(specs[0]);
  EXPECT_FALSE(CheckResultFitsPoint(specs[1], three).ok());  // 4R
  const engine::PointResult doublet = engine::RunPoint(specs[3]);
  EXPECT_FALSE(CheckResultFitsPoint(specs[0], doublet).ok());  // a response not asked for
}

TEST(CheckResultFitsPointTest, RefusesEachMismatchNamingIt) {
  const engine::PointSpec spec = Specs()[0];
  const engine::PointResult good = engine::RunPoint(spec);
  ASSERT_EQ(good.status, engine::PointStatus::kOk);
  struct Case {
    std::string what;  // in the reason
    engine::PointResult result;
  };
  std::vector<Case> cases;
  engine::PointResult r = good;
  r.joints.clear();  // the probe's hole: an OK 3R result with no joints
  cases.push_back({"0 joints", r});
  r = good;
  r.joints.push_back(r.joints.back());
  cases.push_back({"4 joints", r});
  r = good;
  r.joints[1].spectrum.reset();
  cases.push_back({"no spectrum", r});
  r = good;
  r.joints[0].dim_c->counts.pop_back();
  cases.push_back({"box-count levels", r});
  r = good;
  r.joints[2].dim_c->counts[0].j = 1;
  cases.push_back({"level 0", r});
  r = good;
  r.joints[0].spectrum->ratio.resize(100000, 1.0);
  r.joints[0].spectrum->magnitude.resize(100000, 1.0);
  cases.push_back({"spectrum of 100000", r});
  r = good;
  r.joints[0].phase_plane->q.pop_back();
  r.joints[0].phase_plane->qd.pop_back();
  cases.push_back({"phase plane", r});
  r = good;
  r.joints[0].response.emplace();
  cases.push_back({"frequency response", r});
  r = good;
  r.q0.pop_back();
  cases.push_back({"q0", r});
  r = good;
  r.error = "fine";
  cases.push_back({"OK result with an error", r});
  r = good;
  r.status = engine::PointStatus::kSingular;
  r.error = "det(J J^T) <= 1e-10";
  cases.push_back({"3 joints in a result that is not OK", r});
  r = good;
  r.dim_l.reset();
  cases.push_back({"dim_L", r});
  for (const Case& c : cases) {
    const absl::Status s = CheckResultFitsPoint(spec, c.result);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.what;
    EXPECT_NE(s.message().find(c.what), absl::string_view::npos) << c.what << ": " << s;
  }
}

}  // namespace
}  // namespace clpsweep::server
