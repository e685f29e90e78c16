#include "engine/batch.h"

#include <vector>

#include "engine/fingerprint.h"
#include "gtest/gtest.h"

namespace clpsweep::engine {
namespace {

std::vector<PointSpec> MixedSpecs() {
  std::vector<PointSpec> specs;
  for (int k : {2, 3, 4, 16}) {
    for (ResolverKind kind : {ResolverKind::kClp, ResolverKind::kGp, ResolverKind::kDls}) {
      PointSpec spec;
      spec.arm = EqualArm(k);
      spec.resolver.kind = kind;
      spec.r = 0.5 + 0.3 * k / 4.0;
      spec.rho = 0.1;
      spec.transient = FixedTransient(1);
      spec.cycles = 8;
      specs.push_back(spec);
    }
  }
  PointSpec noise = specs[3];  // 3R CLP
  noise.experiment.excitation.kind = ExcitationKind::kWhiteNoise;
  specs.push_back(noise);
  PointSpec singular = specs[3];
  singular.q0 = {0, 0, 0};
  specs.push_back(singular);
  PointSpec invalid = specs[3];
  invalid.rho = -1;
  specs.push_back(invalid);
  return specs;
}

std::vector<uint64_t> Fingerprints(const std::vector<PointResult>& results) {
  std::vector<uint64_t> out;
  for (const PointResult& r : results) out.push_back(Fingerprint(r));
  return out;
}

TEST(BatchTest, SameBitsForOneAndTwoThreadsAndAlone) {
  const std::vector<PointSpec> specs = MixedSpecs();
  std::vector<PointResult> one(specs.size()), two(specs.size()), many(specs.size());
  RunBatch(specs, absl::MakeSpan(one), 1);
  RunBatch(specs, absl::MakeSpan(two), 2);
  RunBatch(specs, absl::MakeSpan(many), 5);
  EXPECT_EQ(Fingerprints(one), Fingerprints(two));
  EXPECT_EQ(Fingerprints(one), Fingerprints(many));
  for (size_t i = 0; i < specs.size(); ++i) {
    EXPECT_EQ(Fingerprint(one[i]), Fingerprint(RunPoint(specs[i]))) << i;
  }
  // A point's result does not depend on its position in the batch.
  std::vector<PointSpec> reversed(specs.rbegin(), specs.rend());
  std::vector<PointResult> back(specs.size());
  RunBatch(reversed, absl::MakeSpan(back), 2);
  for (size_t i = 0; i < specs.size(); ++i) {
    EXPECT_EQ(Fingerprint(back[specs.size() - 1 - i]), Fingerprint(one[i]));
  }
}

TEST(BatchTest, InvalidAndSingularPointsAreData) {
  const std::vector<PointSpec> specs = MixedSpecs();
  std::vector<PointResult> results(specs.size());
  RunBatch(specs, absl::MakeSpan(results), 2);
  EXPECT_EQ(results[specs.size() - 1].status, PointStatus::kFailed);
  EXPECT_NE(results[specs.size() - 1].error.find("rho"), std::string::npos);
  EXPECT_EQ(results[specs.size() - 2].status, PointStatus::kSingular);
  for (size_t i = 0; i + 2 < specs.size(); ++i) {
    EXPECT_EQ(results[i].status, PointStatus::kOk) << i << ": " << results[i].error;
  }
}

}  // namespace
}  // namespace clpsweep::engine
