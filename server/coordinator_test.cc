// The coordinator's logic over an in-memory store and a fake clock: what it
// accepts from clients and workers, and what it refuses.
#include "server/coordinator.h"

#include <sqlite3.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "engine/point.h"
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
    v1::ExtendSweepRequest request;
    request.set_sweep_id(sweep_id);
    for (double v : r) request.add_r(v);
    return coordinator_->Extend(request, added);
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

// A regime map's points: places along r and rho at once, for one robot;
// a place added again (a resumed map) adds nothing, and a refused request
// stores nothing.
TEST_F(CoordinatorTest, ExtendAtPlacesAddsEachPointOnce) {
  const SweepInfo info = Submit(SmallSpec());
  auto place = [](double r, double rho) {
    v1::GridPlace p;
    p.set_r(r);
    p.set_rho(rho);
    return p;
  };
  v1::ExtendSweepRequest request;
  request.set_sweep_id(info.id);
  request.add_robot_indexes(1);
  *request.add_at() = place(0.75, 0.15);
  *request.add_at() = place(0.5, 0.1);  // the sweep's own point: skipped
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

  v1::ExtendSweepRequest both = request;
  both.add_r(1.5);
  EXPECT_EQ(coordinator_->Extend(both, &added).status().code(),
            absl::StatusCode::kInvalidArgument);
  v1::ExtendSweepRequest twice;
  twice.set_sweep_id(info.id);
  *twice.add_at() = place(0.8, 0.2);
  *twice.add_at() = place(0.8, 0.2);
  absl::StatusOr<SweepInfo> refused = coordinator_->Extend(twice, &added);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("the same place"), absl::string_view::npos)
      << refused.status();
  v1::ExtendSweepRequest unreachable;
  unreachable.set_sweep_id(info.id);
  *unreachable.add_at() = place(0.9, 0.2);
  *unreachable.add_at() = place(2.95, 0.2);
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
  v1::LeaseJobsRequest lease;
  lease.set_worker_id(huge);
  lease.set_engine_version(std::string(engine::EngineVersion()));
  lease.set_max_jobs(1);
  EXPECT_EQ(coordinator_->Lease(lease).status().code(), absl::StatusCode::kInvalidArgument);
  v1::HeartbeatRequest beat;
  beat.set_worker_id(huge);
  EXPECT_EQ(coordinator_->Heartbeat(beat).status().code(), absl::StatusCode::kInvalidArgument);

  lease.set_worker_id("w1");
  absl::StatusOr<v1::LeaseJobsResponse> leased = coordinator_->Lease(lease);
  ASSERT_TRUE(leased.ok()) << leased.status();
  ASSERT_EQ(leased->jobs_size(), 1);
  v1::FailJobRequest fail;
  fail.set_worker_id("w1");
  fail.set_job_id(leased->jobs(0).job_id());
  fail.set_lease_token(leased->jobs(0).lease_token());
  fail.set_error(huge);
  absl::Status failed = coordinator_->Fail(fail);
  EXPECT_EQ(failed.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_LT(failed.message().size(), 200u);
  fail.set_error("out of memory");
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
  v1::LeaseJobsRequest lease;
  lease.set_worker_id("w1");
  lease.set_engine_version(std::string(engine::EngineVersion()));
  lease.set_max_jobs(2);
  absl::StatusOr<v1::LeaseJobsResponse> leased = coordinator_->Lease(lease);
  ASSERT_TRUE(leased.ok()) << leased.status();
  ASSERT_EQ(leased->jobs_size(), 2);
  const v1::Job& job = leased->jobs(0);
  const v1::CompleteJobRequest honest = HonestCompletion(job, "w1");

  v1::CompleteJobRequest bad = honest;
  bad.mutable_results(0)->clear_joints();  // an OK 3R result with 0 joints
  absl::Status s = coordinator_->Complete(bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find("0 joints"), absl::string_view::npos) << s;

  bad = honest;
  bad.mutable_results(1)->mutable_joints(0)->clear_spectrum_ratio();
  bad.mutable_results(1)->mutable_joints(0)->clear_spectrum_magnitude();
  EXPECT_EQ(coordinator_->Complete(bad).code(), absl::StatusCode::kInvalidArgument);

  bad = honest;
  bad.set_worker_id("w2");
  s = coordinator_->Complete(bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;

  bad = honest;
  bad.mutable_results(0)->set_engine_version("engine-0");
  s = coordinator_->Complete(bad);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;
  EXPECT_NE(s.message().find("engine-0"), absl::string_view::npos) << s;

  bad = honest;
  *bad.add_results() = HonestCompletion(leased->jobs(1), "w1").results(0);  // another job's
  EXPECT_EQ(coordinator_->Complete(bad).code(), absl::StatusCode::kInvalidArgument);

  bad = honest;
  bad.mutable_results()->RemoveLast();
  EXPECT_EQ(coordinator_->Complete(bad).code(), absl::StatusCode::kInvalidArgument);

  EXPECT_EQ(coordinator_->Get(info.id)->points_done, 0);
  ASSERT_TRUE(coordinator_->Complete(honest).ok());
  EXPECT_EQ(coordinator_->Get(info.id)->points_done, 2);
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

  v1::LeaseJobsRequest lease;
  lease.set_worker_id("w1");
  lease.set_engine_version(std::string(engine::EngineVersion()));
  lease.set_max_jobs(6);
  int before = store.status_reads();
  absl::StatusOr<v1::LeaseJobsResponse> leased = coordinator.Lease(lease);
  ASSERT_TRUE(leased.ok()) << leased.status();
  EXPECT_EQ(store.status_reads(), before + 2);  // leasing may requeue: both watched sweeps
  // Oldest sweep first, two jobs of two points each.
  ASSERT_EQ(leased->jobs_size(), 6);
  ASSERT_EQ(leased->jobs(2).sweep_id(), twin->id);
  for (auto& s : seen) s.clear();
  other_seen.clear();

  // The twin's first job holds the watched sweep's first two points.
  before = store.status_reads();
  ASSERT_TRUE(coordinator.Complete(HonestCompletion(leased->jobs(2), "w1")).ok());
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
  ASSERT_TRUE(coordinator.Complete(HonestCompletion(leased->jobs(1), "w1")).ok());
  EXPECT_EQ(seen[0].back(), 4);
  EXPECT_EQ(seen[1].size(), 2u);
  coordinator.Unsubscribe(handles[0]);
  coordinator.Unsubscribe(handles[kWatchers]);
  before = store.status_reads();
  ASSERT_TRUE(coordinator.Complete(HonestCompletion(leased->jobs(0), "w1")).ok());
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

  v1::LeaseJobsRequest lease;
  lease.set_worker_id("w1");
  lease.set_engine_version(std::string(engine::EngineVersion()));
  lease.set_max_jobs(2);
  absl::StatusOr<v1::LeaseJobsResponse> leased = coordinator.Lease(lease);
  ASSERT_TRUE(leased.ok() && leased->jobs_size() == 2) << leased.status();
  const std::string broken_key = leased->jobs(0).points(0).key();
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(
                db,
                absl::StrCat("CREATE TRIGGER fault BEFORE INSERT ON result_joints WHEN "
                             "NEW.point_key = '",
                             broken_key, "' BEGIN SELECT RAISE(ABORT, 'injected store fault'); END")
                    .c_str(),
                nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);

  for (int attempt = 1; attempt <= 2; ++attempt) {
    const absl::Status refused = coordinator.Complete(HonestCompletion(leased->jobs(0), "w1"));
    // Not a code a worker retries: the job is no longer its to complete.
    EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition) << refused;
    EXPECT_NE(refused.message().find("injected store fault"), absl::string_view::npos) << refused;
    if (attempt == 1) {
      ASSERT_TRUE(coordinator.Complete(HonestCompletion(leased->jobs(1), "w1")).ok());
      leased = coordinator.Lease(lease);
      ASSERT_TRUE(leased.ok() && leased->jobs_size() == 1) << leased.status();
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
  EXPECT_EQ(leased->jobs_size(), 0);
  store->reset();
  for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path + suffix).c_str());
}

}  // namespace
}  // namespace clpsweep::server
