#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "engine/fingerprint.h"
#include "engine/point.h"
#include "engine/sweep.h"
#include "gtest/gtest.h"
#include "proto/deterministic.h"
#include "server/reads.h"
#include "server/sqlite_schema.h"
#include "server/store.h"
#include "server/surface.h"
#include "server/sweep_recount.h"

namespace clpsweep::server {
namespace {

constexpr double kT0 = 1000.0;  // the fake clock's start, Unix seconds
constexpr double kTtl = 10.0;

std::string Key(int n) { return absl::StrCat("key-", n); }

engine::SweepPoint MakePoint(int64_t index, const std::string& key) {
  engine::SweepPoint p;
  p.index = index;
  p.robot_index = static_cast<int>(index % 2);
  p.resolver = 1;
  p.r = 1.0 + 0.125 * index;
  p.rho = 0.1;
  p.w0 = 3.0;
  p.spec.arm = engine::EqualArm(3);
  p.spec.resolver.kind = engine::ResolverKind::kDls;
  p.key = key;
  return p;
}

NewSweep MakeSweep(const std::string& name, const std::vector<std::string>& keys,
                   int points_per_job) {
  NewSweep sweep;
  sweep.name = name;
  sweep.spec = std::string("spec\0bytes of ", 14) + name;
  for (size_t i = 0; i < keys.size(); ++i) sweep.points.push_back(MakePoint(i, keys[i]));
  sweep.points_per_job = points_per_job;
  return sweep;
}

std::vector<std::string> Keys(int first, int count) {
  std::vector<std::string> keys;
  for (int i = first; i < first + count; ++i) keys.push_back(Key(i));
  return keys;
}

// A small OK result whose numbers depend on `v`.
engine::PointResult SimpleResult(double v) {
  engine::PointResult r;
  r.status = engine::PointStatus::kOk;
  r.q0 = {v, 2 * v, 3 * v};
  r.tracking_error_max = v * 1e-6;
  r.mu_min = v;
  r.mu_mean = 2 * v;
  r.mu_max = 3 * v;
  r.drift_cycles = 499;
  r.lambda1 = 0.5;
  r.lambda2 = 2.0;
  r.dim_l = 2.0;
  for (int j = 0; j < 3; ++j) {
    engine::JointMetrics joint;
    joint.drift = v + j;
    joint.dc = v / (j + 1);
    r.joints.push_back(joint);
  }
  return r;
}

// Doubles with random bit patterns: NaNs with payloads, infinities,
// subnormals and -0.0 included. Only for arrays, which are stored as bytes.
std::vector<double> RandomBits(std::mt19937_64* rng, int n) {
  std::vector<double> out;
  for (int i = 0; i < n; ++i) out.push_back(std::bit_cast<double>((*rng)()));
  out.push_back(-0.0);
  out.push_back(std::numeric_limits<double>::denorm_min());
  out.push_back(-std::numeric_limits<double>::infinity());
  out.push_back(std::bit_cast<double>(uint64_t{0x7ff8000000000123}));  // NaN with a payload
  return out;
}

// A result with every field set: optionals present and absent, empty and
// full arrays, awkward doubles wherever the schema allows them.
engine::PointResult FullResult(uint64_t seed) {
  std::mt19937_64 rng(seed);
  engine::PointResult r;
  r.status = engine::PointStatus::kSingular;
  r.error = std::string("singular at t=1.5 s \xc3\xa9 with a NUL\0 inside", 42);
  r.stop_time = 1.5 + 1e-15 * seed;
  r.q0 = {0.1, -0.0, std::numeric_limits<double>::denorm_min(), 1.0 / 3.0};
  r.tracking_error_max = std::nextafter(1e-9, 1.0);
  r.mu_min = -0.0;
  r.mu_mean = 0.1 + 0.2;
  r.mu_max = std::numeric_limits<double>::infinity();
  r.drift_norm = std::numeric_limits<double>::max();
  r.drift_cycles = 1234567;
  r.lambda1 = std::numeric_limits<double>::min();
  r.lambda2 = 3.0;  // integral: REAL affinity would have stored an integer
  r.dim_l = -1.2345678901234567e-7;
  r.dim_l_reason = "";
  r.dim_l_blocks = engine::BlockSpread{{1.25, -0.0, 0.1 + 0.2}, -0.0, 1.25, 0.6180339887498949};
  r.transient_cycles = 321;
  r.settled = true;
  r.regime = engine::Regime::kPeriodic;
  r.settle_step = std::numeric_limits<double>::denorm_min();
  r.settle_steps = {1e-3, -0.0, 1e-7, std::bit_cast<double>(uint64_t{0x7ff8000000000123})};

  engine::JointMetrics full;
  full.drift = 1e-17;
  full.dc = -0.0;
  engine::BoxDimension dim;
  dim.dim = 1.3862943611198906;
  dim.r2 = 0.99999999999999989;
  dim.stderr_dim = 0.0123;
  for (int j = 2; j <= 10; ++j) {
    dim.counts.push_back({j, std::ldexp(1.0, -j), int64_t{1} << (j + 30)});
  }
  full.dim_c = dim;
  engine::Spectrum spectrum;
  spectrum.ratio = RandomBits(&rng, 50);
  spectrum.magnitude = RandomBits(&rng, 50);
  spectrum.dc = 0.25;
  full.spectrum = spectrum;
  engine::PhasePlane phase;
  phase.q = RandomBits(&rng, 3000);
  phase.qd = RandomBits(&rng, 3000);
  full.phase_plane = phase;
  engine::JointResponse response;
  for (int b = 0; b < 7; ++b) {
    response.bands.push_back({0.01 * (b + 1), {std::bit_cast<double>(rng()), -0.0}, b + 1});
  }
  engine::FractionalFit fit;
  fit.model = {2.5, 0.001, 1e-5, 1.0000000000000002};
  fit.rms_db = 0.125;
  response.fit = fit;
  response.fit_error = "";
  full.response = response;

  engine::JointMetrics partial;  // present but empty, absent fit
  partial.drift = 2.0;
  partial.dc = 3.0;
  engine::BoxDimension no_levels;
  no_levels.dim = 1.0;
  no_levels.r2 = 1.0;
  partial.dim_c = no_levels;
  partial.spectrum = engine::Spectrum{{}, {}, 0.5};
  partial.phase_plane = engine::PhasePlane{};
  engine::JointResponse no_fit;
  no_fit.bands.push_back({1.0, {1.0, 2.0}, 3});
  no_fit.fit_error = "fit did not converge";
  partial.response = no_fit;

  engine::JointMetrics bare;  // every optional absent
  bare.drift = 4.0;
  bare.dc = 5.0;

  r.joints = {full, partial, bare};

  // LYAPUNOV: arrays of any bits (stored as bytes), scalars as REALs.
  engine::LyapunovResult lyapunov;
  lyapunov.spectrum.exponents = {std::bit_cast<double>(rng()), -0.0, -8.25};
  lyapunov.spectrum.block_std = {std::numeric_limits<double>::denorm_min(), 0.1 + 0.2, 0.0};
  lyapunov.spectrum.kaplan_yorke = 1.0 / 3.0;
  lyapunov.spectrum.convergence_steps = {1, int64_t{1} << 40};
  lyapunov.spectrum.convergence = RandomBits(&rng, 2);  // 6 values: 2 rows of 3
  lyapunov.step_seconds = 0.001;
  lyapunov.steps_per_cycle = 2094.3951023931954;
  r.lyapunov = std::move(lyapunov);
  return r;
}

void ExpectSameBits(const engine::PointResult& want, const engine::PointResult& got) {
  EXPECT_EQ(engine::Fingerprint(want), engine::Fingerprint(got));
  // A few fields spelled out, so a failure says where.
  EXPECT_EQ(want.status, got.status);
  EXPECT_EQ(want.error, got.error);
  EXPECT_EQ(std::bit_cast<uint64_t>(want.mu_min), std::bit_cast<uint64_t>(got.mu_min));
  EXPECT_EQ(want.dim_l.has_value(), got.dim_l.has_value());
  ASSERT_EQ(want.joints.size(), got.joints.size());
  for (size_t j = 0; j < want.joints.size(); ++j) {
    const engine::JointMetrics& a = want.joints[j];
    const engine::JointMetrics& b = got.joints[j];
    EXPECT_EQ(std::bit_cast<uint64_t>(a.dc), std::bit_cast<uint64_t>(b.dc)) << "joint " << j;
    EXPECT_EQ(a.dim_c.has_value(), b.dim_c.has_value()) << "joint " << j;
    EXPECT_EQ(a.spectrum.has_value(), b.spectrum.has_value()) << "joint " << j;
    EXPECT_EQ(a.phase_plane.has_value(), b.phase_plane.has_value()) << "joint " << j;
    EXPECT_EQ(a.response.has_value(), b.response.has_value()) << "joint " << j;
    if (a.response && b.response) {
      EXPECT_EQ(a.response->fit.has_value(), b.response->fit.has_value()) << "joint " << j;
      EXPECT_EQ(a.response->bands.size(), b.response->bands.size()) << "joint " << j;
    }
  }
}

std::vector<KeyedResult> ResultsFor(const LeasedJob& job, double v = 1.0) {
  std::vector<KeyedResult> results;
  for (const PointRef& p : job.points) results.push_back({p.key, SimpleResult(v + p.index)});
  return results;
}

std::unique_ptr<Store> OpenOrDie(const std::string& path, StoreOptions options = {}) {
  absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(path, options);
  EXPECT_TRUE(store.ok()) << store.status();
  return store.ok() ? *std::move(store) : nullptr;
}

// A database file under the test's temporary directory, removed (with its
// WAL and shared-memory files) at the end.
class TempDb {
 public:
  explicit TempDb(const std::string& name)
      : path_(absl::StrCat(::testing::TempDir(), "/clpsweep_store_", getpid(), "_", name, ".db")) {
    Remove();
  }
  ~TempDb() { Remove(); }
  const std::string& path() const { return path_; }

 private:
  void Remove() {
    for (const char* suffix : {"", "-wal", "-shm"}) std::remove((path_ + suffix).c_str());
  }
  std::string path_;
};

// Runs SQL on the file through a connection of its own.
void ExecOnFile(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
      << (error ? error : "");
  sqlite3_free(error);
  sqlite3_close(db);
}

// The one integer the query gives on the file (-1 when it gives no row).
int64_t QueryIntOnFile(const std::string& path, const char* sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql, -1, &stmt, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  const int64_t value = sqlite3_step(stmt) == SQLITE_ROW ? sqlite3_column_int64(stmt, 0) : -1;
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return value;
}

constexpr char kSchemaVersion[] = "SELECT value FROM schema_meta WHERE key = 'schema_version'";

class SqliteStoreTest : public ::testing::Test {
 protected:
  void SetUp() override { store_ = OpenOrDie(":memory:"); }

  SweepInfo Create(const NewSweep& sweep, double now = kT0) {
    absl::StatusOr<SweepInfo> info = store_->CreateSweep(sweep, now);
    EXPECT_TRUE(info.ok()) << info.status();
    return info.ok() ? *info : SweepInfo{};
  }
  SweepInfo Get(int64_t id) {
    absl::StatusOr<SweepInfo> info = store_->GetSweep(id);
    EXPECT_TRUE(info.ok()) << info.status();
    return info.ok() ? *info : SweepInfo{};
  }
  std::vector<LeasedJob> Lease(int max_jobs, double now, int max_points = 0) {
    absl::StatusOr<std::vector<LeasedJob>> jobs =
        store_->LeaseJobs("worker-1", max_jobs, max_points, now, kTtl);
    EXPECT_TRUE(jobs.ok()) << jobs.status();
    return jobs.ok() ? *jobs : std::vector<LeasedJob>{};
  }
  StoreStats GetStats() {
    absl::StatusOr<StoreStats> stats = store_->Stats();
    EXPECT_TRUE(stats.ok()) << stats.status();
    return stats.ok() ? *stats : StoreStats{};
  }
  // Completes `job` under its own lease.
  absl::Status Complete(const LeasedJob& job, const std::vector<KeyedResult>& results, double now) {
    return store_->CompleteJob(job.job_id, job.lease_token, job.worker_id, results, now);
  }
  StoredPoint Point(int64_t sweep_id, int64_t index) {
    absl::StatusOr<StoredPoint> point = store_->GetPoint(sweep_id, index);
    EXPECT_TRUE(point.ok()) << point.status();
    return point.ok() ? *point : StoredPoint{};
  }

  std::unique_ptr<Store> store_;
};

TEST(SweepStateNameTest, NamesEveryState) {
  EXPECT_EQ(SweepStateName(SweepState::kPending), "PENDING");
  EXPECT_EQ(SweepStateName(SweepState::kRunning), "RUNNING");
  EXPECT_EQ(SweepStateName(SweepState::kDone), "DONE");
  EXPECT_EQ(SweepStateName(SweepState::kCancelled), "CANCELLED");
  EXPECT_EQ(SweepStateName(SweepState::kFailed), "FAILED");
}

TEST_F(SqliteStoreTest, CreatesGetsAndListsSweeps) {
  const NewSweep first = MakeSweep("first", Keys(0, 5), 2);
  const SweepInfo a = Create(first, kT0);
  EXPECT_EQ(a.name, "first");
  EXPECT_EQ(a.state, SweepState::kPending);
  EXPECT_EQ(a.points_total, 5);
  EXPECT_EQ(a.points_done, 0);
  EXPECT_EQ(a.points_cached, 0);
  EXPECT_EQ(a.jobs_total, 3);
  EXPECT_EQ(a.jobs_done, 0);
  EXPECT_EQ(a.created_at, kT0);
  EXPECT_EQ(a.updated_at, kT0);
  const SweepInfo b = Create(MakeSweep("second", Keys(10, 1), 4), kT0 + 1);
  EXPECT_GT(b.id, a.id);

  const SweepInfo got = Get(a.id);
  EXPECT_EQ(got.name, "first");
  EXPECT_EQ(got.points_total, 5);
  absl::StatusOr<std::string> spec = store_->GetSweepSpec(a.id);
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_EQ(*spec, first.spec);  // bytes, NUL included

  absl::StatusOr<std::vector<SweepInfo>> all = store_->ListSweeps(10);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), 2u);
  EXPECT_EQ((*all)[0].id, b.id);  // newest first
  EXPECT_EQ((*all)[1].id, a.id);
  absl::StatusOr<std::vector<SweepInfo>> one = store_->ListSweeps(1);
  ASSERT_TRUE(one.ok());
  ASSERT_EQ(one->size(), 1u);
  EXPECT_EQ((*one)[0].id, b.id);

  absl::StatusOr<std::vector<StoredPoint>> points = store_->GetSweepPoints(a.id, true);
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 5u);
  const PointRef& ref = (*points)[3].ref;
  EXPECT_EQ(ref.index, 3);
  EXPECT_EQ(ref.robot_index, 1);
  EXPECT_EQ(ref.resolver, 1);
  EXPECT_EQ(ref.joints, 3);
  EXPECT_EQ(ref.resolver_kind, engine::ResolverKind::kDls);
  EXPECT_EQ(ref.r, 1.375);
  EXPECT_EQ(ref.rho, 0.1);
  EXPECT_EQ(ref.w0, 3.0);
  EXPECT_EQ(ref.key, Key(3));
  EXPECT_FALSE((*points)[3].result.has_value());
}

TEST_F(SqliteStoreTest, RefusesMalformedSweeps) {
  NewSweep empty = MakeSweep("empty", {}, 2);
  EXPECT_EQ(store_->CreateSweep(empty, kT0).status().code(), absl::StatusCode::kInvalidArgument);
  NewSweep zero = MakeSweep("zero", Keys(0, 2), 0);
  EXPECT_EQ(store_->CreateSweep(zero, kT0).status().code(), absl::StatusCode::kInvalidArgument);
  NewSweep twice = MakeSweep("twice", Keys(0, 2), 1);
  twice.points[1].index = 0;
  EXPECT_EQ(store_->CreateSweep(twice, kT0).status().code(), absl::StatusCode::kInvalidArgument);
  absl::StatusOr<std::vector<SweepInfo>> all = store_->ListSweeps(10);
  ASSERT_TRUE(all.ok());
  EXPECT_TRUE(all->empty());
}

TEST_F(SqliteStoreTest, SplitsPointsIntoJobsInIndexOrder) {
  NewSweep sweep = MakeSweep("split", Keys(0, 10), 4);
  std::swap(sweep.points[0], sweep.points[9]);  // given out of order
  const SweepInfo info = Create(sweep);
  EXPECT_EQ(info.jobs_total, 3);
  const std::vector<LeasedJob> jobs = Lease(10, kT0);
  ASSERT_EQ(jobs.size(), 3u);
  const std::vector<std::vector<int64_t>> want = {{0, 1, 2, 3}, {4, 5, 6, 7}, {8, 9}};
  for (size_t i = 0; i < jobs.size(); ++i) {
    std::vector<int64_t> got;
    for (const PointRef& p : jobs[i].points) got.push_back(p.index);
    EXPECT_EQ(got, want[i]);
    EXPECT_EQ(jobs[i].sweep_id, info.id);
    EXPECT_EQ(jobs[i].spec, sweep.spec);
    EXPECT_EQ(jobs[i].attempt, 1);
    EXPECT_EQ(jobs[i].points[0].key, Key(static_cast<int>(want[i][0])));
  }
  EXPECT_EQ(Get(info.id).state, SweepState::kRunning);
}

TEST_F(SqliteStoreTest, LeasesOldestSweepFirstWithinMaxPoints) {
  const SweepInfo a = Create(MakeSweep("a", Keys(0, 8), 4));
  const SweepInfo b = Create(MakeSweep("b", Keys(100, 8), 4));
  // A job that would pass max_points is not added...
  std::vector<LeasedJob> jobs = Lease(10, kT0, /*max_points=*/6);
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].sweep_id, a.id);
  // ...one that reaches it is...
  jobs = Lease(10, kT0, /*max_points=*/8);
  ASSERT_EQ(jobs.size(), 2u);
  EXPECT_EQ(jobs[0].sweep_id, a.id);
  EXPECT_EQ(jobs[1].sweep_id, b.id);
  // ...and one job is leased even when it alone passes max_points.
  jobs = Lease(10, kT0, /*max_points=*/2);
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].sweep_id, b.id);
  EXPECT_TRUE(Lease(10, kT0).empty());
}

TEST_F(SqliteStoreTest, FencingTokensAreUniqueAndIncreasing) {
  Create(MakeSweep("tokens", Keys(0, 6), 1));
  int64_t last = 0;
  for (const LeasedJob& job : Lease(3, kT0)) {
    EXPECT_GT(job.lease_token, last);
    last = job.lease_token;
  }
  for (const LeasedJob& job : Lease(3, kT0)) {
    EXPECT_GT(job.lease_token, last);
    last = job.lease_token;
  }
}

TEST_F(SqliteStoreTest, ReusesResultsAcrossSweeps) {
  const SweepInfo first = Create(MakeSweep("first", Keys(0, 4), 2));
  for (const LeasedJob& job : Lease(10, kT0)) {
    ASSERT_TRUE(
        store_->CompleteJob(job.job_id, job.lease_token, job.worker_id, ResultsFor(job), kT0 + 1)
            .ok());
  }
  EXPECT_EQ(Get(first.id).state, SweepState::kDone);

  const SweepInfo second = Create(MakeSweep("second", Keys(0, 4), 2), kT0 + 2);
  EXPECT_EQ(second.jobs_total, 0);
  EXPECT_EQ(second.points_cached, 4);
  EXPECT_EQ(second.points_done, 4);
  EXPECT_EQ(second.state, SweepState::kDone);
  EXPECT_TRUE(Lease(10, kT0 + 2).empty());
  ExpectSameBits(*Point(first.id, 2).result, *Point(second.id, 2).result);

  // A half-cached sweep runs only the new points.
  const SweepInfo third = Create(MakeSweep("third", Keys(2, 4), 2), kT0 + 3);
  EXPECT_EQ(third.points_cached, 2);
  EXPECT_EQ(third.jobs_total, 1);
  EXPECT_EQ(third.state, SweepState::kRunning);
  const std::vector<LeasedJob> jobs = Lease(10, kT0 + 3);
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].points[0].key, Key(4));
  EXPECT_EQ(jobs[0].points[1].key, Key(5));
}

TEST_F(SqliteStoreTest, LeaseHeartbeatAndExpiry) {
  const SweepInfo info = Create(MakeSweep("lease", Keys(0, 2), 2));
  std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  const LeasedJob first = jobs[0];

  // A heartbeat at +5 extends the lease to +15: still leased at +12.
  absl::StatusOr<std::vector<JobLease>> lost =
      store_->Heartbeat("worker-1", {{first.job_id, first.lease_token}}, kT0 + 5, kTtl);
  ASSERT_TRUE(lost.ok()) << lost.status();
  EXPECT_TRUE(lost->empty());
  EXPECT_TRUE(Lease(1, kT0 + 12).empty());
  EXPECT_EQ(GetStats().jobs_leased, 1);

  // At +15 it has expired: requeued and leased again under a new token.
  jobs = Lease(1, kT0 + 15);
  ASSERT_EQ(jobs.size(), 1u);
  const LeasedJob second = jobs[0];
  EXPECT_EQ(second.job_id, first.job_id);
  EXPECT_GT(second.lease_token, first.lease_token);
  EXPECT_EQ(second.attempt, 2);
  EXPECT_EQ(GetStats().leases_expired, 1);

  // The old token is refused everywhere and changes nothing.
  absl::Status late = store_->CompleteJob(first.job_id, first.lease_token, first.worker_id,
                                          ResultsFor(first), kT0 + 16);
  EXPECT_EQ(late.code(), absl::StatusCode::kFailedPrecondition) << late;
  EXPECT_EQ(GetStats().results, 0);
  EXPECT_EQ(Get(info.id).points_done, 0);
  EXPECT_EQ(store_->FailJob(first.job_id, first.lease_token, first.worker_id, "x", false, kT0 + 16)
                .code(),
            absl::StatusCode::kFailedPrecondition);
  lost = store_->Heartbeat("worker-1",
                           {{first.job_id, first.lease_token}, {second.job_id, second.lease_token}},
                           kT0 + 16, kTtl);
  ASSERT_TRUE(lost.ok());
  ASSERT_EQ(lost->size(), 1u);
  EXPECT_EQ((*lost)[0].lease_token, first.lease_token);

  // The current one completes.
  ASSERT_TRUE(store_
                  ->CompleteJob(second.job_id, second.lease_token, second.worker_id,
                                ResultsFor(second), kT0 + 17)
                  .ok());
  EXPECT_EQ(Get(info.id).state, SweepState::kDone);
  EXPECT_EQ(GetStats().results, 2);
}

// A lease is its token and its worker: another worker's completion,
// failure or heartbeat under the same token is refused and changes nothing.
TEST_F(SqliteStoreTest, OnlyTheWorkerHoldingTheLeaseUsesIt) {
  const SweepInfo info = Create(MakeSweep("held", Keys(0, 2), 2));
  const std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  const LeasedJob& job = jobs[0];
  EXPECT_EQ(job.worker_id, "worker-1");
  absl::Status forged =
      store_->CompleteJob(job.job_id, job.lease_token, "worker-2", ResultsFor(job), kT0 + 1);
  EXPECT_EQ(forged.code(), absl::StatusCode::kFailedPrecondition) << forged;
  EXPECT_NE(forged.message().find("worker-1"), absl::string_view::npos) << forged;
  EXPECT_EQ(store_->FailJob(job.job_id, job.lease_token, "worker-2", "x", false, kT0 + 1).code(),
            absl::StatusCode::kFailedPrecondition);
  absl::StatusOr<std::vector<JobLease>> lost =
      store_->Heartbeat("worker-2", {{job.job_id, job.lease_token}}, kT0 + 9, kTtl);
  ASSERT_TRUE(lost.ok()) << lost.status();
  EXPECT_EQ(lost->size(), 1u);
  EXPECT_EQ(GetStats().results, 0);
  EXPECT_EQ(Get(info.id).points_done, 0);
  // Not extended by worker-2's heartbeat: expired at kT0 + kTtl.
  EXPECT_EQ(
      store_->CompleteJob(job.job_id, job.lease_token, "worker-1", ResultsFor(job), kT0 + kTtl + 1)
          .code(),
      absl::StatusCode::kFailedPrecondition);
  const std::vector<LeasedJob> again = Lease(1, kT0 + kTtl + 1);
  ASSERT_EQ(again.size(), 1u);
  ASSERT_TRUE(store_
                  ->CompleteJob(again[0].job_id, again[0].lease_token, "worker-1",
                                ResultsFor(again[0]), kT0 + kTtl + 2)
                  .ok());
  // The holder's retry is acknowledged; another worker's is not.
  EXPECT_TRUE(store_
                  ->CompleteJob(again[0].job_id, again[0].lease_token, "worker-1",
                                ResultsFor(again[0]), kT0 + kTtl + 3)
                  .ok());
  EXPECT_EQ(store_
                ->CompleteJob(again[0].job_id, again[0].lease_token, "worker-2",
                              ResultsFor(again[0]), kT0 + kTtl + 3)
                .code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST_F(SqliteStoreTest, GetJobShowsItsPointsAndLatestLease) {
  const SweepInfo info = Create(MakeSweep("jobs", Keys(0, 3), 2));
  const std::vector<LeasedJob> jobs = Lease(2, kT0);
  ASSERT_EQ(jobs.size(), 2u);
  absl::StatusOr<LeasedJob> job = store_->GetJob(jobs[1].job_id);
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->sweep_id, info.id);
  EXPECT_EQ(job->lease_token, jobs[1].lease_token);
  EXPECT_EQ(job->worker_id, "worker-1");
  EXPECT_EQ(job->spec, jobs[1].spec);
  ASSERT_EQ(job->points.size(), 1u);
  EXPECT_EQ(job->points[0].key, Key(2));
  EXPECT_EQ(job->points[0].joints, 3);
  EXPECT_EQ(job->attempt, 1);
  EXPECT_EQ(store_->GetJob(999).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(SqliteStoreTest, RefusesTwoResultsForOnePoint) {
  Create(MakeSweep("twice", Keys(0, 2), 2));
  const std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  std::vector<KeyedResult> twice = ResultsFor(jobs[0]);
  twice.push_back({twice[0].key, SimpleResult(42)});
  EXPECT_EQ(
      store_->CompleteJob(jobs[0].job_id, jobs[0].lease_token, "worker-1", twice, kT0 + 1).code(),
      absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(GetStats().results, 0);
}

TEST_F(SqliteStoreTest, ExpiredLeaseIsRefusedBeforeItIsRequeued) {
  Create(MakeSweep("late", Keys(0, 1), 1));
  const std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  // Valid on [kT0, kT0 + ttl): refused at the expiry instant itself.
  EXPECT_EQ(store_
                ->CompleteJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id,
                              ResultsFor(jobs[0]), kT0 + kTtl)
                .code(),
            absl::StatusCode::kFailedPrecondition);
  absl::StatusOr<std::vector<JobLease>> lost =
      store_->Heartbeat("worker-1", {{jobs[0].job_id, jobs[0].lease_token}}, kT0 + kTtl + 1, kTtl);
  ASSERT_TRUE(lost.ok());
  EXPECT_EQ(lost->size(), 1u);
  EXPECT_EQ(GetStats().results, 0);
}

TEST_F(SqliteStoreTest, RetryLimitStoresFailedPoints) {
  const SweepInfo info = Create(MakeSweep("doomed", Keys(0, 3), 3));
  double now = kT0;
  for (int attempt = 1; attempt <= 3; ++attempt) {
    const std::vector<LeasedJob> jobs = Lease(1, now);
    ASSERT_EQ(jobs.size(), 1u) << "attempt " << attempt;
    EXPECT_EQ(jobs[0].attempt, attempt);
    now += kTtl;  // and the worker is never heard from again
  }
  EXPECT_TRUE(Lease(1, now).empty());  // the third expiry fails the job
  const SweepInfo failed = Get(info.id);
  EXPECT_EQ(failed.state, SweepState::kFailed);
  EXPECT_EQ(failed.points_done, 3);
  EXPECT_EQ(failed.points_failed, 3);
  EXPECT_EQ(failed.jobs_done, 1);
  const StoredPoint point = Point(info.id, 1);
  ASSERT_TRUE(point.result.has_value());
  EXPECT_EQ(point.result->status, engine::PointStatus::kFailed);
  EXPECT_EQ(point.result->error, "lease expired 3 times (worker lost?)");
  const StoreStats stats = GetStats();
  EXPECT_EQ(stats.jobs_failed, 1);
  EXPECT_EQ(stats.leases_expired, 3);
  EXPECT_EQ(stats.results, 3);
}

TEST_F(SqliteStoreTest, FailJobUsesAnAttemptAndStoresTheWorkersError) {
  StoreOptions options;
  options.max_attempts = 2;
  store_ = OpenOrDie(":memory:", options);
  const SweepInfo info = Create(MakeSweep("bad", Keys(0, 2), 2));
  std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  ASSERT_TRUE(
      store_->FailJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id, "oom", false, kT0 + 1)
          .ok());
  EXPECT_EQ(GetStats().jobs_queued, 1);
  EXPECT_EQ(Get(info.id).points_done, 0);
  jobs = Lease(1, kT0 + 2);
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].attempt, 2);
  ASSERT_TRUE(store_
                  ->FailJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id, "oom again",
                            false, kT0 + 3)
                  .ok());
  EXPECT_EQ(Get(info.id).state, SweepState::kFailed);
  EXPECT_EQ(Point(info.id, 0).result->error, "oom again");
  EXPECT_EQ(GetStats().jobs_failed, 1);
  EXPECT_TRUE(Lease(1, kT0 + 4).empty());
}

TEST_F(SqliteStoreTest, FailJobWithReleaseUsesNoAttempt) {
  const SweepInfo info = Create(MakeSweep("released", Keys(0, 2), 2));
  for (int i = 0; i < 5; ++i) {
    const std::vector<LeasedJob> jobs = Lease(1, kT0 + i);
    ASSERT_EQ(jobs.size(), 1u);
    EXPECT_EQ(jobs[0].attempt, 1);
    ASSERT_TRUE(store_
                    ->FailJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id,
                              "shutting down", true, kT0 + i)
                    .ok());
  }
  EXPECT_EQ(Get(info.id).state, SweepState::kPending);
  EXPECT_EQ(GetStats().jobs_queued, 1);
  EXPECT_EQ(GetStats().results, 0);
}

TEST_F(SqliteStoreTest, CompleteJobStoresExactlyOnce) {
  // Two sweeps holding the same keys, both created before any result.
  const SweepInfo a = Create(MakeSweep("a", Keys(0, 2), 2));
  const SweepInfo b = Create(MakeSweep("b", Keys(0, 2), 2));
  const std::vector<LeasedJob> jobs = Lease(2, kT0);
  ASSERT_EQ(jobs.size(), 2u);
  ASSERT_TRUE(store_
                  ->CompleteJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id,
                                ResultsFor(jobs[0], 1.0), kT0 + 1)
                  .ok());
  // The same completion again (a retried upload) is acknowledged and
  // changes nothing, even with other numbers in it.
  EXPECT_TRUE(store_
                  ->CompleteJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id,
                                ResultsFor(jobs[0], 9.0), kT0 + 2)
                  .ok());
  EXPECT_EQ(GetStats().results, 2);
  ExpectSameBits(SimpleResult(1.0), *Point(a.id, 0).result);
  // An older lease of a done job is still refused.
  EXPECT_EQ(store_
                ->CompleteJob(jobs[0].job_id, jobs[0].lease_token - 1, jobs[0].worker_id,
                              ResultsFor(jobs[0]), kT0 + 2)
                .code(),
            absl::StatusCode::kFailedPrecondition);
  // The other sweep's job lands other numbers for the same keys: ignored.
  ASSERT_TRUE(store_
                  ->CompleteJob(jobs[1].job_id, jobs[1].lease_token, jobs[1].worker_id,
                                ResultsFor(jobs[1], 50.0), kT0 + 3)
                  .ok());
  EXPECT_EQ(GetStats().results, 2);
  ExpectSameBits(SimpleResult(1.0), *Point(b.id, 0).result);
  ExpectSameBits(SimpleResult(2.0), *Point(a.id, 1).result);
  EXPECT_EQ(Get(a.id).state, SweepState::kDone);
  EXPECT_EQ(Get(b.id).state, SweepState::kDone);
}

// A completion touches every sweep holding a point it wrote, and its job's
// own sweep, whatever it wrote; a sweep holding only points it did not
// write (they had their results) keeps its time.
TEST_F(SqliteStoreTest, CompletionTouchesTheSweepsOfWhatItWrote) {
  const SweepInfo a = Create(MakeSweep("a", Keys(0, 2), 2));
  const SweepInfo b = Create(MakeSweep("b", Keys(0, 2), 2));
  const SweepInfo c = Create(MakeSweep("c", Keys(1, 1), 1));
  const std::vector<LeasedJob> jobs = Lease(3, kT0);
  ASSERT_EQ(jobs.size(), 3u);
  ASSERT_TRUE(Complete(jobs[0], ResultsFor(jobs[0]), kT0 + 1).ok());
  EXPECT_EQ(Get(a.id).updated_at, kT0 + 1);
  EXPECT_EQ(Get(b.id).updated_at, kT0 + 1);
  EXPECT_EQ(Get(c.id).updated_at, kT0 + 1);  // holds key 1, written
  // b's job writes nothing (its points have results): b alone is touched.
  ASSERT_EQ(jobs[1].sweep_id, b.id);
  ASSERT_TRUE(Complete(jobs[1], ResultsFor(jobs[1], 5.0), kT0 + 2).ok());
  EXPECT_EQ(Get(a.id).updated_at, kT0 + 1);
  EXPECT_EQ(Get(b.id).updated_at, kT0 + 2);
  EXPECT_EQ(Get(c.id).updated_at, kT0 + 1);
  ExpectSameBits(SimpleResult(1.0 + 1), *Point(c.id, 0).result);
  EXPECT_EQ(GetStats().results, 2);
}

// A sweep may hold one point twice (the same inputs at two grid places):
// its job takes one result for the key, stored once.
// CompleteJobs: each job stored or refused as its CompleteJob alone would
// be, its status in its place: a stale lease and a malformed result refuse
// their jobs only, and a job given twice lands once (the second is a retry).
TEST_F(SqliteStoreTest, CompleteJobsAnswersEachJobAsAlone) {
  const SweepInfo a = Create(MakeSweep("a", Keys(0, 8), 2));
  const std::vector<LeasedJob> jobs = Lease(4, kT0);
  ASSERT_EQ(jobs.size(), 4u);
  const auto given = [](const LeasedJob& job, double v) {
    return JobResults{job.job_id, job.lease_token, job.worker_id, ResultsFor(job, v)};
  };
  std::vector<JobResults> batch = {given(jobs[0], 1.0), given(jobs[1], 2.0), given(jobs[2], 3.0),
                                   given(jobs[3], 4.0), given(jobs[0], 9.0)};
  batch[1].lease_token += 1;  // not its lease
  batch[2].results[1].result.mu_min = std::nan("");
  const std::vector<absl::Status> statuses = store_->CompleteJobs(batch, kT0 + 1);
  ASSERT_EQ(statuses.size(), 5u);
  EXPECT_TRUE(statuses[0].ok()) << statuses[0];
  EXPECT_EQ(statuses[1].code(), absl::StatusCode::kFailedPrecondition) << statuses[1];
  EXPECT_EQ(statuses[2].code(), absl::StatusCode::kInvalidArgument) << statuses[2];
  EXPECT_NE(statuses[2].message().find("mu_min is NaN"), std::string::npos) << statuses[2];
  EXPECT_TRUE(statuses[3].ok()) << statuses[3];
  EXPECT_TRUE(statuses[4].ok()) << statuses[4];  // job 0 again: acknowledged
  EXPECT_EQ(GetStats().results, 4);
  ExpectSameBits(SimpleResult(1.0 + 0), *Point(a.id, 0).result);  // the first, not the retry's
  ExpectSameBits(SimpleResult(4.0 + 7), *Point(a.id, 7).result);
  for (int64_t idx : {2, 3, 4, 5}) EXPECT_FALSE(Point(a.id, idx).result) << idx;
  EXPECT_EQ(Get(a.id).points_done, 4);
  // The refused jobs are still leased, and land when given right.
  EXPECT_TRUE(store_->CompleteJobs({given(jobs[1], 2.0), given(jobs[2], 3.0)}, kT0 + 2)[1].ok());
  EXPECT_EQ(Get(a.id).points_done, 8);
  EXPECT_EQ(Get(a.id).state, SweepState::kDone);
}

TEST_F(SqliteStoreTest, AJobHoldingAKeyTwiceStoresItOnce) {
  const SweepInfo a = Create(MakeSweep("a", {Key(0), Key(1), Key(0)}, 3));
  const std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  ASSERT_EQ(jobs[0].points.size(), 3u);
  const std::vector<KeyedResult> results = {{Key(0), SimpleResult(3.0)},
                                            {Key(1), SimpleResult(4.0)}};
  ASSERT_TRUE(Complete(jobs[0], results, kT0 + 1).ok());
  EXPECT_EQ(GetStats().results, 2);
  EXPECT_EQ(Get(a.id).points_done, 3);
  EXPECT_EQ(Get(a.id).updated_at, kT0 + 1);
  ExpectSameBits(SimpleResult(3.0), *Point(a.id, 2).result);
}

TEST_F(SqliteStoreTest, SkipsQueuedJobsWhosePointsAnotherSweepStored) {
  const SweepInfo a = Create(MakeSweep("a", Keys(0, 2), 2));
  const SweepInfo b = Create(MakeSweep("b", Keys(0, 2), 2));
  std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].sweep_id, a.id);
  ASSERT_TRUE(store_
                  ->CompleteJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id,
                                ResultsFor(jobs[0]), kT0 + 1)
                  .ok());
  EXPECT_EQ(Get(b.id).state, SweepState::kDone);  // every point has its result
  EXPECT_TRUE(Lease(1, kT0 + 2).empty());         // so b's job has nothing to run
  EXPECT_EQ(Get(b.id).jobs_done, 1);
  EXPECT_EQ(GetStats().jobs_done, 2);
}

TEST_F(SqliteStoreTest, FailedResultsAreRetriedByALaterSweep) {
  StoreOptions options;
  options.max_attempts = 1;
  store_ = OpenOrDie(":memory:", options);
  const SweepInfo a = Create(MakeSweep("a", Keys(0, 2), 2));
  std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  ASSERT_TRUE(
      store_->FailJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id, "boom", false, kT0)
          .ok());
  EXPECT_EQ(Get(a.id).state, SweepState::kFailed);

  // FAILED is not cached: the new sweep runs both points again, and they are
  // not done for it until its own job ends.
  const SweepInfo b = Create(MakeSweep("b", Keys(0, 2), 2), kT0 + 1);
  EXPECT_EQ(b.points_cached, 0);
  EXPECT_EQ(b.jobs_total, 1);
  EXPECT_EQ(b.points_done, 0);
  EXPECT_EQ(b.state, SweepState::kPending);
  jobs = Lease(1, kT0 + 1);
  ASSERT_EQ(jobs.size(), 1u);
  ASSERT_TRUE(store_
                  ->CompleteJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id,
                                ResultsFor(jobs[0], 7.0), kT0 + 2)
                  .ok());
  EXPECT_EQ(Get(b.id).state, SweepState::kDone);
  EXPECT_EQ(Get(b.id).points_failed, 0);
  // The OK result replaced the FAILED one for every sweep holding the key.
  EXPECT_EQ(Point(a.id, 0).result->status, engine::PointStatus::kOk);
  EXPECT_EQ(Get(a.id).state, SweepState::kDone);
  EXPECT_EQ(GetStats().results, 2);
}

// FAILED, SINGULAR and DIVERGED points are done, and each is counted apart.
TEST_F(SqliteStoreTest, WorkerFailedPointsAreData) {
  const SweepInfo info = Create(MakeSweep("mixed", Keys(0, 4), 4));
  const std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  std::vector<KeyedResult> results = ResultsFor(jobs[0]);
  ASSERT_EQ(results.size(), 4u);
  results[1].result.status = engine::PointStatus::kFailed;
  results[1].result.error = "invalid spec";
  results[2].result.status = engine::PointStatus::kSingular;
  results[3].result.status = engine::PointStatus::kDiverged;
  ASSERT_TRUE(
      store_->CompleteJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id, results, kT0 + 1)
          .ok());
  const SweepInfo done = Get(info.id);
  EXPECT_EQ(done.state, SweepState::kDone);
  EXPECT_EQ(done.points_done, 4);
  EXPECT_EQ(done.points_failed, 1);
  EXPECT_EQ(done.points_singular, 1);
  EXPECT_EQ(done.points_diverged, 1);
}

// Unreachable points (a sweep that skips them) are stored at creation as
// terminal rows: in no job, so never leased, counted done and UNREACHABLE,
// read back with their reason; the sweep ends when the others do.
TEST_F(SqliteStoreTest, UnreachablePointsAreStoredDoneAndNeverLeased) {
  NewSweep sweep = MakeSweep("holes", Keys(0, 5), 2);
  sweep.points[1].unreachable = "unreachable: r + rho = 3.2 m exceeds the workspace radius 3 m";
  sweep.points[3].unreachable = "unreachable: r + rho = 3.4 m exceeds the workspace radius 3 m";
  const SweepInfo info = Create(sweep);
  EXPECT_EQ(info.points_total, 5);
  EXPECT_EQ(info.points_done, 2);
  EXPECT_EQ(info.points_unreachable, 2);
  EXPECT_EQ(info.points_failed, 0);
  EXPECT_EQ(info.jobs_total, 2);  // the 3 others in jobs of 2
  EXPECT_EQ(info.state, SweepState::kRunning);

  const std::vector<LeasedJob> jobs = Lease(10, kT0);
  ASSERT_EQ(jobs.size(), 2u);
  std::set<std::string> leased;
  for (const LeasedJob& job : jobs) {
    for (const PointRef& p : job.points) leased.insert(p.key);
  }
  EXPECT_EQ(leased, (std::set<std::string>{Key(0), Key(2), Key(4)}));

  absl::StatusOr<std::vector<StoredPoint>> points = store_->GetSweepPoints(info.id, true);
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 5u);
  for (int i : {1, 3}) {
    const StoredPoint& p = (*points)[i];
    ASSERT_TRUE(p.result) << i;
    EXPECT_EQ(p.result->status, engine::PointStatus::kUnreachable);
    EXPECT_EQ(p.result->error, sweep.points[i].unreachable);
    EXPECT_EQ(p.ref.key, Key(i));
    EXPECT_EQ(p.ref.r, sweep.points[i].r);
  }
  EXPECT_FALSE((*points)[0].result);
  absl::StatusOr<StoredPoint> one = store_->GetPoint(info.id, 3);
  ASSERT_TRUE(one.ok() && one->result);
  EXPECT_EQ(one->result->status, engine::PointStatus::kUnreachable);
  absl::StatusOr<std::vector<StoredPoint>> page = store_->GetSweepPointsPage(info.id, 0, 10, 1 << 20);
  ASSERT_TRUE(page.ok() && page->size() == 4u);
  EXPECT_EQ((*page)[0].result->status, engine::PointStatus::kUnreachable);

  for (const LeasedJob& job : jobs) {
    ASSERT_TRUE(store_->CompleteJob(job.job_id, job.lease_token, job.worker_id, ResultsFor(job),
                                    kT0 + 1)
                    .ok());
  }
  const SweepInfo done = Get(info.id);
  EXPECT_EQ(done.state, SweepState::kDone);
  EXPECT_EQ(done.points_done, 5);
  EXPECT_EQ(done.points_unreachable, 2);
  EXPECT_EQ(store_->Stats()->results, 3);  // no results row for a hole

  // Points added later follow the same rule.
  std::vector<engine::SweepPoint> more = {MakePoint(5, Key(5)), MakePoint(6, Key(6))};
  more[0].unreachable = "unreachable: |r - rho| = 0.2 m is inside the inner radius 0.5 m";
  absl::StatusOr<SweepInfo> grown = store_->AddPoints(info.id, more, kT0 + 2);
  ASSERT_TRUE(grown.ok()) << grown.status();
  EXPECT_EQ(grown->points_total, 7);
  EXPECT_EQ(grown->points_unreachable, 3);
  const std::vector<LeasedJob> again = Lease(10, kT0 + 2);
  ASSERT_EQ(again.size(), 1u);
  ASSERT_EQ(again[0].points.size(), 1u);
  EXPECT_EQ(again[0].points[0].key, Key(6));

  // A sweep of holes only is done at once, and not FAILED.
  NewSweep all = MakeSweep("all holes", Keys(10, 2), 2);
  for (engine::SweepPoint& p : all.points) p.unreachable = "unreachable: far";
  const SweepInfo empty = Create(all);
  EXPECT_EQ(empty.state, SweepState::kDone);
  EXPECT_EQ(empty.jobs_total, 0);
  EXPECT_EQ(empty.points_done, 2);
}

TEST_F(SqliteStoreTest, ResultsRoundTripBitForBit) {
  const SweepInfo info = Create(MakeSweep("exact", Keys(0, 3), 3));
  const std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  engine::PointResult undefined_dim_l = FullResult(2);
  undefined_dim_l.status = engine::PointStatus::kOk;
  undefined_dim_l.error.clear();
  undefined_dim_l.dim_l.reset();
  undefined_dim_l.dim_l_reason = "lambda2 == 1";
  const std::vector<KeyedResult> results = {
      {Key(0), FullResult(1)}, {Key(1), undefined_dim_l}, {Key(2), engine::PointResult{}}};
  ASSERT_TRUE(
      store_->CompleteJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id, results, kT0 + 1)
          .ok());

  for (int i = 0; i < 3; ++i) {
    const StoredPoint point = Point(info.id, i);
    ASSERT_TRUE(point.result.has_value()) << i;
    ExpectSameBits(results[i].result, *point.result);
  }
  EXPECT_TRUE(std::signbit(Point(info.id, 0).result->mu_min));
  EXPECT_FALSE(Point(info.id, 1).result->dim_l.has_value());
  absl::StatusOr<std::vector<StoredPoint>> points = store_->GetSweepPoints(info.id, true);
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 3u);
  for (int i = 0; i < 3; ++i) ExpectSameBits(results[i].result, *(*points)[i].result);
}

TEST_F(SqliteStoreTest, WithoutArraysKeepsScalarsAndLeavesArraysOut) {
  const SweepInfo info = Create(MakeSweep("cheap", Keys(0, 1), 1));
  const std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  const engine::PointResult full = FullResult(3);
  ASSERT_TRUE(store_
                  ->CompleteJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id,
                                {{Key(0), full}}, kT0 + 1)
                  .ok());
  absl::StatusOr<std::vector<StoredPoint>> points = store_->GetSweepPoints(info.id, false);
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 1u);
  const engine::PointResult& cheap = *(*points)[0].result;
  EXPECT_EQ(cheap.mu_mean, full.mu_mean);
  ASSERT_EQ(cheap.joints.size(), 3u);
  const engine::JointMetrics& j = cheap.joints[0];
  ASSERT_TRUE(j.dim_c.has_value());  // small: kept
  EXPECT_EQ(j.dim_c->counts.size(), 9u);
  ASSERT_TRUE(j.spectrum.has_value());
  EXPECT_TRUE(j.spectrum->ratio.empty());
  EXPECT_TRUE(j.spectrum->magnitude.empty());
  EXPECT_EQ(j.spectrum->dc, 0.25);
  ASSERT_TRUE(j.phase_plane.has_value());
  EXPECT_TRUE(j.phase_plane->q.empty());
  ASSERT_TRUE(j.response.has_value());
  EXPECT_TRUE(j.response->bands.empty());
  ASSERT_TRUE(j.response->fit.has_value());
  EXPECT_EQ(j.response->fit->model.alpha, full.joints[0].response->fit->model.alpha);
  EXPECT_EQ(cheap.joints[1].response->fit_error, "fit did not converge");
  EXPECT_FALSE(cheap.joints[2].spectrum.has_value());
  // LYAPUNOV's exponents are kept (surfaces read them), its curve left out.
  ASSERT_TRUE(cheap.lyapunov.has_value());
  EXPECT_EQ(std::bit_cast<uint64_t>(cheap.lyapunov->spectrum.exponents[0]),
            std::bit_cast<uint64_t>(full.lyapunov->spectrum.exponents[0]));
  EXPECT_EQ(cheap.lyapunov->spectrum.kaplan_yorke, full.lyapunov->spectrum.kaplan_yorke);
  EXPECT_TRUE(cheap.lyapunov->spectrum.convergence.empty());
  EXPECT_TRUE(cheap.lyapunov->spectrum.convergence_steps.empty());
}

TEST_F(SqliteStoreTest, RefusesResultsOutsideTheJobOrMissingOnes) {
  const SweepInfo info = Create(MakeSweep("strict", Keys(0, 4), 2));
  const std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  const LeasedJob& job = jobs[0];
  // One good result, then one for a key of another job: nothing lands.
  std::vector<KeyedResult> outside = ResultsFor(job);
  outside.push_back({Key(3), SimpleResult(9)});
  EXPECT_EQ(
      store_->CompleteJob(job.job_id, job.lease_token, job.worker_id, outside, kT0 + 1).code(),
      absl::StatusCode::kInvalidArgument);
  std::vector<KeyedResult> missing = ResultsFor(job);
  missing.pop_back();
  EXPECT_EQ(
      store_->CompleteJob(job.job_id, job.lease_token, job.worker_id, missing, kT0 + 1).code(),
      absl::StatusCode::kInvalidArgument);
  std::vector<KeyedResult> nan = ResultsFor(job);
  nan[1].result.mu_max = std::nan("");
  EXPECT_EQ(store_->CompleteJob(job.job_id, job.lease_token, job.worker_id, nan, kT0 + 1).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(GetStats().results, 0);
  EXPECT_EQ(Get(info.id).points_done, 0);
  EXPECT_EQ(GetStats().jobs_leased, 1);
  // The lease is untouched: the right results still complete it.
  EXPECT_TRUE(
      store_->CompleteJob(job.job_id, job.lease_token, job.worker_id, ResultsFor(job), kT0 + 1)
          .ok());
  EXPECT_EQ(GetStats().results, 2);
}

TEST_F(SqliteStoreTest, PagesOfASweepCoverItOnceInOrder) {
  const SweepInfo info = Create(MakeSweep("pages", Keys(0, 5), 5));
  const std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  ASSERT_TRUE(store_
                  ->CompleteJob(jobs[0].job_id, jobs[0].lease_token, "worker-1",
                                ResultsFor(jobs[0]), kT0 + 1)
                  .ok());
  std::vector<int64_t> seen;
  int64_t after = -1;
  int pages = 0;
  while (true) {
    absl::StatusOr<std::vector<StoredPoint>> page =
        store_->GetSweepPointsPage(info.id, after, 2, int64_t{1} << 30);
    ASSERT_TRUE(page.ok()) << page.status();
    if (page->empty()) break;
    EXPECT_LE(page->size(), 2u);
    ++pages;
    for (const StoredPoint& p : *page) {
      EXPECT_TRUE(p.result.has_value());
      seen.push_back(p.ref.index);
    }
    after = page->back().ref.index;
  }
  EXPECT_EQ(seen, (std::vector<int64_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(pages, 3);
  // A byte budget smaller than one point still gives one point a page.
  absl::StatusOr<std::vector<StoredPoint>> one = store_->GetSweepPointsPage(info.id, -1, 5, 1);
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->size(), 1u);
  EXPECT_EQ(store_->GetSweepPointsPage(999, -1, 5, 1).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(SqliteStoreTest, CancelSweep) {
  const SweepInfo info = Create(MakeSweep("cancel", Keys(0, 6), 2));
  const std::vector<LeasedJob> jobs = Lease(1, kT0);
  ASSERT_EQ(jobs.size(), 1u);
  absl::StatusOr<SweepInfo> cancelled = store_->CancelSweep(info.id, kT0 + 1);
  ASSERT_TRUE(cancelled.ok()) << cancelled.status();
  EXPECT_EQ(cancelled->state, SweepState::kCancelled);
  // Cancelled jobs are counted as such, not as done.
  EXPECT_EQ(cancelled->jobs_done, 0);
  EXPECT_EQ(cancelled->jobs_cancelled, 3);
  EXPECT_EQ(cancelled->jobs_total, 3);
  EXPECT_EQ(cancelled->updated_at, kT0 + 1);
  // The leased job's results are refused, and nothing is left to lease.
  EXPECT_EQ(store_
                ->CompleteJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id,
                              ResultsFor(jobs[0]), kT0 + 2)
                .code(),
            absl::StatusCode::kFailedPrecondition);
  absl::StatusOr<std::vector<JobLease>> lost =
      store_->Heartbeat("worker-1", {{jobs[0].job_id, jobs[0].lease_token}}, kT0 + 2, kTtl);
  ASSERT_TRUE(lost.ok());
  EXPECT_EQ(lost->size(), 1u);
  EXPECT_TRUE(Lease(10, kT0 + 2).empty());
  EXPECT_EQ(GetStats().results, 0);
  EXPECT_EQ(Get(info.id).state, SweepState::kCancelled);

  // Cancelling a finished sweep changes nothing.
  const SweepInfo done = Create(MakeSweep("done", Keys(10, 1), 1), kT0 + 3);
  const std::vector<LeasedJob> more = Lease(1, kT0 + 3);
  ASSERT_EQ(more.size(), 1u);
  ASSERT_TRUE(store_
                  ->CompleteJob(more[0].job_id, more[0].lease_token, more[0].worker_id,
                                ResultsFor(more[0]), kT0 + 4)
                  .ok());
  cancelled = store_->CancelSweep(done.id, kT0 + 5);
  ASSERT_TRUE(cancelled.ok());
  EXPECT_EQ(cancelled->state, SweepState::kDone);
  EXPECT_EQ(cancelled->updated_at, kT0 + 4);
}

TEST_F(SqliteStoreTest, StatsCounts) {
  Create(MakeSweep("stats", Keys(0, 8), 2));  // 4 jobs
  std::vector<LeasedJob> jobs = Lease(3, kT0);
  ASSERT_EQ(jobs.size(), 3u);
  ASSERT_TRUE(store_
                  ->CompleteJob(jobs[0].job_id, jobs[0].lease_token, jobs[0].worker_id,
                                ResultsFor(jobs[0]), kT0)
                  .ok());
  StoreStats stats = GetStats();
  EXPECT_EQ(stats.jobs_queued, 1);
  EXPECT_EQ(stats.jobs_leased, 2);
  EXPECT_EQ(stats.jobs_done, 1);
  EXPECT_EQ(stats.jobs_failed, 0);
  EXPECT_EQ(stats.leases_expired, 0);
  EXPECT_EQ(stats.results, 2);
  Lease(0, kT0 + kTtl);  // only expires the two leases
  stats = GetStats();
  EXPECT_EQ(stats.jobs_queued, 3);
  EXPECT_EQ(stats.jobs_leased, 0);
  EXPECT_EQ(stats.leases_expired, 2);
}

TEST_F(SqliteStoreTest, NotFound) {
  EXPECT_EQ(store_->GetSweep(42).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->GetSweepSpec(42).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->CancelSweep(42, kT0).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->GetSweepPoints(42, true).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->GetPoint(42, 0).status().code(), absl::StatusCode::kNotFound);
  const SweepInfo info = Create(MakeSweep("nf", Keys(0, 2), 2));
  EXPECT_EQ(store_->GetPoint(info.id, 2).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->CompleteJob(42, 1, "w", {}, kT0).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store_->FailJob(42, 1, "w", "x", false, kT0).code(), absl::StatusCode::kNotFound);
  absl::StatusOr<std::vector<JobLease>> lost = store_->Heartbeat("w", {{42, 1}}, kT0, kTtl);
  ASSERT_TRUE(lost.ok());
  EXPECT_EQ(lost->size(), 1u);  // an unknown job's lease is not current
}

TEST_F(SqliteStoreTest, SerialisesCallsFromManyThreads) {
  const SweepInfo info = Create(MakeSweep("threads", Keys(0, 40), 1));
  std::vector<std::thread> workers;
  for (int w = 0; w < 4; ++w) {
    workers.emplace_back([&, w] {
      const std::string id = absl::StrCat("worker-", w);
      while (true) {
        absl::StatusOr<std::vector<LeasedJob>> jobs = store_->LeaseJobs(id, 1, 0, kT0, kTtl);
        if (!jobs.ok() || jobs->empty()) return;
        for (const LeasedJob& job : *jobs) {
          EXPECT_TRUE(
              store_->CompleteJob(job.job_id, job.lease_token, job.worker_id, ResultsFor(job), kT0)
                  .ok());
        }
      }
    });
  }
  for (std::thread& t : workers) t.join();
  EXPECT_EQ(Get(info.id).state, SweepState::kDone);
  EXPECT_EQ(GetStats().results, 40);
}

TEST(SqliteStoreFileTest, PersistsAcrossReopen) {
  TempDb db("persist");
  int64_t sweep_id = 0, last_token = 0;
  const engine::PointResult full = FullResult(4);
  {
    std::unique_ptr<Store> store = OpenOrDie(db.path());
    ASSERT_NE(store, nullptr);
    absl::StatusOr<SweepInfo> info = store->CreateSweep(MakeSweep("kept", Keys(0, 4), 2), kT0);
    ASSERT_TRUE(info.ok()) << info.status();
    sweep_id = info->id;
    absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 2, 0, kT0, kTtl);
    ASSERT_TRUE(jobs.ok());
    ASSERT_EQ(jobs->size(), 2u);
    const LeasedJob& job = (*jobs)[0];
    ASSERT_TRUE(store
                    ->CompleteJob(job.job_id, job.lease_token, job.worker_id,
                                  {{Key(0), full}, {Key(1), SimpleResult(1)}}, kT0 + 1)
                    .ok());
    last_token = (*jobs)[1].lease_token;
  }
  std::unique_ptr<Store> store = OpenOrDie(db.path());
  ASSERT_NE(store, nullptr);
  absl::StatusOr<SweepInfo> info = store->GetSweep(sweep_id);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->name, "kept");
  EXPECT_EQ(info->points_done, 2);
  EXPECT_EQ(info->jobs_done, 1);
  EXPECT_EQ(info->state, SweepState::kRunning);  // the second job is still leased
  absl::StatusOr<StoredPoint> point = store->GetPoint(sweep_id, 0);
  ASSERT_TRUE(point.ok()) << point.status();
  ASSERT_TRUE(point->result.has_value());
  ExpectSameBits(full, *point->result);
  absl::StatusOr<StoreStats> stats = store->Stats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->results, 2);
  EXPECT_EQ(stats->jobs_leased, 1);
  // The lease outlived the restart; once it expires the job is leased again
  // under a token larger than any before.
  absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 2, 0, kT0 + kTtl, kTtl);
  ASSERT_TRUE(jobs.ok());
  ASSERT_EQ(jobs->size(), 1u);
  EXPECT_GT((*jobs)[0].lease_token, last_token);
  EXPECT_EQ((*jobs)[0].attempt, 2);
}

// With the store open and writing, the WAL is copied into the file and
// starts over, so it stays near checkpoint_pages whatever is written; with
// a threshold never reached, the same writes leave it growing.
TEST(SqliteStoreFileTest, CheckpointsKeepTheWalNearItsThreshold) {
  // The largest size the WAL reaches over 75 completions of 8 results, each
  // its own commit; the results stored, counted after the store is closed.
  auto wal_high_water = [](const std::string& name, int checkpoint_pages, int64_t* results) {
    TempDb db(name);
    StoreOptions options;
    options.checkpoint_pages = checkpoint_pages;
    int64_t largest = 0;
    {
      std::unique_ptr<Store> store = OpenOrDie(db.path(), options);
      EXPECT_NE(store, nullptr);
      if (store == nullptr) return largest;
      EXPECT_TRUE(store->CreateSweep(MakeSweep("wal", Keys(0, 600), 8), kT0).ok());
      while (true) {
        absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 1, 0, kT0, kTtl);
        EXPECT_TRUE(jobs.ok()) << jobs.status();
        if (!jobs.ok() || jobs->empty()) break;
        const LeasedJob& job = jobs->front();
        EXPECT_TRUE(
            store->CompleteJob(job.job_id, job.lease_token, job.worker_id, ResultsFor(job), kT0)
                .ok());
        std::error_code error;
        const auto size = std::filesystem::file_size(db.path() + "-wal", error);
        if (!error) largest = std::max<int64_t>(largest, static_cast<int64_t>(size));
      }
    }
    *results = QueryIntOnFile(db.path(), "SELECT count(*) FROM results");
    return largest;
  };
  constexpr int64_t kFrame = 4096 + 24;  // a page and its frame header
  int64_t results = 0;
  const int64_t unchecked = wal_high_water("wal_unchecked", 1 << 20, &results);
  EXPECT_EQ(results, 600);
  // 16 pages to start a checkpoint, 64 at most before the writer does one
  // itself, plus one commit's pages (under 40 here) and the WAL's header.
  const int64_t checked = wal_high_water("wal_checked", 16, &results);
  EXPECT_EQ(results, 600);
  EXPECT_LE(checked, (64 + 40) * kFrame + 32);
  // Without checkpoints the same writes take the WAL several times past it.
  EXPECT_GT(unchecked, 4 * checked);
}

TEST(SqliteStoreFileTest, RefusesACheckpointThresholdBelowOnePage) {
  StoreOptions options;
  options.checkpoint_pages = 0;
  absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(":memory:", options);
  EXPECT_EQ(store.status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(SqliteStoreFileTest, UsesWalAndDocumentedLayout) {
  TempDb db("layout");
  {
    std::unique_ptr<Store> store = OpenOrDie(db.path());
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->CreateSweep(MakeSweep("layout", Keys(0, 1), 1), kT0).ok());
    absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 1, 0, kT0, kTtl);
    ASSERT_TRUE(jobs.ok());
    ASSERT_EQ(jobs->size(), 1u);
    engine::PointResult result = FullResult(5);
    result.dim_l.reset();
    ASSERT_TRUE(store
                    ->CompleteJob((*jobs)[0].job_id, (*jobs)[0].lease_token, (*jobs)[0].worker_id,
                                  {{Key(0), result}}, kT0 + 1)
                    .ok());
  }
  const engine::PointResult want = [] {
    engine::PointResult r = FullResult(5);
    r.dim_l.reset();
    return r;
  }();
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(db.path().c_str(), &raw), SQLITE_OK);
  auto query = [&](const char* sql, auto&& check) {
    sqlite3_stmt* stmt = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(raw, sql, -1, &stmt, nullptr), SQLITE_OK) << sqlite3_errmsg(raw);
    ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW) << sql;
    check(stmt);
    sqlite3_finalize(stmt);
  };
  query("PRAGMA journal_mode", [](sqlite3_stmt* s) {
    EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 0)), "wal");
  });
  query("SELECT value FROM schema_meta WHERE key = 'schema_version'",
        [](sqlite3_stmt* s) { EXPECT_EQ(sqlite3_column_int64(s, 0), 9); });
  // LYAPUNOV's row of schema 3 (FullResult's): scalars REAL, arrays packed.
  query(
      "SELECT typeof(kaplan_yorke), steps_per_cycle, length(exponents), length(block_std),"
      " length(convergence_steps), length(convergence) FROM result_lyapunov",
      [](sqlite3_stmt* s) {
        EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 0)), "real");
        EXPECT_EQ(sqlite3_column_double(s, 1), 2094.3951023931954);
        EXPECT_EQ(sqlite3_column_int64(s, 2), 8 * 3);
        EXPECT_EQ(sqlite3_column_int64(s, 3), 8 * 3);
        EXPECT_EQ(sqlite3_column_int64(s, 4), 8 * 2);
        EXPECT_EQ(sqlite3_column_int64(s, 5), 8 * 6);
      });
  // The transient and the uncertainties of schema 2 (FullResult's).
  query(
      "SELECT transient_cycles, settled, regime, typeof(settle_step), typeof(dim_l_std),"
      " length(dim_l_blocks), length(settle_steps) FROM results",
      [](sqlite3_stmt* s) {
        EXPECT_EQ(sqlite3_column_int64(s, 0), 321);
        EXPECT_EQ(sqlite3_column_int64(s, 1), 1);
        EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 2)), "PERIODIC");
        EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 3)), "real");
        EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 4)), "real");
        EXPECT_EQ(sqlite3_column_int64(s, 5), 8 * 3);
        EXPECT_EQ(sqlite3_column_int64(s, 6), 8 * 4);
      });
  // Scalars are REAL values, -0.0 kept; an absent optional is NULL.
  query("SELECT typeof(mu_min), mu_min, typeof(lambda2), typeof(dim_l), status FROM results",
        [](sqlite3_stmt* s) {
          EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 0)), "real");
          EXPECT_TRUE(std::signbit(sqlite3_column_double(s, 1)));
          EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 2)), "real");
          EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 3)), "null");
          EXPECT_STREQ(reinterpret_cast<const char*>(sqlite3_column_text(s, 4)), "SINGULAR");
        });
  // Arrays are little-endian float64 / int64, byte for byte.
  query("SELECT spectrum_ratio, box_counts, response_bins FROM result_joints WHERE joint = 0",
        [&](sqlite3_stmt* s) {
          auto le = [](const unsigned char* p) {
            uint64_t v = 0;
            for (int i = 0; i < 8; ++i) v |= uint64_t{p[i]} << (8 * i);
            return v;
          };
          const auto* ratio = static_cast<const unsigned char*>(sqlite3_column_blob(s, 0));
          const std::vector<double>& r = want.joints[0].spectrum->ratio;
          ASSERT_EQ(sqlite3_column_bytes(s, 0), static_cast<int>(8 * r.size()));
          for (size_t i = 0; i < r.size(); ++i) {
            EXPECT_EQ(le(ratio + 8 * i), std::bit_cast<uint64_t>(r[i])) << i;
          }
          const auto* counts = static_cast<const unsigned char*>(sqlite3_column_blob(s, 1));
          ASSERT_EQ(sqlite3_column_bytes(s, 1), 8 * 9);
          EXPECT_EQ(le(counts), uint64_t{1} << 32);  // j = 2
          const auto* bins = static_cast<const unsigned char*>(sqlite3_column_blob(s, 2));
          ASSERT_EQ(sqlite3_column_bytes(s, 2), 8 * 7);
          EXPECT_EQ(le(bins + 8 * 6), 7u);
        });
  query("SELECT has_phase_plane, phase_q IS NULL, fit_k IS NULL FROM result_joints WHERE joint = 2",
        [](sqlite3_stmt* s) {
          EXPECT_EQ(sqlite3_column_int64(s, 0), 0);
          EXPECT_EQ(sqlite3_column_int64(s, 1), 1);
          EXPECT_EQ(sqlite3_column_int64(s, 2), 1);
        });
  sqlite3_close(raw);
}

TEST(SqliteStoreFileTest, RefusesANewerSchemaVersion) {
  TempDb db("version");
  { ASSERT_NE(OpenOrDie(db.path()), nullptr); }
  ExecOnFile(db.path(), "UPDATE schema_meta SET value = 10 WHERE key = 'schema_version'");
  absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(db.path(), {});
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_NE(store.status().message().find("schema version 10; this build reads versions 1 to 9"),
            std::string::npos)
      << store.status();
}

// A store at `path` with one sweep "old" of two points, Key(0) and Key(1),
// completed with `first` and `second`; closed again, for a migration test
// to take columns away from.
void StoreAnOldSweep(const std::string& path, const engine::PointResult& first,
                     const engine::PointResult& second) {
  std::unique_ptr<Store> store = OpenOrDie(path);
  ASSERT_NE(store, nullptr);
  ASSERT_TRUE(store->CreateSweep(MakeSweep("old", Keys(0, 2), 2), kT0).ok());
  absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 1, 0, kT0, kTtl);
  ASSERT_TRUE(jobs.ok() && jobs->size() == 1);
  ASSERT_TRUE(store
                  ->CompleteJob((*jobs)[0].job_id, (*jobs)[0].lease_token, (*jobs)[0].worker_id,
                                {{Key(0), first}, {Key(1), second}}, kT0 + 1)
                  .ok());
}

// The DDL of the tables and indexes of schema `version`, by name, made by
// running the store's own SQL (version 1, then the migrations up to it) on
// a fresh in-memory database.
std::map<std::string, std::string> SchemaAtVersion(int64_t version) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(":memory:", &db), SQLITE_OK);
  EXPECT_EQ(sqlite3_exec(db, SchemaSql(), nullptr, nullptr, nullptr), SQLITE_OK);
  for (int64_t v = 1; v < version; ++v) {
    EXPECT_EQ(sqlite3_exec(db, MigrationSql(v), nullptr, nullptr, nullptr), SQLITE_OK);
  }
  std::map<std::string, std::string> ddl;
  sqlite3_stmt* stmt = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, "SELECT name, sql FROM sqlite_master WHERE sql IS NOT NULL", -1,
                               &stmt, nullptr),
            SQLITE_OK);
  while (sqlite3_step(stmt) == SQLITE_ROW) {
    ddl[reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0))] =
        reinterpret_cast<const char*>(sqlite3_column_text(stmt, 1));
  }
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return ddl;
}

// Takes schema 9 away again, for a file of schema 8: the tables schema 9
// rebuilt as schema 8 made them (the results keyed by point_key), holding
// the same rows, with their indexes, and no point ids. Nothing for a file
// without them (taken away already).
void DropSchemaNine(const std::string& path) {
  if (QueryIntOnFile(path,
                     "SELECT count(*) FROM pragma_table_info('sweep_points')"
                     " WHERE name = 'point_id'") == 0) {
    return;
  }
  std::map<std::string, std::string> v8 = SchemaAtVersion(8);
  std::string sql;
  for (const char* table :
       {"results", "result_joints", "result_lyapunov", "sweep_points", "jobs"}) {
    std::string ddl = v8[table];
    ASSERT_FALSE(ddl.empty()) << table;
    // Made beside the tables of schema 9 under a name of their own.
    ddl.replace(ddl.find(table), strlen(table), absl::StrCat(table, "_v8"));
    for (size_t at = ddl.find("REFERENCES results ("); at != std::string::npos;
         at = ddl.find("REFERENCES results (", at + 1)) {
      ddl.replace(at, strlen("REFERENCES results ("), "REFERENCES results_v8 (");
    }
    absl::StrAppend(&sql, ddl, ";\n");
  }
  absl::StrAppend(
      &sql,
      "INSERT INTO results_v8 SELECT point_key, status, error, stop_time, tracking_error_max,"
      " mu_min, mu_mean, mu_max, drift_norm, drift_cycles, lambda1, lambda2, dim_l, dim_l_reason,"
      " joints, computed_at, q0, transient_cycles, settled, regime, settle_step, dim_l_min,"
      " dim_l_max, dim_l_std, dim_l_blocks, settle_steps FROM results;\n"
      "INSERT INTO result_joints_v8 SELECT r.point_key, j.joint, j.drift, j.dc, j.dim_c,"
      " j.dim_c_r2, j.has_spectrum, j.spectrum_dc, j.has_phase_plane, j.has_response, j.fit_k,"
      " j.fit_a, j.fit_b, j.fit_alpha, j.fit_rms_db, j.fit_error, j.box_j, j.box_eps,"
      " j.box_counts, j.spectrum_ratio, j.spectrum_magnitude, j.phase_q, j.phase_qd,"
      " j.response_w, j.response_re, j.response_im, j.response_bins, j.dim_c_stderr"
      " FROM result_joints j JOIN results r USING (point_id);\n"
      "INSERT INTO result_lyapunov_v8 SELECT r.point_key, l.kaplan_yorke, l.step_seconds,"
      " l.steps_per_cycle, l.exponents, l.block_std, l.convergence_steps, l.convergence"
      " FROM result_lyapunov l JOIN results r USING (point_id);\n"
      "INSERT INTO sweep_points_v8 SELECT sweep_id, idx, robot, resolver, joints, resolver_kind,"
      " r, rho, w0, point_key, cached, unreachable, link_scale, dls_lambda, gp_gain, job_id"
      " FROM sweep_points;\n"
      "INSERT INTO jobs_v8 SELECT id, sweep_id, state, attempts, lease_token, worker_id,"
      " lease_expires_at, last_error, created_at, updated_at, first_idx, last_idx FROM jobs;\n"
      "DROP TABLE result_lyapunov; DROP TABLE result_joints; DROP TABLE results;\n"
      "DROP TABLE sweep_points; DROP TABLE jobs;\n");
  for (const char* table :
       {"results", "result_joints", "result_lyapunov", "sweep_points", "jobs"}) {
    absl::StrAppend(&sql, "ALTER TABLE ", table, "_v8 RENAME TO ", table, ";\n");
  }
  for (const char* index :
       {"sweep_points_by_place", "sweep_points_by_key", "jobs_by_state", "jobs_by_lease_token"}) {
    ASSERT_FALSE(v8[index].empty()) << index;
    absl::StrAppend(&sql, v8[index], ";\n");
  }
  absl::StrAppend(&sql,
                  "DELETE FROM counters WHERE name = 'point_ids';\n"
                  "UPDATE schema_meta SET value = 8 WHERE key = 'schema_version';\n");
  ExecOnFile(path, "BEGIN;\n" + sql + "COMMIT;");
  ASSERT_EQ(QueryIntOnFile(path, kSchemaVersion), 8);
}

// Takes schema 9 and 8 away again, for a file of schema 7.
void DropSchemaEight(const std::string& path) {
  DropSchemaNine(path);
  for (const char* sql : {"ALTER TABLE sweeps DROP COLUMN points_to_write",
                          "UPDATE schema_meta SET value = 7 WHERE key = 'schema_version'"}) {
    ExecOnFile(path, sql);
  }
}

// Takes schema 8 and 7 away again, for a file of schema 6: a job_points
// row for each point of a job, and the indexes as they were.
void DropSchemaSeven(const std::string& path) {
  DropSchemaEight(path);
  for (const char* sql :
       {"CREATE TABLE job_points (job_id INTEGER NOT NULL REFERENCES jobs (id),"
        " idx INTEGER NOT NULL, PRIMARY KEY (job_id, idx)) WITHOUT ROWID",
        "INSERT INTO job_points (job_id, idx)"
        " SELECT job_id, idx FROM sweep_points WHERE job_id IS NOT NULL",
        "CREATE INDEX job_points_by_idx ON job_points (idx)",
        "ALTER TABLE sweep_points DROP COLUMN job_id", "ALTER TABLE jobs DROP COLUMN first_idx",
        "ALTER TABLE jobs DROP COLUMN last_idx", "DROP INDEX sweep_points_by_key",
        "CREATE INDEX sweep_points_by_key ON sweep_points (point_key)",
        "DROP INDEX jobs_by_lease_token",
        "CREATE UNIQUE INDEX jobs_by_lease_token ON jobs (lease_token)",
        "CREATE INDEX jobs_by_sweep ON jobs (sweep_id, state)",
        "UPDATE schema_meta SET value = 6 WHERE key = 'schema_version'"}) {
    ExecOnFile(path, sql);
  }
}

// Takes schema 7 and 6 away again, for a file of schema 5.
void DropSchemaSix(const std::string& path) {
  DropSchemaSeven(path);
  for (const char* sql : {"DROP TABLE sweep_counts", "DROP TABLE sweep_axes",
                          "DROP INDEX sweep_points_by_place", "DROP INDEX job_points_by_idx"}) {
    ExecOnFile(path, sql);
  }
}

// A file of schema 1 (made here by taking schema 2's columns away again)
// opens migrated, with its results kept and read with the documented
// defaults, and takes results of the new kind.
TEST(SqliteStoreFileTest, MigratesASchemaOneFile) {
  TempDb db("migrate");
  StoreAnOldSweep(db.path(), FullResult(3), FullResult(3));
  DropSchemaNine(db.path());  // before the result tables lose schema 2's columns
  for (const char* column : {"transient_cycles", "settled", "regime", "settle_step", "dim_l_min",
                             "dim_l_max", "dim_l_std", "dim_l_blocks", "settle_steps"}) {
    ExecOnFile(db.path(), absl::StrCat("ALTER TABLE results DROP COLUMN ", column));
  }
  ExecOnFile(db.path(), "ALTER TABLE result_joints DROP COLUMN dim_c_stderr");
  ExecOnFile(db.path(), "DROP TABLE result_lyapunov");                     // schema 3's
  ExecOnFile(db.path(), "ALTER TABLE sweep_points DROP COLUMN unreachable");  // schema 4's
  for (const char* column : {"link_scale", "dls_lambda", "gp_gain"}) {     // schema 5's
    ExecOnFile(db.path(), absl::StrCat("ALTER TABLE sweep_points DROP COLUMN ", column));
  }
  DropSchemaSix(db.path());
  ExecOnFile(db.path(), "UPDATE schema_meta SET value = 1 WHERE key = 'schema_version'");

  std::unique_ptr<Store> store = OpenOrDie(db.path());
  absl::StatusOr<std::vector<StoredPoint>> points = store->GetSweepPoints(1, true);
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 2u);
  const engine::PointResult& old = *(*points)[0].result;
  EXPECT_EQ(old.transient_cycles, 0);
  EXPECT_FALSE(old.settled);
  EXPECT_EQ(old.regime, engine::Regime::kUnsettled);
  EXPECT_FALSE(old.settle_step);
  EXPECT_FALSE(old.dim_l_blocks);
  EXPECT_TRUE(old.settle_steps.empty());
  EXPECT_FALSE(old.joints[0].dim_c->stderr_dim);
  // Everything else is as stored, bit for bit.
  engine::PointResult expected = FullResult(3);
  expected.transient_cycles = 0;
  expected.settled = false;
  expected.regime = engine::Regime::kUnsettled;
  expected.settle_step.reset();
  expected.dim_l_blocks.reset();
  expected.settle_steps.clear();
  expected.joints[0].dim_c->stderr_dim.reset();
  expected.lyapunov.reset();
  ExpectSameBits(expected, old);

  // Migrated through 2, 3 and 4 to the current version.
  EXPECT_EQ(QueryIntOnFile(db.path(), kSchemaVersion), 9);

  ASSERT_TRUE(store->CreateSweep(MakeSweep("new", Keys(5, 1), 1), kT0 + 2).ok());
  absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 1, 0, kT0 + 2, kTtl);
  ASSERT_TRUE(jobs.ok() && jobs->size() == 1);
  const std::string key = (*jobs)[0].points[0].key;
  ASSERT_TRUE(store
                  ->CompleteJob((*jobs)[0].job_id, (*jobs)[0].lease_token, (*jobs)[0].worker_id,
                                {{key, FullResult(3)}}, kT0 + 3)
                  .ok());
  absl::StatusOr<StoredPoint> fresh = store->GetPoint(2, 0);
  ASSERT_TRUE(fresh.ok() && fresh->result);
  EXPECT_EQ(engine::Fingerprint(*fresh->result), engine::Fingerprint(FullResult(3)));
}

std::string FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

bool Exists(const std::string& path) { return ::access(path.c_str(), F_OK) == 0; }

// A file opened read-only reads as the coordinator's store does, refuses
// every write, and is left byte for byte as it was, with no -wal or -shm.
TEST(SqliteStoreFileTest, ReadOnlyReadsAndNeverWrites) {
  TempDb db("readonly");
  {
    std::unique_ptr<Store> store = OpenOrDie(db.path());
    ASSERT_TRUE(store->CreateSweep(MakeSweep("kept", Keys(0, 3), 3), kT0).ok());
    absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 1, 0, kT0, kTtl);
    ASSERT_TRUE(jobs.ok() && jobs->size() == 1);
    ASSERT_TRUE(store
                    ->CompleteJob((*jobs)[0].job_id, (*jobs)[0].lease_token, "w",
                                  ResultsFor((*jobs)[0]), kT0 + 1)
                    .ok());
  }
  ASSERT_FALSE(Exists(db.path() + "-wal"));
  const std::string bytes = FileBytes(db.path());
  {
    absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStoreReadOnly(db.path());
    ASSERT_TRUE(store.ok()) << store.status();
    absl::StatusOr<SweepInfo> info = (*store)->GetSweep(1);
    ASSERT_TRUE(info.ok()) << info.status();
    EXPECT_EQ(info->state, SweepState::kDone);
    absl::StatusOr<std::vector<StoredPoint>> points = (*store)->GetSweepPoints(1, true);
    ASSERT_TRUE(points.ok() && points->size() == 3u);
    // ResultsFor stored SimpleResult(1 + index), bit for bit.
    EXPECT_EQ(engine::Fingerprint(*(*points)[2].result), engine::Fingerprint(SimpleResult(3.0)));
    EXPECT_FALSE((*store)->CreateSweep(MakeSweep("new", Keys(5, 1), 1), kT0 + 2).ok());
    EXPECT_FALSE((*store)->CancelSweep(1, kT0 + 2).ok());
    absl::StatusOr<std::vector<LeasedJob>> leased = (*store)->LeaseJobs("w", 1, 0, kT0 + 2, kTtl);
    EXPECT_TRUE(!leased.ok() || leased->empty());
    EXPECT_FALSE(Exists(db.path() + "-wal"));
    EXPECT_FALSE(Exists(db.path() + "-shm"));
  }
  EXPECT_EQ(FileBytes(db.path()), bytes);
}

TEST(SqliteStoreFileTest, ReadOnlyRefusesWhatItCannotReadAndCreatesNothing) {
  TempDb missing("readonly_missing");
  absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStoreReadOnly(missing.path());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kNotFound) << store.status();
  EXPECT_NE(store.status().message().find("no such file"), std::string::npos) << store.status();
  EXPECT_FALSE(Exists(missing.path()));

  TempDb junk("readonly_junk");
  { std::ofstream(junk.path()) << std::string(4096, 'j'); }
  store = OpenSqliteStoreReadOnly(junk.path());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_NE(store.status().message().find("not a SQLite database"), std::string::npos)
      << store.status();
  EXPECT_EQ(FileBytes(junk.path()), std::string(4096, 'j'));

  TempDb other("readonly_other");
  ExecOnFile(other.path(), "CREATE TABLE notes (text TEXT)");
  store = OpenSqliteStoreReadOnly(other.path());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_NE(store.status().message().find("not a clpsweep one"), std::string::npos)
      << store.status();

  // An older schema is not migrated: the reader says how to.
  TempDb old("readonly_old");
  { ASSERT_NE(OpenOrDie(old.path()), nullptr); }
  ExecOnFile(old.path(), "UPDATE schema_meta SET value = 2 WHERE key = 'schema_version'");
  const std::string bytes = FileBytes(old.path());
  store = OpenSqliteStoreReadOnly(old.path());
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
  EXPECT_NE(store.status().message().find("schema version 2, older than this build's 9"),
            std::string::npos)
      << store.status();
  EXPECT_EQ(FileBytes(old.path()), bytes);
}

// The optional axes' columns of schema 5 (engine/sweep.h): a point's link
// scale and resolver parameter are stored and read back bit for bit, on
// the points of a sweep, of an extension and of a lease; a point without
// a parameter reads back without one.
TEST(SqliteStoreFileTest, StoresTheOptionalAxes) {
  TempDb db("axes");
  std::unique_ptr<Store> store = OpenOrDie(db.path());
  NewSweep sweep = MakeSweep("axes", Keys(0, 3), 3);
  sweep.points[0].link_scale = 0.75;
  sweep.points[0].dls_lambda = 0.1;
  sweep.points[1].dls_lambda = std::nextafter(0.05, 1.0);  // one ulp off: kept exactly
  sweep.points[2].spec.resolver.kind = engine::ResolverKind::kGp;
  sweep.points[2].gp_gain = 0.2;
  ASSERT_TRUE(store->CreateSweep(sweep, kT0).ok());
  engine::SweepPoint more = MakePoint(3, Key(3));
  more.link_scale = 1.5;
  ASSERT_TRUE(store->AddPoints(1, {more}, kT0 + 1).ok());

  absl::StatusOr<std::vector<StoredPoint>> points = store->GetSweepPoints(1, false);
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 4u);
  const auto& refs = *points;
  EXPECT_EQ(refs[0].ref.link_scale, 0.75);
  EXPECT_EQ(refs[0].ref.dls_lambda, 0.1);
  EXPECT_FALSE(refs[0].ref.gp_gain);
  EXPECT_EQ(refs[1].ref.link_scale, 1.0);
  EXPECT_EQ(refs[1].ref.dls_lambda, std::nextafter(0.05, 1.0));
  EXPECT_EQ(refs[2].ref.gp_gain, 0.2);
  EXPECT_FALSE(refs[2].ref.dls_lambda);
  EXPECT_EQ(refs[3].ref.link_scale, 1.5);
  EXPECT_FALSE(refs[3].ref.dls_lambda);
  absl::StatusOr<StoredPoint> one = store->GetPoint(1, 0);
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_EQ(one->ref.link_scale, 0.75);
  EXPECT_EQ(one->ref.dls_lambda, 0.1);

  // A worker leases the point as it was stored: its coordinates come from
  // these columns.
  absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 2, 0, kT0 + 2, kTtl);
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  ASSERT_EQ(jobs->size(), 2u);
  EXPECT_EQ((*jobs)[0].points[0].link_scale, 0.75);
  EXPECT_EQ((*jobs)[0].points[0].dls_lambda, 0.1);
  EXPECT_EQ((*jobs)[0].points[2].gp_gain, 0.2);
  EXPECT_EQ((*jobs)[1].points[0].link_scale, 1.5);

  // Not finite: refused, and nothing of the sweep is stored.
  NewSweep bad = MakeSweep("bad", Keys(10, 2), 2);
  bad.points[1].dls_lambda = std::numeric_limits<double>::infinity();
  absl::StatusOr<SweepInfo> refused = store->CreateSweep(bad, kT0 + 3);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument) << refused.status();
  EXPECT_EQ(store->GetSweepPoints(2, false).status().code(), absl::StatusCode::kNotFound);
}

// A file of schema 4 (made here by taking schema 5's columns away again):
// its points read as link scale 1 with no recorded parameter, its results
// as stored, and it takes points of the optional axes afterwards.
TEST(SqliteStoreFileTest, MigratesASchemaFourFile) {
  TempDb db("migrate4");
  StoreAnOldSweep(db.path(), FullResult(3), FullResult(4));
  DropSchemaNine(db.path());  // before sweep_points loses schema 5's columns
  for (const char* column : {"link_scale", "dls_lambda", "gp_gain"}) {
    ExecOnFile(db.path(), absl::StrCat("ALTER TABLE sweep_points DROP COLUMN ", column));
  }
  DropSchemaSix(db.path());
  ExecOnFile(db.path(), "UPDATE schema_meta SET value = 4 WHERE key = 'schema_version'");

  std::unique_ptr<Store> store = OpenOrDie(db.path());
  ASSERT_NE(store, nullptr);
  absl::StatusOr<std::vector<StoredPoint>> points = store->GetSweepPoints(1, true);
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 2u);
  for (const StoredPoint& p : *points) {
    EXPECT_EQ(p.ref.link_scale, 1.0);
    EXPECT_FALSE(p.ref.dls_lambda);
    EXPECT_FALSE(p.ref.gp_gain);
    ASSERT_TRUE(p.result);
  }
  ExpectSameBits(FullResult(3), *(*points)[0].result);
  ExpectSameBits(FullResult(4), *(*points)[1].result);

  EXPECT_EQ(QueryIntOnFile(db.path(), kSchemaVersion), 9);

  engine::SweepPoint scaled = MakePoint(2, Key(2));
  scaled.link_scale = 2.0;
  scaled.dls_lambda = 0.3;
  ASSERT_TRUE(store->AddPoints(1, {scaled}, kT0 + 2).ok());
  absl::StatusOr<StoredPoint> fresh = store->GetPoint(1, 2);
  ASSERT_TRUE(fresh.ok()) << fresh.status();
  EXPECT_EQ(fresh->ref.link_scale, 2.0);
  EXPECT_EQ(fresh->ref.dls_lambda, 0.3);
}

TEST(SqliteStoreFileTest, RefusesADatabaseOfSomethingElse) {
  TempDb db("foreign");
  ExecOnFile(db.path(), "CREATE TABLE notes (text TEXT)");
  absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(db.path(), {});
  EXPECT_EQ(store.status().code(), absl::StatusCode::kFailedPrecondition) << store.status();
}

// A file of a few MB: 64 sweeps' worth of full results, closed (so its WAL
// is checkpointed into it).
void FillFile(const std::string& path) {
  std::unique_ptr<Store> store = OpenOrDie(path);
  ASSERT_NE(store, nullptr);
  for (int sweep = 0; sweep < 64; ++sweep) {
    absl::StatusOr<SweepInfo> info =
        store->CreateSweep(MakeSweep("fill", Keys(2 * sweep, 2), 2), kT0);
    ASSERT_TRUE(info.ok()) << info.status();
    absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 1, 0, kT0, kTtl);
    ASSERT_TRUE(jobs.ok() && jobs->size() == 1u);
    const LeasedJob& job = (*jobs)[0];
    ASSERT_TRUE(store
                    ->CompleteJob(job.job_id, job.lease_token, job.worker_id,
                                  {{job.points[0].key, FullResult(sweep)},
                                   {job.points[1].key, FullResult(sweep + 100)}},
                                  kT0 + 1)
                    .ok());
  }
}

// 64 KiB of garbage written into the middle of the file, as the probe did.
void WriteGarbageMidway(const std::string& path) {
  FILE* f = std::fopen(path.c_str(), "r+b");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(std::fseek(f, 0, SEEK_END), 0);
  const long size = std::ftell(f);
  ASSERT_GT(size, 1 << 20);
  std::mt19937_64 rng(7);
  std::string garbage(64 << 10, '\0');
  for (char& c : garbage) c = static_cast<char>(rng());
  ASSERT_EQ(std::fseek(f, size / 2 / 4096 * 4096, SEEK_SET), 0);
  ASSERT_EQ(std::fwrite(garbage.data(), 1, garbage.size(), f), garbage.size());
  std::fclose(f);
}

TEST(SqliteStoreFileTest, RefusesACorruptFileAtStart) {
  TempDb db("garbage");
  FillFile(db.path());
  WriteGarbageMidway(db.path());
  for (bool full : {false, true}) {
    StoreOptions options;
    options.full_check = full;
    absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(db.path(), options);
    EXPECT_EQ(store.status().code(), absl::StatusCode::kDataLoss) << store.status();
    EXPECT_NE(store.status().message().find("corrupt"), absl::string_view::npos) << store.status();
  }
}

// The schema the store expects is the one it creates: a table or index
// gone or changed is refused, whatever else an operator added.
TEST(SqliteStoreFileTest, RefusesAFileWhoseSchemaIsNotTheStores) {
  const std::vector<std::pair<std::string, std::string>> damage = {
      {"DROP TABLE result_joints", "result_joints"},
      {"DROP INDEX jobs_by_lease_token", "jobs_by_lease_token"},
      {"ALTER TABLE jobs DROP COLUMN last_error", "jobs"},
      {"ALTER TABLE sweeps ADD COLUMN owner TEXT", "sweeps"},
      {"DROP INDEX jobs_by_state; CREATE INDEX jobs_by_state ON jobs (state)", "jobs_by_state"},
      // Schema 6's key index, and one on another expression of the key.
      {"DROP INDEX sweep_points_by_key;"
       " CREATE INDEX sweep_points_by_key ON sweep_points (point_key)",
       "sweep_points_by_key"},
      {"DROP INDEX sweep_points_by_key;"
       " CREATE INDEX sweep_points_by_key ON sweep_points (substr(point_key, 1, 8))",
       "sweep_points_by_key"},
      {"DROP INDEX jobs_by_lease_token;"
       " CREATE UNIQUE INDEX jobs_by_lease_token ON jobs (lease_token)",
       "jobs_by_lease_token"},
  };
  for (const auto& [sql, named] : damage) {
    TempDb db("schema");
    { ASSERT_NE(OpenOrDie(db.path()), nullptr); }
    ExecOnFile(db.path(), sql);
    absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(db.path(), {});
    EXPECT_EQ(store.status().code(), absl::StatusCode::kDataLoss) << sql << ": " << store.status();
    EXPECT_NE(store.status().message().find(named), absl::string_view::npos)
        << sql << ": " << store.status();
  }
  TempDb db("extras");
  { ASSERT_NE(OpenOrDie(db.path()), nullptr); }
  ExecOnFile(db.path(),
             "CREATE INDEX mine ON results (status); CREATE TABLE notes (text TEXT);"
             " CREATE TRIGGER t AFTER INSERT ON notes BEGIN SELECT 1; END");
  EXPECT_NE(OpenOrDie(db.path()), nullptr);
}

// Two coordinators on one file would each think they own every lease.
TEST(SqliteStoreFileTest, RefusesASecondStoreOnTheSameFile) {
  TempDb db("twice");
  {
    std::unique_ptr<Store> first = OpenOrDie(db.path());
    ASSERT_NE(first, nullptr);
    absl::StatusOr<std::unique_ptr<Store>> second = OpenSqliteStore(db.path(), {});
    EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition) << second.status();
    EXPECT_NE(second.status().message().find("in use"), absl::string_view::npos) << second.status();
    // The first one is unharmed.
    EXPECT_TRUE(first->CreateSweep(MakeSweep("still", Keys(0, 1), 1), kT0).ok());
  }
  EXPECT_NE(OpenOrDie(db.path()), nullptr);  // free again once the first has closed
}

// When even a point's FAILED result cannot be stored, its job still fails
// for good, with both reasons, and its points count as failed: one bad key
// never wedges the sweep, and an expired lease of it never stops leasing.
TEST(SqliteStoreFileTest, AJobFailsForGoodEvenWhenItsFailedResultsCannotBeStored) {
  TempDb db("unstorable");
  StoreOptions options;
  options.max_attempts = 1;
  std::unique_ptr<Store> store = OpenOrDie(db.path(), options);
  ASSERT_NE(store, nullptr);
  absl::StatusOr<SweepInfo> info = store->CreateSweep(MakeSweep("bad", Keys(0, 6), 2), kT0);
  ASSERT_TRUE(info.ok()) << info.status();
  ExecOnFile(
      db.path(),
      "CREATE TRIGGER fault BEFORE INSERT ON results WHEN NEW.point_key IN ('key-0', 'key-2')"
      " BEGIN SELECT RAISE(ABORT, 'injected fault'); END");
  absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 2, 0, kT0, kTtl);
  ASSERT_TRUE(jobs.ok() && jobs->size() == 2u) << jobs.status();
  // Reported by its worker (or by the coordinator for a store error).
  EXPECT_TRUE(
      store->FailJob((*jobs)[0].job_id, (*jobs)[0].lease_token, "w", "boom", false, kT0 + 1).ok());
  // Expired, and failed for good by the next lease request, which goes on.
  jobs = store->LeaseJobs("w", 2, 0, kT0 + kTtl, kTtl);
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  ASSERT_EQ(jobs->size(), 1u);
  ASSERT_TRUE(store
                  ->CompleteJob((*jobs)[0].job_id, (*jobs)[0].lease_token, "w",
                                ResultsFor((*jobs)[0]), kT0 + kTtl + 1)
                  .ok());
  absl::StatusOr<SweepInfo> after = store->GetSweep(info->id);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->state, SweepState::kDone);
  EXPECT_EQ(after->points_done, 6);
  EXPECT_EQ(after->points_failed, 4);
  absl::StatusOr<StoreStats> stats = store->Stats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->jobs_failed, 2);
  EXPECT_EQ(stats->results, 2);  // key-4 and key-5; no FAILED row of a job that could not take one
}

// Reads have connections of their own: a write stuck behind another
// process's lock (the store's writer waiting out SQLite's busy timeout)
// holds up no read.
TEST(SqliteStoreFileTest, ReadsDoNotWaitForAWriteInProgress) {
  TempDb db("readers");
  std::unique_ptr<Store> store = OpenOrDie(db.path());
  ASSERT_NE(store, nullptr);
  absl::StatusOr<SweepInfo> info = store->CreateSweep(MakeSweep("read", Keys(0, 2), 2), kT0);
  ASSERT_TRUE(info.ok()) << info.status();
  sqlite3* blocker = nullptr;
  ASSERT_EQ(sqlite3_open(db.path().c_str(), &blocker), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(blocker, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK);
  std::thread writer([&] { store->CancelSweep(info->id, kT0 + 1).IgnoreError(); });
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the writer waits for the lock
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<SweepInfo> read = store->GetSweep(info->id);
  absl::StatusOr<std::vector<StoredPoint>> page =
      store->GetSweepPointsPage(info->id, -1, 8, 1 << 20);
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  sqlite3_exec(blocker, "ROLLBACK", nullptr, nullptr, nullptr);
  sqlite3_close(blocker);
  writer.join();
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_TRUE(page.ok()) << page.status();
  EXPECT_EQ(read->state, SweepState::kPending);  // the cancel had not committed
  EXPECT_EQ(page->size(), 2u);
  EXPECT_LT(waited, 1.0);
}

TEST(SqliteStoreFileTest, AFailureMidwayLeavesNothing) {
  TempDb db("midway");
  std::unique_ptr<Store> store = OpenOrDie(db.path());
  ASSERT_NE(store, nullptr);
  absl::StatusOr<SweepInfo> info = store->CreateSweep(MakeSweep("midway", Keys(0, 3), 3), kT0);
  ASSERT_TRUE(info.ok());
  absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 1, 0, kT0, kTtl);
  ASSERT_TRUE(jobs.ok());
  ASSERT_EQ(jobs->size(), 1u);
  const LeasedJob job = (*jobs)[0];
  // A fault injected from outside: the write of the third result fails after
  // the first two went in.
  ExecOnFile(db.path(),
             "CREATE TRIGGER fault BEFORE INSERT ON results WHEN NEW.point_key = 'key-2'"
             " BEGIN SELECT RAISE(ABORT, 'injected fault'); END");
  absl::Status status =
      store->CompleteJob(job.job_id, job.lease_token, job.worker_id, ResultsFor(job), kT0 + 1);
  EXPECT_FALSE(status.ok());
  absl::StatusOr<StoreStats> stats = store->Stats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->results, 0);
  EXPECT_EQ(stats->jobs_leased, 1);
  absl::StatusOr<SweepInfo> after = store->GetSweep(info->id);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->points_done, 0);
  EXPECT_EQ(after->updated_at, info->updated_at);

  ExecOnFile(db.path(), "DROP TRIGGER fault");
  EXPECT_TRUE(
      store->CompleteJob(job.job_id, job.lease_token, job.worker_id, ResultsFor(job), kT0 + 1)
          .ok());
  stats = store->Stats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->results, 3);
}

// Writes that queue up while a commit is pending run together in the next
// transaction; each is still all or nothing on its own. Another connection
// holds the write lock so that every call queues behind the first, then
// lets them go: one call hits an injected fault, one carries a stale token,
// and the rest land, and stay after a reopen.
TEST(SqliteStoreFileTest, ConcurrentWritesCommitTogetherAndFailAlone) {
  TempDb db("group");
  constexpr int kJobs = 16;
  {
    std::unique_ptr<Store> store = OpenOrDie(db.path());
    ASSERT_NE(store, nullptr);
    ASSERT_TRUE(store->CreateSweep(MakeSweep("group", Keys(0, kJobs), 1), kT0).ok());
    absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", kJobs, 0, kT0, kTtl);
    ASSERT_TRUE(jobs.ok()) << jobs.status();
    ASSERT_EQ(jobs->size(), static_cast<size_t>(kJobs));
    ExecOnFile(db.path(),
               "CREATE TRIGGER fault BEFORE INSERT ON result_joints WHEN NEW.point_id ="
               " (SELECT point_id FROM sweep_points WHERE point_key = 'key-5') AND NEW.joint = 2 "
               "BEGIN SELECT RAISE(ABORT, 'injected fault'); END");

    sqlite3* blocker = nullptr;
    ASSERT_EQ(sqlite3_open(db.path().c_str(), &blocker), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(blocker, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK);
    std::vector<absl::Status> statuses(kJobs);
    std::vector<std::thread> threads;
    for (int i = 0; i < kJobs; ++i) {
      threads.emplace_back([&, i] {
        const LeasedJob& job = (*jobs)[i];
        const int64_t token = i == 9 ? job.lease_token + 1000 : job.lease_token;
        statuses[i] =
            store->CompleteJob(job.job_id, token, job.worker_id, ResultsFor(job), kT0 + 1);
      });
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    ASSERT_EQ(sqlite3_exec(blocker, "COMMIT", nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(blocker);
    for (std::thread& t : threads) t.join();

    for (int i = 0; i < kJobs; ++i) {
      const LeasedJob& job = (*jobs)[i];
      if (job.points[0].key == Key(5)) {
        EXPECT_FALSE(statuses[i].ok()) << "job " << i;
      } else if (i == 9) {
        EXPECT_EQ(statuses[i].code(), absl::StatusCode::kFailedPrecondition) << statuses[i];
      } else {
        EXPECT_TRUE(statuses[i].ok()) << "job " << i << ": " << statuses[i];
      }
    }
  }
  // What the calls that succeeded wrote was committed; the two that failed
  // left nothing, not even the first joints of key-5.
  ExecOnFile(db.path(), "DROP TRIGGER fault");
  std::unique_ptr<Store> store = OpenOrDie(db.path());
  ASSERT_NE(store, nullptr);
  absl::StatusOr<StoreStats> stats = store->Stats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->results, kJobs - 2);
  EXPECT_EQ(stats->jobs_done, kJobs - 2);
  EXPECT_EQ(stats->jobs_leased, 2);
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(db.path().c_str(), &raw), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(raw,
                               "SELECT count(*) FROM result_joints WHERE point_id ="
                               " (SELECT point_id FROM sweep_points WHERE point_key = 'key-5')",
                               -1, &stmt, nullptr),
            SQLITE_OK);
  ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int64(stmt, 0), 0);
  sqlite3_finalize(stmt);
  sqlite3_close(raw);
}

// The counts a sweep's status is read from (sweep_counts), held against a
// recount of its rows after each of a random mix of every write that
// changes them: sweeps made and extended over keys they share (results
// cached, FAILED ones retried by another sweep), leases, results of every
// status, failures, releases, expiries, jobs failed for good with and
// without their FAILED rows (a fault injected for one key), unreachable
// points and cancels.
void ExpectSameInfo(const SweepInfo& want, const SweepInfo& got, const std::string& where) {
  EXPECT_EQ(want.name, got.name) << where;
  EXPECT_EQ(want.state, got.state) << where;
  EXPECT_EQ(want.points_total, got.points_total) << where;
  EXPECT_EQ(want.points_to_write, got.points_to_write) << where;
  EXPECT_EQ(want.points_done, got.points_done) << where;
  EXPECT_EQ(want.points_failed, got.points_failed) << where;
  EXPECT_EQ(want.points_singular, got.points_singular) << where;
  EXPECT_EQ(want.points_diverged, got.points_diverged) << where;
  EXPECT_EQ(want.points_unreachable, got.points_unreachable) << where;
  EXPECT_EQ(want.points_cached, got.points_cached) << where;
  EXPECT_EQ(want.jobs_total, got.jobs_total) << where;
  EXPECT_EQ(want.jobs_done, got.jobs_done) << where;
  EXPECT_EQ(want.jobs_cancelled, got.jobs_cancelled) << where;
  EXPECT_EQ(want.created_at, got.created_at) << where;
  EXPECT_EQ(want.updated_at, got.updated_at) << where;
}

TEST(SqliteStoreFileTest, CountsEqualARecountAfterARandomMixOfWrites) {
  TempDb db("counts");
  StoreOptions options;
  options.max_attempts = 2;
  std::unique_ptr<Store> store = OpenOrDie(db.path(), options);
  ASSERT_NE(store, nullptr);
  // The FAILED rows of keys 18 to 23 cannot be stored: their jobs fail for
  // good without them (and a later result of another status counts).
  ExecOnFile(db.path(),
             "CREATE TRIGGER fault BEFORE INSERT ON results"
             " WHEN NEW.status = 'FAILED' AND NEW.point_key IN ('key-18', 'key-19', 'key-20',"
             " 'key-21', 'key-22', 'key-23')"
             " BEGIN SELECT RAISE(ABORT, 'injected fault'); END");
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(db.path().c_str(), &raw), SQLITE_OK);

  std::mt19937_64 rng(20261217);
  const auto pick = [&](int n) { return static_cast<int>(rng() % static_cast<uint64_t>(n)); };
  constexpr int kKeys = 24;
  std::vector<int64_t> sweeps;
  std::map<int64_t, int64_t> next_index;  // by sweep
  std::vector<LeasedJob> held;
  double now = kT0;
  int failed_for_good_without_rows = 0;
  const auto random_points = [&](int64_t first, int n) {
    std::vector<engine::SweepPoint> points;
    std::set<int> used;
    for (int i = 0; i < n; ++i) {
      int k = pick(kKeys);
      while (!used.insert(k).second) k = (k + 1) % kKeys;
      engine::SweepPoint p = MakePoint(first + i, Key(k));
      if (pick(8) == 0) p.unreachable = "the circle is out of reach";
      points.push_back(std::move(p));
    }
    return points;
  };
  for (int step = 0; step < 600; ++step) {
    now += 0.25 + pick(4);
    const int op = sweeps.empty() ? 0 : pick(20);
    if (op == 0) {
      NewSweep sweep;
      sweep.name = absl::StrCat("s", step);
      sweep.spec = "spec";
      sweep.points = random_points(0, 1 + pick(8));
      sweep.points_per_job = 1 + pick(3);
      absl::StatusOr<SweepInfo> info = store->CreateSweep(sweep, now);
      ASSERT_TRUE(info.ok()) << info.status();
      sweeps.push_back(info->id);
      next_index[info->id] = static_cast<int64_t>(sweep.points.size());
    } else if (op == 1) {
      const int64_t id = sweeps[pick(static_cast<int>(sweeps.size()))];
      std::vector<engine::SweepPoint> points = random_points(next_index[id], 1 + pick(4));
      absl::StatusOr<SweepInfo> info = store->AddPoints(id, points, now);
      if (info.ok()) next_index[id] += static_cast<int64_t>(points.size());
    } else if (op == 2) {
      store->CancelSweep(sweeps[pick(static_cast<int>(sweeps.size()))], now).IgnoreError();
    } else if (op <= 7) {
      absl::StatusOr<std::vector<LeasedJob>> jobs =
          store->LeaseJobs("w", 1 + pick(3), 0, now, kTtl);
      ASSERT_TRUE(jobs.ok()) << jobs.status();
      for (LeasedJob& job : *jobs) held.push_back(std::move(job));
    } else if (op <= 13 && !held.empty()) {
      const size_t i = static_cast<size_t>(pick(static_cast<int>(held.size())));
      std::vector<KeyedResult> results = ResultsFor(held[i], step);
      for (KeyedResult& r : results) {
        const int status = pick(6);
        if (status == 0) {
          engine::PointResult failed;
          failed.status = engine::PointStatus::kFailed;
          failed.error = "the worker's engine failed";
          r.result = failed;
        }
        if (status == 1) r.result.status = engine::PointStatus::kSingular;
        if (status == 2) r.result.status = engine::PointStatus::kDiverged;
      }
      store->CompleteJob(held[i].job_id, held[i].lease_token, "w", results, now).IgnoreError();
      held.erase(held.begin() + static_cast<std::ptrdiff_t>(i));
    } else if (op <= 16 && !held.empty()) {
      const size_t i = static_cast<size_t>(pick(static_cast<int>(held.size())));
      store->FailJob(held[i].job_id, held[i].lease_token, "w", "boom", pick(3) == 0, now)
          .IgnoreError();
      held.erase(held.begin() + static_cast<std::ptrdiff_t>(i));
    } else {
      now += kTtl;  // every lease held expires, requeued or failed for good
      held.clear();
    }
    for (const int64_t id : sweeps) {
      absl::StatusOr<SweepInfo> want = RecountSweep(raw, id);
      ASSERT_TRUE(want.ok()) << want.status();
      absl::StatusOr<SweepInfo> got = store->GetSweep(id);
      ASSERT_TRUE(got.ok()) << got.status();
      ExpectSameInfo(*want, *got, absl::StrCat("sweep ", id, " after step ", step));
      if (HasFailure()) {
        sqlite3_close(raw);
        return;
      }
    }
  }
  // The mix reached every kind of count.
  int64_t done = 0, failed = 0, singular = 0, diverged = 0, unreachable = 0, cached = 0,
          cancelled = 0;
  for (const int64_t id : sweeps) {
    absl::StatusOr<SweepInfo> info = store->GetSweep(id);
    ASSERT_TRUE(info.ok());
    done += info->points_done;
    failed += info->points_failed;
    singular += info->points_singular;
    diverged += info->points_diverged;
    unreachable += info->points_unreachable;
    cached += info->points_cached;
    cancelled += info->jobs_cancelled;
  }
  EXPECT_GT(done, 0);
  EXPECT_GT(failed, 0);
  EXPECT_GT(singular, 0);
  EXPECT_GT(diverged, 0);
  EXPECT_GT(unreachable, 0);
  EXPECT_GT(cached, 0);
  EXPECT_GT(cancelled, 0);
  // Some job failed for good without the FAILED rows of its points.
  {
    sqlite3_stmt* stmt = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(raw,
                                 "SELECT count(*) FROM jobs WHERE state = 'FAILED'"
                                 " AND last_error LIKE '%could not be stored%'",
                                 -1, &stmt, nullptr),
              SQLITE_OK);
    ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW);
    failed_for_good_without_rows = static_cast<int>(sqlite3_column_int64(stmt, 0));
    sqlite3_finalize(stmt);
  }
  EXPECT_GT(failed_for_good_without_rows, 0);
  sqlite3_close(raw);
}

// A file of schema 5 (made here by taking schema 6's tables away again)
// opens with its counts recounted from its rows: leased, done and failed
// jobs, a cached point and an unreachable one; and its axes are filled, so
// its surfaces read by place.
TEST(SqliteStoreFileTest, MigratesASchemaFiveFile) {
  TempDb db("migrate5");
  StoreAnOldSweep(db.path(), FullResult(3), FullResult(4));
  std::vector<SweepInfo> before;
  {
    std::unique_ptr<Store> store = OpenOrDie(db.path());
    ASSERT_NE(store, nullptr);
    NewSweep second = MakeSweep("second", Keys(1, 5), 1);  // key-1 cached
    second.points[4].unreachable = "out of reach";
    ASSERT_TRUE(store->CreateSweep(second, kT0 + 2).ok());
    absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 2, 0, kT0 + 2, kTtl);
    ASSERT_TRUE(jobs.ok() && jobs->size() == 2u);
    ASSERT_TRUE(
        store->FailJob((*jobs)[0].job_id, (*jobs)[0].lease_token, "w", "boom", false, kT0 + 3)
            .ok());
    for (int64_t id : {1, 2}) before.push_back(*store->GetSweep(id));
  }
  DropSchemaSix(db.path());
  ExecOnFile(db.path(), "UPDATE schema_meta SET value = 5 WHERE key = 'schema_version'");

  std::unique_ptr<Store> store = OpenOrDie(db.path());
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(QueryIntOnFile(db.path(), kSchemaVersion), 9);
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(db.path().c_str(), &raw), SQLITE_OK);
  for (int64_t id : {1, 2}) {
    absl::StatusOr<SweepInfo> got = store->GetSweep(id);
    ASSERT_TRUE(got.ok()) << got.status();
    ExpectSameInfo(before[id - 1], *got, absl::StrCat("sweep ", id));
    absl::StatusOr<SweepInfo> recount = RecountSweep(raw, id);
    ASSERT_TRUE(recount.ok());
    ExpectSameInfo(*recount, *got, absl::StrCat("recount of sweep ", id));
  }
  sqlite3_close(raw);
  EXPECT_EQ(before[1].points_cached, 1);
  EXPECT_EQ(before[1].points_unreachable, 1);
  EXPECT_EQ(before[1].state, SweepState::kRunning);

  SweepAxes axes;
  absl::StatusOr<std::vector<StoredPoint>> points = store->GetSweepPointsAt(
      2,
      [](const SweepAxes& a) {
        PointSelection at;
        at.r = std::vector<double>{a.r[1]};
        return at;
      },
      false, &axes);
  ASSERT_TRUE(points.ok()) << points.status();
  EXPECT_EQ(axes.r, (std::vector<double>{1.0, 1.125, 1.25, 1.375, 1.5}));
  EXPECT_EQ(axes.robots, (std::vector<std::pair<int, int>>{{0, 3}, {1, 3}}));
  ASSERT_EQ(axes.resolvers.size(), 1u);
  EXPECT_EQ(axes.resolvers[0].first, 1);
  EXPECT_EQ(axes.resolvers[0].second, engine::ResolverKind::kDls);
  ASSERT_EQ(points->size(), 1u);
  EXPECT_EQ((*points)[0].ref.index, 1);
}

// A key's points are found through sweep_points_by_key, as SCHEMA.md says
// to ask for them, and not when asked for by point_key alone; a job's
// points through the primary key.
TEST(SqliteStoreFileTest, KeysAndJobsAreSoughtThroughTheirIndexes) {
  TempDb db("plans");
  { ASSERT_NE(OpenOrDie(db.path()), nullptr); }
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(db.path().c_str(), &raw), SQLITE_OK);
  const auto plan = [&](const std::string& sql) {
    std::string details;
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(raw, ("EXPLAIN QUERY PLAN " + sql).c_str(), -1, &stmt, nullptr),
              SQLITE_OK)
        << sqlite3_errmsg(raw);
    while (sqlite3_step(stmt) == SQLITE_ROW) {
      absl::StrAppend(&details, reinterpret_cast<const char*>(sqlite3_column_text(stmt, 3)), "; ");
    }
    sqlite3_finalize(stmt);
    return details;
  };
  const std::string by_key = plan(
      "SELECT sweep_id, idx FROM sweep_points WHERE substr(point_key, 1, 16) ="
      " substr(?1, 1, 16) AND +point_key = ?1 ORDER BY sweep_id");
  EXPECT_NE(by_key.find("USING INDEX sweep_points_by_key"), std::string::npos) << by_key;
  // Without the +, SQLite puts ?1 for point_key into the first term.
  const std::string rewritten = plan(
      "SELECT sweep_id, idx FROM sweep_points WHERE substr(point_key, 1, 16) ="
      " substr(?1, 1, 16) AND point_key = ?1");
  EXPECT_EQ(rewritten.find("sweep_points_by_key"), std::string::npos) << rewritten;
  const std::string job = plan(
      "SELECT sp.idx FROM jobs j JOIN sweep_points sp ON sp.sweep_id = j.sweep_id"
      " AND sp.idx BETWEEN j.first_idx AND j.last_idx AND sp.job_id = j.id WHERE j.id = ?1");
  EXPECT_NE(job.find("SEARCH sp USING PRIMARY KEY (sweep_id=? AND idx>? AND idx<?)"),
            std::string::npos)
      << job;
  sqlite3_close(raw);
}

// A file of schema 6 (a job_points row for each point of a job) opens
// migrated to 7: every job keeps its points, in order, whatever its state;
// the counts are the recount's; and the jobs still to run lease, complete
// and fail as before.
TEST(SqliteStoreFileTest, MigratesASchemaSixFile) {
  TempDb db("migrate6");
  StoreAnOldSweep(db.path(), FullResult(3), FullResult(4));  // sweep 1: one job, DONE
  std::vector<SweepInfo> before;
  std::map<int64_t, std::vector<int64_t>> job_points;  // job id: its points' indexes
  int64_t queued_job = 0;
  LeasedJob held;  // leased under schema 6, completed under 7
  {
    std::unique_ptr<Store> store = OpenOrDie(db.path());
    ASSERT_NE(store, nullptr);
    NewSweep second = MakeSweep("second", Keys(1, 9), 2);  // key-1 cached
    second.points[4].unreachable = "out of reach";
    ASSERT_TRUE(store->CreateSweep(second, kT0 + 2).ok());
    // Sweep 2's jobs: [key-2, key-3], [key-4, key-6] (key-5 a hole),
    // [key-7, key-8], [key-9].
    absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 3, 0, kT0 + 2, kTtl);
    ASSERT_TRUE(jobs.ok() && jobs->size() == 3u);
    for (const LeasedJob& job : *jobs) {
      for (const PointRef& p : job.points) job_points[job.job_id].push_back(p.index);
    }
    ASSERT_TRUE(
        store->FailJob((*jobs)[0].job_id, (*jobs)[0].lease_token, "w", "boom", false, kT0 + 3)
            .ok());
    std::vector<KeyedResult> done;
    for (const PointRef& p : (*jobs)[1].points) done.push_back({p.key, FullResult(p.joints)});
    ASSERT_TRUE(
        store->CompleteJob((*jobs)[1].job_id, (*jobs)[1].lease_token, "w", done, kT0 + 3).ok());
    for (int64_t id : {1, 2}) before.push_back(*store->GetSweep(id));
    held = (*jobs)[2];
    queued_job = held.job_id + 1;
  }
  EXPECT_EQ(job_points.begin()->second, (std::vector<int64_t>{1, 2}));
  EXPECT_EQ(std::next(job_points.begin())->second, (std::vector<int64_t>{3, 5}));
  DropSchemaSeven(db.path());
  ASSERT_EQ(QueryIntOnFile(db.path(), "SELECT count(*) FROM job_points"), 9);

  std::unique_ptr<Store> store = OpenOrDie(db.path());
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(QueryIntOnFile(db.path(), kSchemaVersion), 9);
  EXPECT_EQ(QueryIntOnFile(db.path(),
                           "SELECT count(*) FROM sqlite_master"
                           " WHERE name IN ('job_points', 'job_points_by_idx')"),
            0);
  // Every point that was in a job is in the same one, and in no other.
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT count(*) FROM sweep_points WHERE job_id IS NOT NULL"),
            9);
  for (const auto& [job_id, indexes] : job_points) {
    // The indexes (each a digit here) read as one number: 12 for 1 and 2.
    const std::string sql = absl::StrCat(
        "SELECT CAST(group_concat(idx, '') AS INTEGER) FROM (SELECT sp.idx FROM jobs j",
        " JOIN sweep_points sp ON sp.sweep_id = j.sweep_id",
        " AND sp.idx BETWEEN j.first_idx AND j.last_idx AND sp.job_id = j.id WHERE j.id = ", job_id,
        " ORDER BY sp.idx)");
    int64_t want = 0;
    for (int64_t i : indexes) want = 10 * want + i;
    EXPECT_EQ(QueryIntOnFile(db.path(), sql.c_str()), want) << "job " << job_id;
  }
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(db.path().c_str(), &raw), SQLITE_OK);
  for (int64_t id : {1, 2}) {
    absl::StatusOr<SweepInfo> got = store->GetSweep(id);
    ASSERT_TRUE(got.ok()) << got.status();
    ExpectSameInfo(before[id - 1], *got, absl::StrCat("sweep ", id));
    absl::StatusOr<SweepInfo> recount = RecountSweep(raw, id);
    ASSERT_TRUE(recount.ok());
    ExpectSameInfo(*recount, *got, absl::StrCat("recount of sweep ", id));
  }
  // The job that failed once is retried and the last one, never leased,
  // leases with its one point; they and the one leased before complete, and
  // the sweep is done.
  absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 4, 0, kT0 + 4, kTtl);
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  ASSERT_EQ(jobs->size(), 2u);
  jobs->push_back(held);
  EXPECT_EQ((*jobs)[0].job_id, job_points.begin()->first);
  EXPECT_EQ((*jobs)[1].job_id, queued_job);
  ASSERT_EQ((*jobs)[1].points.size(), 1u);
  EXPECT_EQ((*jobs)[1].points[0].key, Key(9));
  for (const LeasedJob& job : *jobs) {
    std::vector<KeyedResult> results;
    for (const PointRef& p : job.points) results.push_back({p.key, FullResult(p.joints)});
    ASSERT_TRUE(store->CompleteJob(job.job_id, job.lease_token, "w", results, kT0 + 5).ok());
  }
  absl::StatusOr<SweepInfo> after = store->GetSweep(2);
  ASSERT_TRUE(after.ok());
  absl::StatusOr<SweepInfo> recount = RecountSweep(raw, 2);
  ASSERT_TRUE(recount.ok());
  ExpectSameInfo(*recount, *after, "sweep 2 after its last jobs");
  EXPECT_EQ(after->state, SweepState::kDone);
  EXPECT_EQ(after->points_done, after->points_total);
  sqlite3_close(raw);
}

// A surface read by place (ReadSurface) is the surface over every point of
// the sweep, for requests on one and two axes, filters by a value that is
// only near the stored one, split series, and a filter no point matches
// (the same error, naming the same values).
TEST(SqliteStoreFileTest, SurfacesReadByPlaceAreTheSurfacesOverTheWholeSweep) {
  TempDb db("surfaces");
  std::unique_ptr<Store> store = OpenOrDie(db.path());
  ASSERT_NE(store, nullptr);
  NewSweep sweep;
  sweep.name = "grid";
  sweep.spec = "spec";
  sweep.points_per_job = 3;
  int64_t index = 0;
  for (int robot = 0; robot < 2; ++robot) {
    for (int ir = 0; ir < 6; ++ir) {
      for (int irho = 0; irho < 3; ++irho) {
        for (int iw = 0; iw < 2; ++iw) {
          engine::SweepPoint p = MakePoint(index, Key(static_cast<int>(index)));
          p.robot_index = robot;
          p.r = 0.1 * ir + 0.2;  // 0.30000000000000004 and the like
          p.rho = 0.05 + 0.05 * irho;
          p.w0 = 2.0 + iw;
          sweep.points.push_back(p);
          ++index;
        }
      }
    }
  }
  ASSERT_TRUE(store->CreateSweep(sweep, kT0).ok());
  for (int i = 0; i < 12; ++i) {  // some results, some cells still holes
    absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 1, 0, kT0, kTtl);
    ASSERT_TRUE(jobs.ok() && jobs->size() == 1u);
    ASSERT_TRUE(store
                    ->CompleteJob((*jobs)[0].job_id, (*jobs)[0].lease_token, "w",
                                  ResultsFor((*jobs)[0], i), kT0 + 1)
                    .ok());
  }
  absl::StatusOr<std::vector<StoredPoint>> all = store->GetSweepPoints(1, false);
  ASSERT_TRUE(all.ok());
  struct Case {
    std::string x, y;
    std::map<std::string, std::string> where;
  };
  const std::vector<Case> cases = {
      {"r", "", {{"rho", "0.1"}, {"w0", "3"}}},
      {"r", "", {{"rho", "0.1"}, {"w0", "3"}, {"robot", "#1"}}},
      {"r", "rho", {{"w0", "2"}}},
      {"rho", "w0", {{"r", "0.3"}}},  // the stored r is 0.30000000000000004
      {"r", "", {{"rho", "0.1"}}},    // split by w0 and robot
      {"w0", "", {{"r", "0.7"}, {"rho", "0.15"}, {"robot", "3"}}},
      {"r", "", {}},
      {"r", "", {{"rho", "0.1"}, {"w0", "7"}}},  // no point: NOT_FOUND
      {"r", "", {{"r", "0.35"}}},                // no point either
  };
  for (const Case& c : cases) {
    v1::GetSurfaceRequest request;
    request.set_sweep_id(1);
    request.set_metric("mu_mean");
    request.set_x_axis(c.x);
    request.set_y_axis(c.y);
    for (const auto& [axis, value] : c.where) (*request.mutable_where())[axis] = value;
    absl::StatusOr<v1::Surface> want = BuildSurface(*all, request);
    v1::GetSurfaceResponse got;
    const absl::Status status = ReadSurface(*store, request, &got);
    ASSERT_EQ(want.status(), status) << request.ShortDebugString();
    if (status.ok()) {
      EXPECT_EQ(wire::DeterministicBytes(*want), wire::DeterministicBytes(got.surface()))
          << request.ShortDebugString();
      EXPECT_GT(want->series_size(), 0);
    }
  }
}

// A sweep made in pieces (CreateSweepFrom) is stored as the same sweep
// made whole: its points, jobs (of points_per_job across the pieces'
// edges), counts and axes; and a source that fails or hands points out of
// order, after pieces were written, leaves nothing at all.
TEST(SqliteStoreFileTest, SweepsMadeInPiecesAreStoredWholeOrNotAtAll) {
  TempDb db("pieces");
  std::unique_ptr<Store> store = OpenOrDie(db.path());
  ASSERT_NE(store, nullptr);
  NewSweep sweep = MakeSweep("whole", Keys(0, 11), 3);
  sweep.points[4].unreachable = "out of reach";
  ASSERT_TRUE(store->CreateSweep(sweep, kT0).ok());
  NewSweep header = sweep;
  header.name = "pieces";
  header.points.clear();
  const auto in_pieces = [&](size_t piece, std::optional<absl::Status> fail_after_two,
                             bool out_of_order) -> Store::PointSource {
    return [=](const Store::PointChunkSink& sink) -> absl::Status {
      int pieces = 0;
      for (size_t first = 0; first < sweep.points.size(); first += piece) {
        std::vector<engine::SweepPoint> chunk(
            sweep.points.begin() + static_cast<std::ptrdiff_t>(first),
            sweep.points.begin() +
                static_cast<std::ptrdiff_t>(std::min(sweep.points.size(), first + piece)));
        if (out_of_order && pieces == 2) std::swap(chunk.front().index, chunk.back().index);
        if (fail_after_two && pieces == 2) return *fail_after_two;
        if (absl::Status s = sink(chunk); !s.ok()) return s;
        ++pieces;
      }
      return absl::OkStatus();
    };
  };
  const auto rows = [&](const char* table) {
    return QueryIntOnFile(db.path(), absl::StrCat("SELECT count(*) FROM ", table).c_str());
  };
  const std::vector<std::string> tables = {"sweeps", "sweep_points", "jobs", "sweep_counts",
                                           "sweep_axes"};
  std::vector<int64_t> before;
  for (const std::string& t : tables) before.push_back(rows(t.c_str()));
  EXPECT_EQ(store
                ->CreateSweepFrom(header,
                                  in_pieces(2, absl::InvalidArgumentError("bad point"), false), kT0)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(store->CreateSweepFrom(header, in_pieces(2, std::nullopt, true), kT0).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(store
                ->CreateSweepFrom(
                    header, [](const Store::PointChunkSink&) { return absl::OkStatus(); }, kT0)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);  // no point at all
  for (size_t t = 0; t < tables.size(); ++t) {
    EXPECT_EQ(rows(tables[t].c_str()), before[t]) << tables[t];
  }

  absl::StatusOr<SweepInfo> made =
      store->CreateSweepFrom(header, in_pieces(4, std::nullopt, false), kT0);
  ASSERT_TRUE(made.ok()) << made.status();
  absl::StatusOr<SweepInfo> whole = store->GetSweep(1);
  ASSERT_TRUE(whole.ok());
  EXPECT_EQ(made->points_total, whole->points_total);
  EXPECT_EQ(made->points_unreachable, 1);
  EXPECT_EQ(made->jobs_total, whole->jobs_total);
  EXPECT_EQ(made->jobs_total, 4);  // 10 points to run, 3 a job
  // The same jobs, point for point: sweep 2's are leased after sweep 1's.
  std::vector<std::vector<int64_t>> jobs_of[3];
  while (true) {
    absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 16, 0, kT0, kTtl);
    ASSERT_TRUE(jobs.ok());
    if (jobs->empty()) break;
    for (const LeasedJob& job : *jobs) {
      std::vector<int64_t>& indexes = jobs_of[job.sweep_id].emplace_back();
      for (const PointRef& p : job.points) indexes.push_back(p.index);
    }
  }
  EXPECT_EQ(jobs_of[1], jobs_of[2]);
  EXPECT_EQ(jobs_of[2].size(), 4u);
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT count(*) FROM sweep_axes WHERE sweep_id = 2"),
            QueryIntOnFile(db.path(), "SELECT count(*) FROM sweep_axes WHERE sweep_id = 1"));
}

// A file of schema 7 opens migrated to 8: its sweeps have no points left
// to write, and read as before.
TEST(SqliteStoreFileTest, MigratesASchemaSevenFile) {
  TempDb db("migrate7");
  StoreAnOldSweep(db.path(), FullResult(3), FullResult(4));
  SweepInfo before;
  {
    std::unique_ptr<Store> store = OpenOrDie(db.path());
    ASSERT_NE(store, nullptr);
    before = *store->GetSweep(1);
  }
  DropSchemaEight(db.path());
  std::unique_ptr<Store> store = OpenOrDie(db.path());
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(QueryIntOnFile(db.path(), kSchemaVersion), 9);
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT points_to_write FROM sweeps WHERE id = 1"), 0);
  absl::StatusOr<SweepInfo> after = store->GetSweep(1);
  ASSERT_TRUE(after.ok()) << after.status();
  ExpectSameInfo(before, *after, "sweep 1");
  EXPECT_EQ(after->state, SweepState::kDone);
  absl::StatusOr<std::vector<SweepToWrite>> to_write = store->SweepsToWrite();
  ASSERT_TRUE(to_write.ok());
  EXPECT_TRUE(to_write->empty());
}

// The point id of each of a sweep's points, in index order.
std::vector<int64_t> PointIds(const std::string& path, int64_t sweep_id) {
  std::vector<int64_t> ids;
  const int64_t points = QueryIntOnFile(
      path, absl::StrCat("SELECT count(*) FROM sweep_points WHERE sweep_id = ", sweep_id).c_str());
  for (int64_t idx = 0; idx < points; ++idx) {
    ids.push_back(QueryIntOnFile(path, absl::StrCat("SELECT point_id FROM sweep_points WHERE"
                                                    " sweep_id = ",
                                                    sweep_id, " AND idx = ", idx)
                                           .c_str()));
  }
  return ids;
}

// A file of schema 8 opens migrated to 9: each key takes a point id, in
// the order sweeps first held the keys, shared by every row of the key;
// the results, their joints and LYAPUNOV rows are the same bits under it;
// the next keys take the ids after those, and a key already held keeps
// its id (and its result).
TEST(SqliteStoreFileTest, MigratesASchemaEightFile) {
  TempDb db("migrate8");
  StoreAnOldSweep(db.path(), FullResult(3), FullResult(4));
  SweepInfo before_one, before_two;
  std::vector<StoredPoint> points_one, points_two;
  {
    std::unique_ptr<Store> store = OpenOrDie(db.path());
    ASSERT_NE(store, nullptr);
    // Key(1) again, cached, and a key not run yet.
    ASSERT_TRUE(store->CreateSweep(MakeSweep("later", {Key(2), Key(1)}, 2), kT0 + 2).ok());
    before_one = *store->GetSweep(1);
    before_two = *store->GetSweep(2);
    points_one = *store->GetSweepPoints(1, true);
    points_two = *store->GetSweepPoints(2, true);
  }
  DropSchemaNine(db.path());
  ASSERT_EQ(QueryIntOnFile(db.path(), kSchemaVersion), 8);
  ASSERT_EQ(QueryIntOnFile(db.path(), "SELECT count(*) FROM result_lyapunov"), 2);

  StoreOptions options;
  std::vector<std::pair<int64_t, int64_t>> told;  // on_migrate's
  options.on_migrate = [&](int64_t from, int64_t to) { told.push_back({from, to}); };
  std::unique_ptr<Store> store = OpenOrDie(db.path(), options);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(told, (std::vector<std::pair<int64_t, int64_t>>{{8, 9}}));
  EXPECT_EQ(QueryIntOnFile(db.path(), kSchemaVersion), 9);
  EXPECT_EQ(PointIds(db.path(), 1), (std::vector<int64_t>{1, 2}));
  EXPECT_EQ(PointIds(db.path(), 2), (std::vector<int64_t>{3, 2}));
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT value FROM counters WHERE name = 'point_ids'"), 3);
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT point_id FROM results WHERE point_key = 'key-1'"), 2);
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT count(*) FROM result_joints WHERE point_id = 2"), 3);
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT count(*) FROM result_lyapunov"), 2);
  ExpectSameInfo(before_one, *store->GetSweep(1), "sweep 1");
  ExpectSameInfo(before_two, *store->GetSweep(2), "sweep 2");
  for (const auto& [sweep_id, want] : {std::pair{1, &points_one}, std::pair{2, &points_two}}) {
    absl::StatusOr<std::vector<StoredPoint>> got = store->GetSweepPoints(sweep_id, true);
    ASSERT_TRUE(got.ok()) << got.status();
    ASSERT_EQ(got->size(), want->size());
    for (size_t i = 0; i < got->size(); ++i) {
      EXPECT_EQ((*got)[i].ref.key, (*want)[i].ref.key);
      ASSERT_EQ((*got)[i].result.has_value(), (*want)[i].result.has_value()) << i;
      if ((*got)[i].result) ExpectSameBits(*(*want)[i].result, *(*got)[i].result);
    }
  }

  // Key(2)'s job runs as before the migration; new keys go on from id 4.
  absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 1, 0, kT0 + 3, kTtl);
  ASSERT_TRUE(jobs.ok() && jobs->size() == 1u);
  ASSERT_TRUE(store
                  ->CompleteJob((*jobs)[0].job_id, (*jobs)[0].lease_token, "w",
                                {{Key(2), FullResult(5)}}, kT0 + 4)
                  .ok());
  ExpectSameBits(FullResult(5), *(*store->GetSweepPoints(2, true))[0].result);
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT point_id FROM results WHERE point_key = 'key-2'"), 3);
  absl::StatusOr<SweepInfo> third =
      store->CreateSweep(MakeSweep("third", {Key(3), Key(0)}, 2), kT0 + 5);
  ASSERT_TRUE(third.ok()) << third.status();
  EXPECT_EQ(third->points_cached, 1);
  EXPECT_EQ(PointIds(db.path(), third->id), (std::vector<int64_t>{4, 1}));
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT value FROM counters WHERE name = 'point_ids'"), 4);
}

// A key takes a point id when a sweep first holds it, in index order, and
// every later row of it (in the same sweep, a later sweep, or a later
// piece) takes the same: the id its result is stored under.
TEST(SqliteStoreFileTest, AKeyKeepsOnePointIdInEverySweep) {
  TempDb db("point_ids");
  StoreOptions options;
  bool told = false;  // a new file is no migration to tell of
  options.on_migrate = [&](int64_t, int64_t) { told = true; };
  std::unique_ptr<Store> store = OpenOrDie(db.path(), options);
  ASSERT_NE(store, nullptr);
  EXPECT_FALSE(told);
  absl::StatusOr<SweepInfo> a =
      store->CreateSweep(MakeSweep("a", {Key(0), Key(1), Key(0), Key(2)}, 4), kT0);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(PointIds(db.path(), a->id), (std::vector<int64_t>{1, 2, 1, 3}));
  absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 1, 0, kT0, kTtl);
  ASSERT_TRUE(jobs.ok() && jobs->size() == 1u);
  ASSERT_TRUE(
      store
          ->CompleteJob(
              (*jobs)[0].job_id, (*jobs)[0].lease_token, "w",
              {{Key(0), SimpleResult(1)}, {Key(1), SimpleResult(2)}, {Key(2), SimpleResult(3)}},
              kT0 + 1)
          .ok());
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT point_id FROM results WHERE point_key = 'key-2'"), 3);
  // A later sweep written in pieces: held keys keep their ids, new ones
  // go on from the last.
  NewSweep later = MakeSweep("b", {Key(3), Key(2), Key(4), Key(0)}, 1);
  NewSweep header = later;
  header.points.clear();
  header.points_to_write = 4;
  absl::StatusOr<SweepInfo> b = store->CreateSweep(header, kT0 + 2);
  ASSERT_TRUE(b.ok()) << b.status();
  for (size_t i = 0; i < later.points.size(); ++i) {
    absl::StatusOr<int64_t> written = store->AppendPoints(b->id, {later.points[i]}, kT0 + 2);
    ASSERT_TRUE(written.ok()) << written.status();
    ASSERT_EQ(*written, 1);
  }
  EXPECT_EQ(PointIds(db.path(), b->id), (std::vector<int64_t>{4, 3, 5, 1}));
  EXPECT_EQ(store->GetSweep(b->id)->points_cached, 2);
  ExpectSameBits(SimpleResult(3), *(*store->GetSweepPoints(b->id, true))[1].result);
  EXPECT_EQ(QueryIntOnFile(db.path(), "SELECT value FROM counters WHERE name = 'point_ids'"), 5);
}

// The rows of a sweep's points and jobs, relative to its first job: what a
// sweep written in pieces must share with the same sweep written at once.
std::vector<std::string> PointAndJobRows(const std::string& path, int64_t sweep_id) {
  sqlite3* raw = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &raw), SQLITE_OK);
  std::vector<std::string> rows;
  const std::string sql = absl::StrCat(
      "SELECT 'point', sp.idx, sp.point_key || ' ' || sp.point_id, sp.cached, sp.unreachable,"
      " sp.job_id - (SELECT min(id) FROM jobs WHERE sweep_id = ",
      sweep_id,
      ")"
      " FROM sweep_points sp WHERE sp.sweep_id = ",
      sweep_id,
      " UNION ALL SELECT 'job', j.first_idx, j.last_idx, j.state, '',"
      " j.id - (SELECT min(id) FROM jobs WHERE sweep_id = ",
      sweep_id,
      ")"
      " FROM jobs j WHERE j.sweep_id = ",
      sweep_id, " ORDER BY 1, 2");
  sqlite3_stmt* stmt = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(raw, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK)
      << sqlite3_errmsg(raw);
  while (sqlite3_step(stmt) == SQLITE_ROW) {
    std::string row;
    for (int c = 0; c < 6; ++c) {
      const unsigned char* text = sqlite3_column_text(stmt, c);
      absl::StrAppend(&row, text ? reinterpret_cast<const char*>(text) : "NULL", "|");
    }
    rows.push_back(row);
  }
  sqlite3_finalize(stmt);
  sqlite3_close(raw);
  return rows;
}

// A sweep created without its points and written a piece at a time
// (AppendPoints) ends with the rows, jobs and counts of the same sweep
// written at once, whatever the pieces: each piece stops at the end of
// its last whole job, so that no job is cut (a piece that ends none
// writes nothing, and is given again with more points). Until its last point is
// written it counts every point in its total and is not done, whatever
// its jobs. Pieces out of turn, or more than are left, are refused, as is
// adding points (an extension) meanwhile; a cancelled sweep takes no more.
TEST(SqliteStoreFileTest, ASweepWrittenInPiecesIsTheSweepWrittenAtOnce) {
  TempDb db("append");
  StoreOptions options;
  options.max_attempts = 1;
  std::unique_ptr<Store> store = OpenOrDie(db.path(), options);
  ASSERT_NE(store, nullptr);
  // Results stored before: key-6 and key-7 OK (cached), key-15 FAILED (run again).
  {
    NewSweep seed = MakeSweep("seed", {Key(6), Key(7), Key(15)}, 2);
    ASSERT_TRUE(store->CreateSweep(seed, kT0).ok());
    absl::StatusOr<std::vector<LeasedJob>> jobs = store->LeaseJobs("w", 2, 0, kT0, kTtl);
    ASSERT_TRUE(jobs.ok() && jobs->size() == 2u);
    ASSERT_TRUE(store->CompleteJob((*jobs)[0].job_id, (*jobs)[0].lease_token, "w",
                                   ResultsFor((*jobs)[0]), kT0)
                    .ok());
    ASSERT_TRUE(
        store->FailJob((*jobs)[1].job_id, (*jobs)[1].lease_token, "w", "boom", false, kT0).ok());
  }
  NewSweep whole = MakeSweep("sweep", Keys(0, 23), 3);
  whole.points[4].unreachable = "out of reach";
  whole.points[11].unreachable = "out of reach";
  absl::StatusOr<SweepInfo> at_once = store->CreateSweep(whole, kT0);
  ASSERT_TRUE(at_once.ok()) << at_once.status();
  ASSERT_EQ(at_once->points_cached, 2);

  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(db.path().c_str(), &raw), SQLITE_OK);
  int64_t sweep_id = 2;
  for (const std::vector<size_t>& pieces :
       {std::vector<size_t>{23}, {1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1},
        {5, 7, 2, 9, 8}, {4, 30}}) {
    NewSweep header = whole;
    header.name = "pieces";
    header.points.clear();
    header.points_to_write = 23;
    absl::StatusOr<SweepInfo> created = store->CreateSweep(header, kT0);
    ASSERT_TRUE(created.ok()) << created.status();
    sweep_id = created->id;
    EXPECT_EQ(created->points_total, 23);
    EXPECT_EQ(created->points_to_write, 23);
    EXPECT_EQ(created->jobs_total, 0);
    EXPECT_EQ(created->state, SweepState::kPending);
    size_t next_piece = 0;
    size_t grown = 0;  // the points of a piece that ended no job, given again with more
    while (true) {
      absl::StatusOr<int64_t> next = store->NextPointIndex(sweep_id);
      ASSERT_TRUE(next.ok());
      if (*next == 23) break;
      const size_t want = grown > 0 ? grown : pieces[std::min(next_piece++, pieces.size() - 1)];
      std::vector<engine::SweepPoint> piece(
          whole.points.begin() + *next,
          whole.points.begin() + std::min<int64_t>(23, *next + static_cast<int64_t>(want)));
      absl::StatusOr<int64_t> written = store->AppendPoints(sweep_id, piece, kT0 + 1);
      ASSERT_TRUE(written.ok()) << written.status();
      EXPECT_LE(*written, static_cast<int64_t>(piece.size()));
      if (*written == 0) {
        // The piece ends inside the job it starts: nothing written.
        EXPECT_LT(*next + static_cast<int64_t>(piece.size()), 23);
        EXPECT_EQ(store->GetSweep(sweep_id)->points_to_write, 23 - *next);
        grown = 2 * want;
        continue;
      }
      grown = 0;
      absl::StatusOr<SweepInfo> info = store->GetSweep(sweep_id);
      ASSERT_TRUE(info.ok());
      EXPECT_EQ(info->points_total, 23);
      EXPECT_EQ(info->points_to_write, 23 - (*next + *written));
      absl::StatusOr<SweepInfo> recount = RecountSweep(raw, sweep_id);
      ASSERT_TRUE(recount.ok());
      ExpectSameInfo(*recount, *info, absl::StrCat("recount after a piece to ", *next + *written));
      if (info->points_to_write > 0) {
        EXPECT_NE(info->state, SweepState::kDone);
        absl::StatusOr<std::vector<SweepToWrite>> to_write = store->SweepsToWrite();
        ASSERT_TRUE(to_write.ok());
        ASSERT_EQ(to_write->size(), 1u);
        EXPECT_EQ((*to_write)[0].sweep_id, sweep_id);
        EXPECT_EQ((*to_write)[0].points, info->points_to_write);
      }
    }
    EXPECT_EQ(PointAndJobRows(db.path(), sweep_id), PointAndJobRows(db.path(), 2))
        << "pieces of " << pieces[0] << ", " << (pieces.size() > 1 ? pieces[1] : 0) << "...";
    absl::StatusOr<SweepInfo> done = store->GetSweep(sweep_id);
    ASSERT_TRUE(done.ok());
    EXPECT_EQ(done->points_to_write, 0);
    EXPECT_EQ(done->jobs_total, at_once->jobs_total);
    EXPECT_EQ(done->points_cached, at_once->points_cached);
    EXPECT_EQ(done->points_unreachable, 2);
    EXPECT_EQ(QueryIntOnFile(db.path(),
                             absl::StrCat("SELECT count(*) FROM sweep_axes WHERE sweep_id = ",
                                          sweep_id)
                                 .c_str()),
              QueryIntOnFile(db.path(), "SELECT count(*) FROM sweep_axes WHERE sweep_id = 2"));
    absl::StatusOr<std::vector<SweepToWrite>> to_write = store->SweepsToWrite();
    ASSERT_TRUE(to_write.ok());
    EXPECT_TRUE(to_write->empty());
  }
  sqlite3_close(raw);

  // Refusals, on a sweep with points left: each leaves it as it was.
  NewSweep header = whole;
  header.points.clear();
  header.points_to_write = 23;
  absl::StatusOr<SweepInfo> created = store->CreateSweep(header, kT0);
  ASSERT_TRUE(created.ok());
  const int64_t id = created->id;
  const auto points = [&](int64_t first, int64_t count) {
    return std::vector<engine::SweepPoint>(whole.points.begin() + first,
                                           whole.points.begin() + first + count);
  };
  EXPECT_EQ(store->AppendPoints(id, points(1, 3), kT0).status().code(),
            absl::StatusCode::kFailedPrecondition);  // not the next point
  std::vector<engine::SweepPoint> gap = points(0, 3);
  gap[2].index = 5;
  EXPECT_EQ(store->AppendPoints(id, gap, kT0).status().code(), absl::StatusCode::kInvalidArgument);
  std::vector<engine::SweepPoint> too_many = points(0, 23);
  too_many.push_back(MakePoint(23, Key(99)));
  EXPECT_EQ(store->AppendPoints(id, too_many, kT0).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(store->AppendPoints(id, {}, kT0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(store->AppendPoints(99, points(0, 3), kT0).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(*store->AppendPoints(id, points(0, 2), kT0), 0);  // inside job 1
  EXPECT_EQ(*store->AppendPoints(id, points(0, 7), kT0), 3);  // to the end of job 1
  EXPECT_EQ(*store->AppendPoints(id, points(3, 8), kT0), 6);  // job 2 (3, 5, 8), then 9 and 10
  absl::StatusOr<SweepInfo> adding = store->AddPoints(id, {MakePoint(30, Key(30))}, kT0);
  EXPECT_EQ(adding.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(adding.status().message().find("still being stored"), std::string::npos)
      << adding.status();
  EXPECT_EQ(store->GetSweep(id)->points_to_write, 14);
  NewSweep both = whole;
  both.points_to_write = 23;
  EXPECT_EQ(store->CreateSweep(both, kT0).status().code(), absl::StatusCode::kInvalidArgument);
  // Cancelled: no more points, and not among those to write.
  ASSERT_TRUE(store->CancelSweep(id, kT0).ok());
  EXPECT_EQ(store->AppendPoints(id, points(9, 3), kT0).status().code(),
            absl::StatusCode::kFailedPrecondition);
  absl::StatusOr<std::vector<SweepToWrite>> to_write = store->SweepsToWrite();
  ASSERT_TRUE(to_write.ok());
  EXPECT_TRUE(to_write->empty());
  EXPECT_EQ(store->GetSweep(id)->state, SweepState::kCancelled);
}

}  // namespace
}  // namespace clpsweep::server
