// The coordinator's logic over an in-memory store and a fake clock: what it
// accepts from clients and workers, and what it refuses.
#include "server/coordinator.h"

#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "engine/point.h"
#include "engine/sweep.h"
#include "engine/version.h"
#include "gtest/gtest.h"
#include "proto/convert.h"
#include "server/clock.h"
#include "server/honest_completion_test_util.h"
#include "server/store.h"

namespace clpsweep::server {
namespace {

// 3R and 4R CLP arms at r = 0.5, 1.0 and rho = 0.1.
v1::SweepSpec SmallSpec() {
  v1::SweepSpec spec;
  spec.set_name("small");
  spec.add_robots()->set_joints(3);
  spec.add_robots()->set_joints(4);
  spec.add_resolvers()->set_kind(v1::RESOLVER_CLP);
  spec.mutable_r()->add_values(0.5);
  spec.mutable_r()->add_values(1.0);
  spec.mutable_rho()->add_values(0.1);
  spec.set_cycles(5);
  spec.set_transient_cycles(1);
  return spec;
}

class CoordinatorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(":memory:", {});
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = *std::move(store);
    coordinator_ = std::make_unique<Coordinator>(store_.get(), &clock_, CoordinatorOptions{});
  }

  SweepInfo Submit(const v1::SweepSpec& spec) {
    absl::StatusOr<SweepInfo> info = coordinator_->Submit(spec);
    EXPECT_TRUE(info.ok()) << info.status();
    return info.ok() ? *info : SweepInfo{};
  }

  absl::StatusOr<SweepInfo> Extend(int64_t sweep_id, std::vector<double> r, int64_t* added) {
    Extension extension;
    extension.sweep_id = sweep_id;
    extension.r = std::move(r);
    return coordinator_->Extend(extension, added);
  }

  std::vector<std::string> Keys(int64_t sweep_id) {
    absl::StatusOr<std::vector<StoredPoint>> points = coordinator_->Points(sweep_id, false);
    EXPECT_TRUE(points.ok()) << points.status();
    std::vector<std::string> keys;
    for (const StoredPoint& p : points.ok() ? *points : std::vector<StoredPoint>{}) {
      keys.push_back(p.ref.key);
    }
    return keys;
  }

  FakeClock clock_;
  std::unique_ptr<Store> store_;
  std::unique_ptr<Coordinator> coordinator_;
};

TEST_F(CoordinatorTest, ExtendRefusesAnRGivenTwiceAndAddsNothing) {
  const SweepInfo info = Submit(SmallSpec());
  ASSERT_EQ(info.points_total, 4);
  int64_t added = -1;
  absl::StatusOr<SweepInfo> extended = Extend(info.id, {1.25, 1.25}, &added);
  EXPECT_EQ(extended.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(extended.status().message().find("1.25 is given twice"), absl::string_view::npos)
      << extended.status();
  EXPECT_EQ(coordinator_->Get(info.id)->points_total, 4);
  extended = Extend(info.id, {1.25}, &added);
  ASSERT_TRUE(extended.ok()) << extended.status();
  EXPECT_EQ(added, 2);  // one point per robot
  // An r the sweep has is skipped, not added again.
  extended = Extend(info.id, {1.0, 1.5}, &added);
  ASSERT_TRUE(extended.ok()) << extended.status();
  EXPECT_EQ(added, 2);
  EXPECT_EQ(extended->points_total, 8);
}

// An extension numbers its points after the last point stored, which a
// skipped point (one the sweep had) leaves above the count: numbering from
// the count would give the next extension's points indexes already held.
TEST_F(CoordinatorTest, ExtensionsNumberTheirPointsAfterTheLastStored) {
  const SweepInfo info = Submit(SmallSpec());
  ASSERT_EQ(info.points_total, 4);
  auto place = [](double r, double rho) { return engine::GridPlace{r, rho, std::nullopt}; };
  Extension first;
  first.sweep_id = info.id;
  first.robots = {1};
  first.at = {place(0.5, 0.1), place(0.75, 0.15)};  // the first is the sweep's own: skipped
  int64_t added = -1;
  ASSERT_TRUE(coordinator_->Extend(first, &added).ok());
  EXPECT_EQ(added, 1);
  EXPECT_EQ(*store_->NextPointIndex(info.id), 6);  // 4 skipped, 5 stored
  Extension second = first;
  second.at = {place(0.8, 0.2), place(0.9, 0.25)};
  ASSERT_TRUE(coordinator_->Extend(second, &added).ok());
  EXPECT_EQ(added, 2);
  absl::StatusOr<std::vector<StoredPoint>> points = coordinator_->Points(info.id, false);
  ASSERT_TRUE(points.ok());
  std::vector<int64_t> indexes;
  for (const StoredPoint& p : *points) indexes.push_back(p.ref.index);
  EXPECT_EQ(indexes, (std::vector<int64_t>{0, 1, 2, 3, 5, 6, 7}));
  EXPECT_EQ(coordinator_->Get(info.id)->points_total, 7);
  // The store's seek and the interface's default (every point read) agree.
  EXPECT_EQ(*store_->NextPointIndex(info.id), 8);
  EXPECT_EQ(*store_->Store::NextPointIndex(info.id), 8);
  EXPECT_EQ(store_->NextPointIndex(info.id + 1).status().code(), absl::StatusCode::kNotFound);
}

// A regime map's points: places along r and rho at once, for one robot;
// a place added again (a resumed map) adds nothing, and a refused request
// stores nothing.
TEST_F(CoordinatorTest, ExtendAtPlacesAddsEachPointOnce) {
  const SweepInfo info = Submit(SmallSpec());
  auto place = [](double r, double rho) { return engine::GridPlace{r, rho, std::nullopt}; };
  Extension request;
  request.sweep_id = info.id;
  request.robots = {1};
  request.at.push_back(place(0.75, 0.15));
  request.at.push_back(place(0.5, 0.1));  // the sweep's own point: skipped
  int64_t added = -1;
  absl::StatusOr<SweepInfo> extended = coordinator_->Extend(request, &added);
  ASSERT_TRUE(extended.ok()) << extended.status();
  EXPECT_EQ(added, 1);
  absl::StatusOr<std::vector<StoredPoint>> points = coordinator_->Points(info.id, false);
  ASSERT_TRUE(points.ok());
  ASSERT_EQ(points->size(), 5u);
  EXPECT_EQ(points->back().ref.joints, 4);
  EXPECT_EQ(points->back().ref.r, 0.75);
  EXPECT_EQ(points->back().ref.rho, 0.15);
  // Again (a resumed map): nothing added.
  ASSERT_TRUE(coordinator_->Extend(request, &added).ok());
  EXPECT_EQ(added, 0);
  EXPECT_EQ(coordinator_->Get(info.id)->points_total, 5);

  Extension both = request;
  both.r.push_back(1.5);
  EXPECT_EQ(coordinator_->Extend(both, &added).status().code(), absl::StatusCode::kInvalidArgument);
  Extension twice;
  twice.sweep_id = info.id;
  twice.at = {place(0.8, 0.2), place(0.8, 0.2)};
  absl::StatusOr<SweepInfo> refused = coordinator_->Extend(twice, &added);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("the same place"), absl::string_view::npos)
      << refused.status();
  Extension unreachable;
  unreachable.sweep_id = info.id;
  unreachable.at = {place(0.9, 0.2), place(2.95, 0.2)};
  EXPECT_EQ(coordinator_->Extend(unreachable, &added).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(coordinator_->Get(info.id)->points_total, 5);  // nothing of either stored
}

TEST_F(CoordinatorTest, SubmitRefusesRepeatedValuesAndResolvers) {
  v1::SweepSpec spec = SmallSpec();
  spec.mutable_r()->add_values(0.5);
  EXPECT_EQ(coordinator_->Submit(spec).status().code(), absl::StatusCode::kInvalidArgument);
  spec = SmallSpec();
  spec.add_resolvers()->set_kind(v1::RESOLVER_CLP);
  absl::StatusOr<SweepInfo> refused = coordinator_->Submit(spec);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("resolvers[1]"), absl::string_view::npos)
      << refused.status();
  EXPECT_TRUE(coordinator_->List(10)->empty());
}

// r = -0.0 and r = 0.0 are one point, in a submission and in an extension.
TEST_F(CoordinatorTest, MinusZeroAndZeroAreOnePoint) {
  v1::SweepSpec minus = SmallSpec();
  minus.mutable_r()->clear_values();
  minus.mutable_r()->add_values(-0.0);
  v1::SweepSpec plus = minus;
  plus.mutable_r()->set_values(0, 0.0);
  const SweepInfo a = Submit(minus);
  const SweepInfo b = Submit(plus);
  EXPECT_EQ(Keys(a.id), Keys(b.id));
  int64_t added = -1;
  ASSERT_TRUE(Extend(b.id, {-0.0}, &added).ok());
  EXPECT_EQ(added, 0);
}

TEST_F(CoordinatorTest, RefusesWorkerTextOverItsBound) {
  Submit(SmallSpec());
  const std::string huge(1 << 20, 'w');
  LeaseRequest lease{huge, std::string(engine::EngineVersion()), 1};
  EXPECT_EQ(coordinator_->Lease(lease).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(coordinator_->Heartbeat({huge, {}}).status().code(),
            absl::StatusCode::kInvalidArgument);

  lease.worker_id = "w1";
  absl::StatusOr<Leases> leased = coordinator_->Lease(lease);
  ASSERT_TRUE(leased.ok()) << leased.status();
  ASSERT_EQ(leased->jobs.size(), 1u);
  JobFailure fail{"w1", leased->jobs[0].job_id, leased->jobs[0].lease_token, huge};
  absl::Status failed = coordinator_->Fail(fail);
  EXPECT_EQ(failed.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_LT(failed.message().size(), 200u);
  fail.error = "out of memory";
  EXPECT_TRUE(coordinator_->Fail(fail).ok());
}

TEST_F(CoordinatorTest, SubmitRefusesANameOverItsBound) {
  v1::SweepSpec spec = SmallSpec();
  spec.set_name(std::string(10 << 20, 'n'));
  absl::StatusOr<SweepInfo> refused = coordinator_->Submit(spec);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_LT(refused.status().message().size(), 200u);
  EXPECT_TRUE(coordinator_->List(10)->empty());
}

// A completion must be the job's: from the worker holding the lease, for
// its points and no other, each result of the shape its point implies and
// of this engine version. Anything else is refused and stores nothing.
TEST_F(CoordinatorTest, CompletionsMustMatchTheirJob) {
  const SweepInfo info = Submit(SmallSpec());
  absl::StatusOr<Leases> leased =
      coordinator_->Lease({"w1", std::string(engine::EngineVersion()), 2});
  ASSERT_TRUE(leased.ok()) << leased.status();
  ASSERT_EQ(leased->jobs.size(), 2u);
  const LeasedJob& job = leased->jobs[0];
  const Completion honest = HonestCompletion(job, "w1");

  Completion bad = honest;
  bad.results[0].result.joints.clear();  // an OK 3R result with 0 joints
  absl::Status s = coordinator_->Complete(bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find("0 joints"), absl::string_view::npos) << s;

  bad = honest;
  ASSERT_TRUE(bad.results[1].result.joints[0].spectrum.has_value());
  bad.results[1].result.joints[0].spectrum->ratio.clear();
  bad.results[1].result.joints[0].spectrum->magnitude.clear();
  EXPECT_EQ(coordinator_->Complete(bad).code(), absl::StatusCode::kInvalidArgument);

  bad = honest;
  bad.worker_id = "w2";
  s = coordinator_->Complete(bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;

  bad = honest;
  bad.results[0].engine_version = "engine-0";
  s = coordinator_->Complete(bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;
  EXPECT_NE(s.message().find("engine-0"), absl::string_view::npos) << s;

  bad = honest;
  bad.results.push_back(HonestCompletion(leased->jobs[1], "w1").results[0]);  // another job's
  EXPECT_EQ(coordinator_->Complete(bad).code(), absl::StatusCode::kInvalidArgument);

  bad = honest;
  bad.results.pop_back();
  EXPECT_EQ(coordinator_->Complete(bad).code(), absl::StatusCode::kInvalidArgument);

  EXPECT_EQ(coordinator_->Get(info.id)->points_done, 0);
  ASSERT_TRUE(coordinator_->Complete(honest).ok());
  EXPECT_EQ(coordinator_->Get(info.id)->points_done, 2);
}

// A coordinator checks a completion against the job its lease handed out;
// one that did not lease it (started after the lease, on the same store)
// reads the job back and checks the same.
TEST_F(CoordinatorTest, CompletionsOfLeasesFromBeforeARestartAreCheckedAlike) {
  const SweepInfo info = Submit(SmallSpec());
  absl::StatusOr<Leases> leased =
      coordinator_->Lease({"w1", std::string(engine::EngineVersion()), 2});
  ASSERT_TRUE(leased.ok()) << leased.status();
  ASSERT_EQ(leased->jobs.size(), 2u);
  Coordinator restarted(store_.get(), &clock_, CoordinatorOptions{});
  for (Coordinator* c : {coordinator_.get(), &restarted}) {
    const LeasedJob& job = leased->jobs[c == &restarted ? 1 : 0];
    const Completion honest = HonestCompletion(job, "w1");
    Completion bad = honest;
    bad.results[0].result.joints.clear();  // an OK 3R result with 0 joints
    absl::Status s = c->Complete(bad);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_NE(s.message().find("0 joints"), absl::string_view::npos) << s;
    bad = honest;
    bad.results[0].key =
        HonestCompletion(leased->jobs[c == &restarted ? 0 : 1], "w1").results[0].key;
    EXPECT_EQ(c->Complete(bad).code(), absl::StatusCode::kInvalidArgument);
    // A lease token that is not the job's: refused whoever checks it.
    bad = honest;
    bad.lease_token += 1000;
    EXPECT_EQ(c->Complete(bad).code(), absl::StatusCode::kFailedPrecondition);
    ASSERT_TRUE(c->Complete(honest).ok());
    // Its retry (the lease no longer kept) is acknowledged and lands once.
    ASSERT_TRUE(c->Complete(honest).ok());
  }
  EXPECT_EQ(coordinator_->Get(info.id)->points_done, 4);
}

// The worker calls in domain types, over the fake clock (lease TTL 30 s).
class CoordinatorJobsTest : public CoordinatorTest {
 protected:
  absl::StatusOr<Leases> Lease(const std::string& worker_id, int max_jobs) {
    return coordinator_->Lease({worker_id, std::string(engine::EngineVersion()), max_jobs});
  }
  CoordinatorStats Stats() {
    absl::StatusOr<CoordinatorStats> stats = coordinator_->Stats();
    EXPECT_TRUE(stats.ok()) << stats.status();
    return stats.ok() ? *stats : CoordinatorStats{};
  }
};

TEST_F(CoordinatorJobsTest, ALeaseCarriesItsJobsPointsAndTtl) {
  const SweepInfo info = Submit(SmallSpec());
  absl::StatusOr<Leases> leased = Lease("w1", 0);  // 0 asks for one
  ASSERT_TRUE(leased.ok()) << leased.status();
  EXPECT_EQ(leased->lease_ttl_s, 30);
  ASSERT_EQ(leased->jobs.size(), 1u);
  const LeasedJob& job = leased->jobs[0];
  EXPECT_EQ(job.sweep_id, info.id);
  EXPECT_EQ(job.worker_id, "w1");
  EXPECT_EQ(job.attempt, 1);
  EXPECT_GT(job.lease_token, 0);
  // Two points a job (the default), in index order: the 3R arm at both r.
  ASSERT_EQ(job.points.size(), 2u);
  EXPECT_EQ(job.points[0].index, 0);
  EXPECT_EQ(job.points[1].index, 1);
  EXPECT_EQ(job.points[0].joints, 3);
  EXPECT_EQ(job.points[0].r, 0.5);
  EXPECT_EQ(job.points[1].r, 1.0);
  EXPECT_EQ(Keys(info.id)[0], job.points[0].key);
  v1::SweepSpec spec;
  ASSERT_TRUE(spec.ParseFromString(job.spec));
  EXPECT_EQ(spec.name(), "small");

  // Another engine's worker gets nothing.
  absl::StatusOr<Leases> other = coordinator_->Lease({"w2", "engine-0", 4});
  EXPECT_EQ(other.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(other.status().message().find("engine-0"), absl::string_view::npos);
  leased = Lease("w2", 4);
  ASSERT_TRUE(leased.ok());
  EXPECT_EQ(leased->jobs.size(), 1u);  // the sweep's other job, and no more
}

// A lease not renewed within the TTL expires: the job goes to the next
// worker under a new token, and the first worker's heartbeat and upload,
// carrying the old one, are refused and store nothing.
TEST_F(CoordinatorJobsTest, AnExpiredLeaseGoesElsewhereAndItsHolderIsRefused) {
  const SweepInfo info = Submit(SmallSpec());
  absl::StatusOr<Leases> first = Lease("w1", 1);
  ASSERT_TRUE(first.ok() && first->jobs.size() == 1) << first.status();
  const LeasedJob held = first->jobs[0];
  const Completion late = HonestCompletion(held, "w1");

  clock_.Advance(29);  // inside the TTL: not leased again
  absl::StatusOr<Leases> second = Lease("w2", 2);
  ASSERT_TRUE(second.ok());
  ASSERT_EQ(second->jobs.size(), 1u);
  EXPECT_NE(second->jobs[0].job_id, held.job_id);
  clock_.Advance(2);  // 31 s since the lease: expired
  second = Lease("w2", 2);
  ASSERT_TRUE(second.ok());
  ASSERT_EQ(second->jobs.size(), 1u);
  const LeasedJob& again = second->jobs[0];
  EXPECT_EQ(again.job_id, held.job_id);
  EXPECT_GT(again.lease_token, held.lease_token);
  EXPECT_EQ(again.attempt, 2);
  EXPECT_EQ(Stats().store.leases_expired, 1);

  absl::StatusOr<std::vector<JobLease>> revoked =
      coordinator_->Heartbeat({"w1", {{held.job_id, held.lease_token}}});
  ASSERT_TRUE(revoked.ok()) << revoked.status();
  ASSERT_EQ(revoked->size(), 1u);
  EXPECT_EQ((*revoked)[0].job_id, held.job_id);
  EXPECT_EQ((*revoked)[0].lease_token, held.lease_token);

  const absl::Status stale = coordinator_->Complete(late);
  EXPECT_EQ(stale.code(), absl::StatusCode::kFailedPrecondition) << stale;
  EXPECT_EQ(coordinator_->Get(info.id)->points_done, 0);
  EXPECT_EQ(Stats().activity.results_refused, 2);
  // Nor may the old holder give the job back.
  EXPECT_EQ(coordinator_->Fail({"w1", held.job_id, held.lease_token, "gave up"}).code(),
            absl::StatusCode::kFailedPrecondition);

  ASSERT_TRUE(coordinator_->Complete(HonestCompletion(again, "w2")).ok());
  EXPECT_EQ(coordinator_->Get(info.id)->points_done, 2);
}

// A heartbeat within the TTL extends the lease from now: the job stays the
// worker's past its first TTL, and another worker's heartbeat for it is
// revoked without touching the holder's lease.
TEST_F(CoordinatorJobsTest, AHeartbeatKeepsTheLease) {
  const SweepInfo info = Submit(SmallSpec());
  absl::StatusOr<Leases> leased = Lease("w1", 2);
  ASSERT_TRUE(leased.ok() && leased->jobs.size() == 2) << leased.status();
  std::vector<JobLease> mine;
  for (const LeasedJob& job : leased->jobs) mine.push_back({job.job_id, job.lease_token});
  for (int beat = 0; beat < 4; ++beat) {
    clock_.Advance(20);  // 80 s in all, each renewal 20 s after the last
    absl::StatusOr<std::vector<JobLease>> revoked = coordinator_->Heartbeat({"w1", mine});
    ASSERT_TRUE(revoked.ok()) << revoked.status();
    EXPECT_TRUE(revoked->empty()) << "beat " << beat;
    absl::StatusOr<Leases> other = Lease("w2", 4);
    ASSERT_TRUE(other.ok());
    EXPECT_TRUE(other->jobs.empty()) << "beat " << beat;
  }
  absl::StatusOr<std::vector<JobLease>> theirs = coordinator_->Heartbeat({"w2", {mine[0]}});
  ASSERT_TRUE(theirs.ok());
  EXPECT_EQ(theirs->size(), 1u);
  EXPECT_EQ(Stats().store.leases_expired, 0);
  for (const LeasedJob& job : leased->jobs) {
    ASSERT_TRUE(coordinator_->Complete(HonestCompletion(job, "w1")).ok());
  }
  EXPECT_EQ(coordinator_->Get(info.id)->state, SweepState::kDone);

  std::vector<JobLease> too_many(16385, mine[0]);
  EXPECT_EQ(coordinator_->Heartbeat({"w1", too_many}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// A worker retries an upload whose reply it never saw: the repeat is
// accepted and changes nothing, so each result lands once.
TEST_F(CoordinatorJobsTest, ARepeatedCompletionLandsOnce) {
  const SweepInfo info = Submit(SmallSpec());
  absl::StatusOr<Leases> leased = Lease("w1", 1);
  ASSERT_TRUE(leased.ok() && leased->jobs.size() == 1) << leased.status();
  const Completion completion = HonestCompletion(leased->jobs[0], "w1");
  ASSERT_TRUE(coordinator_->Complete(completion).ok());
  const StoreStats once = Stats().store;
  EXPECT_EQ(once.results, 2);
  EXPECT_EQ(once.jobs_done, 1);
  ASSERT_TRUE(coordinator_->Complete(completion).ok());
  const StoreStats twice = Stats().store;
  EXPECT_EQ(twice.results, 2);
  EXPECT_EQ(twice.jobs_done, 1);
  absl::StatusOr<SweepInfo> after = coordinator_->Get(info.id);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->points_done, 2);
  EXPECT_EQ(after->jobs_done, 1);
  // The results stored are the first upload's, bit for bit.
  absl::StatusOr<StoredPoint> point = coordinator_->Point(info.id, 0);
  ASSERT_TRUE(point.ok() && point->result.has_value());
  EXPECT_EQ(point->result->status, completion.results[0].result.status);
  EXPECT_EQ(point->result->mu_mean, completion.results[0].result.mu_mean);
  // A job done is not leased again, whatever the clock.
  clock_.Advance(100);
  absl::StatusOr<Leases> rest = Lease("w2", 4);
  ASSERT_TRUE(rest.ok());
  ASSERT_EQ(rest->jobs.size(), 1u);
  EXPECT_NE(rest->jobs[0].job_id, leased->jobs[0].job_id);
}

// A failure uses one of the job's three attempts; the third stores its
// points FAILED with the worker's error. A release (the worker stopping)
// uses none and puts the job back at once.
TEST_F(CoordinatorJobsTest, FailuresUseAttemptsAndAReleaseUsesNone) {
  const SweepInfo info = Submit(SmallSpec());
  absl::StatusOr<Leases> leased = Lease("w1", 1);
  ASSERT_TRUE(leased.ok() && leased->jobs.size() == 1) << leased.status();
  const int64_t job_id = leased->jobs[0].job_id;
  ASSERT_TRUE(coordinator_
                  ->Fail({"w1", job_id, leased->jobs[0].lease_token, "stopping",
                          /*release=*/true})
                  .ok());
  for (int attempt = 1; attempt <= 3; ++attempt) {
    leased = Lease("w1", 1);
    ASSERT_TRUE(leased.ok() && leased->jobs.size() == 1) << leased.status();
    ASSERT_EQ(leased->jobs[0].job_id, job_id);
    EXPECT_EQ(leased->jobs[0].attempt, attempt);
    ASSERT_TRUE(
        coordinator_->Fail({"w1", job_id, leased->jobs[0].lease_token, "out of memory"}).ok());
    EXPECT_EQ(coordinator_->Get(info.id)->points_failed, attempt < 3 ? 0 : 2);
  }
  absl::StatusOr<StoredPoint> point = coordinator_->Point(info.id, 0);
  ASSERT_TRUE(point.ok() && point->result.has_value());
  EXPECT_EQ(point->result->status, engine::PointStatus::kFailed);
  EXPECT_NE(point->result->error.find("out of memory"), std::string::npos) << point->result->error;
  leased = Lease("w1", 4);
  ASSERT_TRUE(leased.ok());
  ASSERT_EQ(leased->jobs.size(), 1u);  // only the other job is left
  EXPECT_NE(leased->jobs[0].job_id, job_id);
}

// What the RPC edge cannot decode never reaches Complete, but counts among
// the results refused, as a result refused here does.
TEST_F(CoordinatorJobsTest, RefusedResultsAreCounted) {
  Submit(SmallSpec());
  absl::StatusOr<Leases> leased = Lease("w1", 1);
  ASSERT_TRUE(leased.ok() && leased->jobs.size() == 1) << leased.status();
  Completion bad = HonestCompletion(leased->jobs[0], "w1");
  bad.results[0].key = std::string(65, 'f');  // no SHA-256
  const absl::Status refused = coordinator_->Complete(bad);
  EXPECT_EQ(refused.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(refused.message().find("fffff"), absl::string_view::npos) << refused;
  EXPECT_EQ(Stats().activity.results_refused, 2);
  coordinator_->CompletionRefused("w1", 3);
  coordinator_->CompletionRefused("", 5);  // no worker: not one to count
  EXPECT_EQ(Stats().activity.results_refused, 5);
  EXPECT_EQ(Stats().activity.results_ingested, 0);
}

// A store that counts the sweep-status reads it answers, and those asked
// while a listener runs, around a real in-memory store.
class CountingStore : public Store {
 public:
  explicit CountingStore(std::unique_ptr<Store> store) : store_(std::move(store)) {}

  int status_reads() const { return status_reads_.load(); }
  int reads_in_listeners() const { return reads_in_listeners_.load(); }
  // Set by a test's listeners while they run (on the calling thread).
  static thread_local bool in_listener;

  absl::StatusOr<SweepInfo> GetSweep(int64_t sweep_id) override {
    ++status_reads_;
    if (in_listener) ++reads_in_listeners_;
    return store_->GetSweep(sweep_id);
  }

  absl::StatusOr<SweepInfo> CreateSweep(const NewSweep& sweep, double now) override {
    return store_->CreateSweep(sweep, now);
  }
  absl::StatusOr<SweepInfo> AddPoints(int64_t sweep_id,
                                      const std::vector<engine::SweepPoint>& points,
                                      double now) override {
    return store_->AddPoints(sweep_id, points, now);
  }
  absl::StatusOr<int64_t> AppendPoints(int64_t sweep_id,
                                       const std::vector<engine::SweepPoint>& points,
                                       double now) override {
    return store_->AppendPoints(sweep_id, points, now);
  }
  absl::StatusOr<std::vector<SweepToWrite>> SweepsToWrite() override {
    return store_->SweepsToWrite();
  }
  absl::StatusOr<std::string> GetSweepSpec(int64_t sweep_id) override {
    return store_->GetSweepSpec(sweep_id);
  }
  absl::StatusOr<std::vector<SweepInfo>> ListSweeps(int limit) override {
    return store_->ListSweeps(limit);
  }
  absl::StatusOr<SweepInfo> CancelSweep(int64_t sweep_id, double now) override {
    return store_->CancelSweep(sweep_id, now);
  }
  absl::StatusOr<std::vector<LeasedJob>> LeaseJobs(const std::string& worker_id, int max_jobs,
                                                   int max_points, double now,
                                                   double ttl) override {
    return store_->LeaseJobs(worker_id, max_jobs, max_points, now, ttl);
  }
  absl::StatusOr<std::vector<JobLease>> Heartbeat(const std::string& worker_id,
                                                  const std::vector<JobLease>& leases, double now,
                                                  double ttl) override {
    return store_->Heartbeat(worker_id, leases, now, ttl);
  }
  absl::Status CompleteJob(int64_t job_id, int64_t lease_token, const std::string& worker_id,
                           const std::vector<KeyedResult>& results, double now) override {
    return store_->CompleteJob(job_id, lease_token, worker_id, results, now);
  }
  absl::Status FailJob(int64_t job_id, int64_t lease_token, const std::string& worker_id,
                       const std::string& error, bool release, double now) override {
    return store_->FailJob(job_id, lease_token, worker_id, error, release, now);
  }
  absl::StatusOr<LeasedJob> GetJob(int64_t job_id) override { return store_->GetJob(job_id); }
  absl::StatusOr<std::vector<StoredPoint>> GetSweepPoints(int64_t sweep_id,
                                                          bool with_arrays) override {
    return store_->GetSweepPoints(sweep_id, with_arrays);
  }
  absl::StatusOr<std::vector<StoredPoint>> GetSweepPointsPage(int64_t sweep_id, int64_t after_index,
                                                              int max_points,
                                                              int64_t max_bytes) override {
    return store_->GetSweepPointsPage(sweep_id, after_index, max_points, max_bytes);
  }
  absl::StatusOr<StoredPoint> GetPoint(int64_t sweep_id, int64_t index) override {
    return store_->GetPoint(sweep_id, index);
  }
  absl::StatusOr<StoreStats> Stats() override { return store_->Stats(); }

 private:
  std::unique_ptr<Store> store_;
  std::atomic<int> status_reads_{0};
  std::atomic<int> reads_in_listeners_{0};
};

thread_local bool CountingStore::in_listener = false;

// The listener contract (coordinator.h): however many watch a sweep, a
// change costs one status read of each watched sweep, made before the
// listeners run, and each listener is handed its sweep's new status. A
// result is stored by point, so a job of another sweep holding the same
// points moves a watched sweep too; once nobody watches, nothing is read.
TEST(CoordinatorListenerTest, OneStatusReadPerWatchedSweepOutsideTheListeners) {
  absl::StatusOr<std::unique_ptr<Store>> opened = OpenSqliteStore(":memory:", {});
  ASSERT_TRUE(opened.ok()) << opened.status();
  CountingStore store(*std::move(opened));
  FakeClock clock;
  Coordinator coordinator(&store, &clock, CoordinatorOptions{});
  v1::SweepSpec elsewhere = SmallSpec();
  elsewhere.mutable_rho()->set_values(0, 0.2);  // other points
  absl::StatusOr<SweepInfo> watched = coordinator.Submit(SmallSpec());
  absl::StatusOr<SweepInfo> twin = coordinator.Submit(SmallSpec());  // the same points
  absl::StatusOr<SweepInfo> other = coordinator.Submit(elsewhere);
  ASSERT_TRUE(watched.ok() && twin.ok() && other.ok());

  constexpr int kWatchers = 5;
  std::vector<std::vector<int64_t>> seen(kWatchers);  // points_done handed to each
  std::vector<int64_t> handles;
  for (int w = 0; w < kWatchers; ++w) {
    handles.push_back(
        coordinator.Subscribe(watched->id, [&seen, w](const absl::StatusOr<SweepInfo>& status) {
          CountingStore::in_listener = true;
          seen[w].push_back(status.ok() ? status->points_done : -1);
          CountingStore::in_listener = false;
        }));
  }
  std::vector<int64_t> other_seen;
  handles.push_back(
      coordinator.Subscribe(other->id, [&other_seen](const absl::StatusOr<SweepInfo>& status) {
        other_seen.push_back(status.ok() ? status->points_done : -1);
      }));

  int before = store.status_reads();
  absl::StatusOr<Leases> leased =
      coordinator.Lease({"w1", std::string(engine::EngineVersion()), 6});
  ASSERT_TRUE(leased.ok()) << leased.status();
  EXPECT_EQ(store.status_reads(), before + 2);  // leasing may requeue: both watched sweeps
  // Oldest sweep first, two jobs of two points each.
  ASSERT_EQ(leased->jobs.size(), 6u);
  ASSERT_EQ(leased->jobs[2].sweep_id, twin->id);
  for (auto& s : seen) s.clear();
  other_seen.clear();

  // The twin's first job holds the watched sweep's first two points.
  before = store.status_reads();
  ASSERT_TRUE(coordinator.Complete(HonestCompletion(leased->jobs[2], "w1")).ok());
  EXPECT_EQ(store.status_reads(), before + 2);  // one each for 5 + 1 listeners
  for (int w = 0; w < kWatchers; ++w) {
    EXPECT_EQ(seen[w], std::vector<int64_t>({2})) << "watcher " << w;
  }
  EXPECT_EQ(other_seen, std::vector<int64_t>({0}));

  // Publish, as a new watcher asks for its first status: one read, for
  // that sweep's listeners only.
  before = store.status_reads();
  coordinator.Publish(watched->id);
  EXPECT_EQ(store.status_reads(), before + 1);
  for (int w = 0; w < kWatchers; ++w) {
    EXPECT_EQ(seen[w], std::vector<int64_t>({2, 2})) << "watcher " << w;
  }
  EXPECT_EQ(other_seen.size(), 1u);
  EXPECT_EQ(store.reads_in_listeners(), 0);

  // An unsubscribed listener hears nothing more; with none left, nothing
  // is read.
  for (int w = 1; w < kWatchers; ++w) coordinator.Unsubscribe(handles[w]);
  ASSERT_TRUE(coordinator.Complete(HonestCompletion(leased->jobs[1], "w1")).ok());
  EXPECT_EQ(seen[0].back(), 4);
  EXPECT_EQ(seen[1].size(), 2u);
  coordinator.Unsubscribe(handles[0]);
  coordinator.Unsubscribe(handles[kWatchers]);
  before = store.status_reads();
  ASSERT_TRUE(coordinator.Complete(HonestCompletion(leased->jobs[0], "w1")).ok());
  coordinator.Publish(watched->id);
  EXPECT_EQ(store.status_reads(), before);
}

// A store that cannot take a job's results (a fault injected by a trigger
// here; a corrupt page in the probe) fails the job with the reason, as a
// worker's error would, instead of refusing its upload every few seconds
// forever: the job runs again while it has attempts, then its points are
// stored FAILED with the store's error and the sweep ends.
TEST(CoordinatorStoreFaultTest, AStoreErrorFailsTheJobWithTheReason) {
  const std::string path =
      absl::StrCat(::testing::TempDir(), "/clpsweep_coordinator_fault_", getpid(), ".db");
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
  StoreOptions store_options;
  store_options.max_attempts = 2;
  absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(path, store_options);
  ASSERT_TRUE(store.ok()) << store.status();
  FakeClock clock;
  Coordinator coordinator(store->get(), &clock, CoordinatorOptions{});
  absl::StatusOr<SweepInfo> info = coordinator.Submit(SmallSpec());
  ASSERT_TRUE(info.ok()) << info.status();

  const LeaseRequest lease{"w1", std::string(engine::EngineVersion()), 2};
  absl::StatusOr<Leases> leased = coordinator.Lease(lease);
  ASSERT_TRUE(leased.ok() && leased->jobs.size() == 2) << leased.status();
  const std::string broken_key = leased->jobs[0].points[0].key;
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(
      sqlite3_exec(
          db,
          absl::StrCat("CREATE TRIGGER fault BEFORE INSERT ON result_joints WHEN "
                       "NEW.point_id = (SELECT point_id FROM sweep_points WHERE point_key = '",
                       broken_key, "') BEGIN SELECT RAISE(ABORT, 'injected store fault'); END")
              .c_str(),
          nullptr, nullptr, nullptr),
      SQLITE_OK);
  sqlite3_close(db);

  for (int attempt = 1; attempt <= 2; ++attempt) {
    absl::Status refused;
    if (attempt == 1) {
      // With the other job in one CompleteAll (a worker's CompleteJobs):
      // the other is stored all the same.
      std::vector<Completion> both;
      both.push_back(HonestCompletion(leased->jobs[0], "w1"));
      both.push_back(HonestCompletion(leased->jobs[1], "w1"));
      const std::vector<absl::Status> statuses = coordinator.CompleteAll(std::move(both));
      ASSERT_EQ(statuses.size(), 2u);
      refused = statuses[0];
      EXPECT_TRUE(statuses[1].ok()) << statuses[1];
    } else {
      refused = coordinator.Complete(HonestCompletion(leased->jobs[0], "w1"));
    }
    // Not a code a worker retries: the job is no longer its to complete.
    EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition) << refused;
    EXPECT_NE(refused.message().find("injected store fault"), absl::string_view::npos) << refused;
    if (attempt == 1) {
      leased = coordinator.Lease(lease);
      ASSERT_TRUE(leased.ok() && leased->jobs.size() == 1) << leased.status();
    }
  }
  absl::StatusOr<SweepInfo> done = coordinator.Get(info->id);
  ASSERT_TRUE(done.ok());
  EXPECT_EQ(done->state, SweepState::kDone);
  EXPECT_EQ(done->points_failed, 2);
  absl::StatusOr<StoredPoint> point = coordinator.Point(info->id, 0);
  ASSERT_TRUE(point.ok() && point->result.has_value());
  EXPECT_EQ(point->result->status, engine::PointStatus::kFailed);
  EXPECT_NE(point->result->error.find("injected store fault"), std::string::npos)
      << point->result->error;
  leased = coordinator.Lease(lease);
  ASSERT_TRUE(leased.ok());
  EXPECT_TRUE(leased->jobs.empty());
  store->reset();
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
}

// 3R CLP arms at 5 r x 3 rho x 4 w0 = 60 points, 4 a job.
v1::SweepSpec SixtyPointSpec() {
  v1::SweepSpec spec = SmallSpec();
  spec.set_name("sixty");
  spec.clear_robots();
  spec.add_robots()->set_joints(3);
  spec.mutable_r()->clear_values();
  for (double r : {0.5, 0.75, 1.0, 1.25, 1.5}) spec.mutable_r()->add_values(r);
  spec.mutable_rho()->clear_values();
  for (double rho : {0.05, 0.1, 0.2}) spec.mutable_rho()->add_values(rho);
  for (double w0 : {1.0, 2.0, 3.0, 4.0}) spec.mutable_w0()->add_values(w0);
  spec.set_points_per_job(4);
  return spec;
}

// The points' indexes and keys of a sweep, then the points of each of its
// jobs as leased (every job of the store is leased on the way).
std::vector<std::string> PointsAndJobs(Coordinator& coordinator, int64_t sweep_id) {
  std::vector<std::string> rows;
  absl::StatusOr<std::vector<StoredPoint>> points = coordinator.Points(sweep_id, false);
  EXPECT_TRUE(points.ok()) << points.status();
  for (const StoredPoint& p : points.ok() ? *points : std::vector<StoredPoint>{}) {
    rows.push_back(absl::StrCat("point ", p.ref.index, " ", p.ref.key));
  }
  while (true) {
    LeaseRequest request;
    request.worker_id = "w";
    request.engine_version = std::string(engine::EngineVersion());
    request.max_jobs = 64;
    absl::StatusOr<Leases> leases = coordinator.Lease(request);
    EXPECT_TRUE(leases.ok()) << leases.status();
    if (!leases.ok() || leases->jobs.empty()) break;
    for (const LeasedJob& job : leases->jobs) {
      std::string row = absl::StrCat("sweep ", job.sweep_id, " job");
      for (const PointRef& p : job.points) absl::StrAppend(&row, " ", p.index);
      rows.push_back(row);
    }
  }
  return rows;
}

// Rows of PointsAndJobs with the sweep named `from` renamed `to`.
std::vector<std::string> Renamed(std::vector<std::string> rows, int64_t from, int64_t to) {
  for (std::string& row : rows) {
    const std::string prefix = absl::StrCat("sweep ", from, " ");
    if (row.rfind(prefix, 0) == 0) row = absl::StrCat("sweep ", to, " ", row.substr(prefix.size()));
  }
  return rows;
}

CoordinatorOptions InPieces() {
  CoordinatorOptions options;
  options.points_written_at_once = 10;
  options.points_per_write = 7;
  options.max_points_per_write = 11;
  return options;
}

// A sweep larger than points_written_at_once is checked whole and stored
// without its points, which a thread of the coordinator's then writes a
// piece at a time: its status counts them all from the start, and in the
// end it has the points and jobs of the same sweep submitted whole. An
// invalid one is refused with the error of a whole submission, and nothing
// is stored.
TEST(CoordinatorWritingTest, ALargeSweepIsCheckedWholeThenWrittenInPieces) {
  absl::StatusOr<std::unique_ptr<Store>> opened = OpenSqliteStore(":memory:", {});
  ASSERT_TRUE(opened.ok()) << opened.status();
  FakeClock clock;
  std::vector<std::string> whole;
  {
    Coordinator coordinator(opened->get(), &clock, CoordinatorOptions{});
    absl::StatusOr<SweepInfo> info = coordinator.Submit(SixtyPointSpec());
    ASSERT_TRUE(info.ok()) << info.status();
    EXPECT_EQ(info->points_to_write, 0);
    EXPECT_EQ(info->jobs_total, 15);
    whole = PointsAndJobs(coordinator, info->id);
  }
  Coordinator coordinator(opened->get(), &clock, InPieces());
  absl::StatusOr<SweepInfo> info = coordinator.Submit(SixtyPointSpec());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->id, 2);
  EXPECT_EQ(info->points_total, 60);
  EXPECT_EQ(info->points_to_write, 60);
  EXPECT_EQ(info->jobs_total, 0);
  coordinator.AwaitWritten();
  absl::StatusOr<SweepInfo> written = coordinator.Get(2);
  ASSERT_TRUE(written.ok());
  EXPECT_EQ(written->points_total, 60);
  EXPECT_EQ(written->points_to_write, 0);
  EXPECT_EQ(written->jobs_total, 15);
  EXPECT_EQ(PointsAndJobs(coordinator, 2), Renamed(whole, 1, 2));

  v1::SweepSpec bad = SixtyPointSpec();
  bad.mutable_r()->add_values(9.0);  // beyond a 3R arm's reach
  absl::StatusOr<SweepInfo> refused = coordinator.Submit(bad);
  ASSERT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument) << refused.status();
  Coordinator at_once(opened->get(), &clock, CoordinatorOptions{});
  EXPECT_EQ(refused.status(), at_once.Submit(bad).status());
  absl::StatusOr<std::vector<SweepInfo>> listed = coordinator.List(10);
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed->size(), 2u);
}

// A coordinator stopped before it had written a sweep's points leaves
// them to the next one on the file, which writes the rest once told to
// resume (ResumeWriting): the same points and jobs as the sweep submitted
// whole. A cancelled sweep is not written on.
TEST(CoordinatorWritingTest, TheNextCoordinatorWritesWhatAStoppedOneLeft) {
  const std::string path =
      absl::StrCat(::testing::TempDir(), "/clpsweep_resume_", getpid(), ".db");
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
  FakeClock clock;
  std::vector<std::string> whole;
  {
    absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(path, {});
    ASSERT_TRUE(store.ok()) << store.status();
    Coordinator coordinator(store->get(), &clock, CoordinatorOptions{});
    absl::StatusOr<SweepInfo> info = coordinator.Submit(SixtyPointSpec());
    ASSERT_TRUE(info.ok()) << info.status();
    whole = PointsAndJobs(coordinator, info->id);

    // What a stopped coordinator leaves: sweep 2 with its first 12 points
    // written, sweep 3 with none, sweep 4 cancelled.
    absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(SixtyPointSpec());
    ASSERT_TRUE(sweep.ok());
    NewSweep header;
    header.name = "sixty";
    ASSERT_TRUE(SixtyPointSpec().SerializeToString(&header.spec));
    header.points_per_job = 4;
    header.points_to_write = 60;
    for (int i = 0; i < 3; ++i) ASSERT_TRUE((*store)->CreateSweep(header, clock.Now()).ok());
    std::vector<engine::SweepPoint> first;
    ASSERT_TRUE(engine::ExpandSweepRange(*sweep, {}, 0, 12, 100,
                                         [&](std::vector<engine::SweepPoint>& c) {
                                           first = std::move(c);
                                           return absl::OkStatus();
                                         })
                    .ok());
    ASSERT_EQ(*(*store)->AppendPoints(2, first, clock.Now()), 12);
    ASSERT_TRUE((*store)->CancelSweep(4, clock.Now()).ok());
  }
  absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(path, {});
  ASSERT_TRUE(store.ok()) << store.status();
  Coordinator coordinator(store->get(), &clock, InPieces());
  EXPECT_EQ(coordinator.Get(2)->points_to_write, 48);
  ASSERT_TRUE(coordinator.ResumeWriting().ok());
  coordinator.AwaitWritten();
  for (int64_t id : {2, 3}) {
    absl::StatusOr<SweepInfo> info = coordinator.Get(id);
    ASSERT_TRUE(info.ok());
    EXPECT_EQ(info->points_to_write, 0) << "sweep " << id;
    EXPECT_EQ(info->jobs_total, 15) << "sweep " << id;
  }
  // Sweeps 2 and 3's jobs are leased in turn: read apart.
  std::vector<std::string> both = PointsAndJobs(coordinator, 2);
  std::vector<std::string> two, three;
  for (const std::string& row : both) {
    (row.rfind("sweep 3 ", 0) == 0 ? three : two).push_back(row);
  }
  EXPECT_EQ(two, Renamed(whole, 1, 2));
  std::vector<std::string> want_three;
  for (const std::string& row : Renamed(whole, 1, 3)) {
    if (row.rfind("sweep 3 ", 0) == 0) want_three.push_back(row);
  }
  EXPECT_EQ(three, want_three);
  absl::StatusOr<SweepInfo> cancelled = coordinator.Get(4);
  ASSERT_TRUE(cancelled.ok());
  EXPECT_EQ(cancelled->state, SweepState::kCancelled);
  EXPECT_EQ(cancelled->points_to_write, 60);
  EXPECT_EQ(cancelled->jobs_total, 0);
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
}

}  // namespace
}  // namespace clpsweep::server
