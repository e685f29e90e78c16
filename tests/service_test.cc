// The sweep service as deployed: clpsweep-server and clpsweep-worker run as
// real processes on loopback, started, killed and restarted by the tests.
#include <arpa/inet.h>
#include <grpcpp/generic/generic_stub.h>
#include <netinet/in.h>
#include <sqlite3.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/connection.h"
#include "client/sweep_file.h"
#include "engine/fingerprint.h"
#include "engine/version.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "proto/convert.h"
#include "server/store.h"
#include "tests/process.h"

namespace clpsweep {
namespace {

using testing::Process;

constexpr char kClientToken[] = "client-token-0123456789abcdef";
constexpr char kWorkerToken[] = "worker-token-0123456789abcdef";

std::string SmallSweep(int cycles, int points_per_job = 2) {
  return absl::StrCat(R"({"name": "small", "robots": [{"joints": 3}, {"joints": 4}],
    "resolver": "CLP", "r": {"start": 0.5, "stop": 2.5, "step": 0.5}, "rho": {"values": [0.1]},
    "w0": {"values": [3.0]}, "dt": 0.001, "cycles": )",
                      cycles, R"(, "transient_cycles": 2, "analyses": ["DIMENSIONS", "SPECTRUM"],
    "points_per_job": )",
                      points_per_job, "}");
}

class ServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           absl::StrCat("clpsweep_service_",
                        ::testing::UnitTest::GetInstance()->current_test_info()->name(), "_",
                        getpid());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    db_ = (dir_ / "sweeps.db").string();
  }
  void TearDown() override {
    workers_.clear();
    server_ = Process();
    if (!HasFailure()) std::filesystem::remove_all(dir_);
  }

  std::map<std::string, std::string> Env() const {
    return {{"CLPSWEEP_CLIENT_TOKEN", kClientToken}, {"CLPSWEEP_WORKER_TOKEN", kWorkerToken}};
  }

  // Starts the coordinator (on `port`, or a free one) and returns its port.
  int StartServer(int port = 0, std::vector<std::string> extra = {}) {
    std::vector<std::string> argv = {CLPSWEEP_SERVER_BIN, "--listen",
                                     absl::StrCat("127.0.0.1:", port), "--db", db_};
    argv.insert(argv.end(), extra.begin(), extra.end());
    server_ = Process::Start(argv, Env(), (dir_ / "server.log").string());
    std::string line = server_.ReadLine(20);
    if (line.rfind("metrics ", 0) == 0) {  // with --metrics-listen
      metrics_port_ = std::stoi(line.substr(8));
      line = server_.ReadLine(20);
    }
    EXPECT_EQ(line.rfind("listening ", 0), 0u) << "server said: '" << line << "'";
    port_ = line.size() > 10 ? std::stoi(line.substr(10)) : 0;
    connection_.reset();
    return port_;
  }

  Process& StartWorker(int threads = 1, std::vector<std::string> extra = {}) {
    std::vector<std::string> argv = {CLPSWEEP_WORKER_BIN, "--coordinator",
                                     absl::StrCat("127.0.0.1:", port_), "--threads",
                                     absl::StrCat(threads)};
    argv.insert(argv.end(), extra.begin(), extra.end());
    workers_.push_back(std::make_unique<Process>(Process::Start(
        argv, Env(), (dir_ / absl::StrCat("worker", workers_.size(), ".log")).string())));
    return *workers_.back();
  }

  client::Connection& Client(const std::string& token = kClientToken) {
    if (!connection_ || token != kClientToken) {
      client::ConnectionOptions options;
      options.server = absl::StrCat("127.0.0.1:", port_);
      options.token = token;
      options.timeout_s = 10;
      auto c = client::Connection::Open(options);
      EXPECT_TRUE(c.ok());
      if (token != kClientToken) {
        other_ = *std::move(c);
        return *other_;
      }
      connection_ = *std::move(c);
    }
    return *connection_;
  }

  int64_t Submit(const std::string& json) {
    absl::StatusOr<v1::SweepSpec> spec = client::ParseSweepJson(json);
    EXPECT_TRUE(spec.ok()) << spec.status();
    v1::SubmitSweepRequest request;
    *request.mutable_spec() = *spec;
    v1::SubmitSweepResponse response;
    grpc::Status status = Client().stub().SubmitSweep(Client().Context().get(), request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return response.sweep_id();
  }

  v1::SweepStatus Status(int64_t id) {
    v1::GetSweepRequest request;
    request.set_sweep_id(id);
    v1::GetSweepResponse response;
    grpc::Status status = Client().stub().GetSweep(Client().Context().get(), request, &response);
    EXPECT_TRUE(status.ok()) << status.error_message();
    return response.status();
  }

  // Polls until `done(status)` or the timeout.
  template <typename Pred>
  v1::SweepStatus WaitUntil(int64_t id, Pred done, double timeout_s) {
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));
    v1::SweepStatus s;
    while (std::chrono::steady_clock::now() < deadline) {
      s = Status(id);
      if (done(s)) return s;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ADD_FAILURE() << "timed out; last state " << v1::SweepState_Name(s.state()) << " "
                  << s.points_done() << "/" << s.points_total();
    return s;
  }

  v1::SweepStatus WaitDone(int64_t id, double timeout_s = 120) {
    return WaitUntil(
        id,
        [](const v1::SweepStatus& s) {
          return s.state() == v1::SWEEP_STATE_DONE || s.state() == v1::SWEEP_STATE_FAILED ||
                 s.state() == v1::SWEEP_STATE_CANCELLED;
        },
        timeout_s);
  }

  std::vector<v1::ExportSweepResponse> Export(int64_t id) {
    v1::ExportSweepRequest request;
    request.set_sweep_id(id);
    auto context = Client().Context(true);
    auto reader = Client().stub().ExportSweep(context.get(), request);
    std::vector<v1::ExportSweepResponse> points;
    v1::ExportSweepResponse response;
    while (reader->Read(&response)) points.push_back(response);
    EXPECT_TRUE(reader->Finish().ok());
    return points;
  }

  // Rows of one table of the coordinator's database, read directly.
  int64_t CountRows(const std::string& sql) {
    sqlite3* db = nullptr;
    EXPECT_EQ(sqlite3_open_v2(db_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
    sqlite3_stmt* stmt = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK)
        << sqlite3_errmsg(db);
    int64_t n = -1;
    if (sqlite3_step(stmt) == SQLITE_ROW) n = sqlite3_column_int64(stmt, 0);
    sqlite3_finalize(stmt);
    sqlite3_close(db);
    return n;
  }

  // Every point of the sweep has exactly one stored result, and no result
  // is stored twice.
  void ExpectEveryPointOnce(int64_t id, int64_t points) {
    EXPECT_EQ(CountRows(absl::StrCat("SELECT count(*) FROM sweep_points WHERE sweep_id = ", id)),
              points);
    EXPECT_EQ(CountRows(absl::StrCat("SELECT count(*) FROM sweep_points s JOIN results r ON "
                                     "r.point_id = s.point_id WHERE s.sweep_id = ",
                                     id)),
              points);
    EXPECT_EQ(CountRows("SELECT count(*) FROM results"),
              CountRows("SELECT count(DISTINCT point_key) FROM results"));
  }

  std::filesystem::path dir_;
  std::string db_;
  Process server_;
  int port_ = 0;
  int metrics_port_ = 0;
  std::vector<std::unique_ptr<Process>> workers_;
  std::unique_ptr<client::Connection> connection_, other_;
};

TEST_F(ServiceTest, TwoWorkersCompleteAndMatchTheEngineBitForBit) {
  StartServer();
  StartWorker(1);
  StartWorker(1);
  const int64_t id = Submit(SmallSweep(20));
  const v1::SweepStatus done = WaitDone(id);
  EXPECT_EQ(done.state(), v1::SWEEP_STATE_DONE);
  EXPECT_EQ(done.points_total(), 10);
  EXPECT_EQ(done.points_done(), 10);
  const std::vector<v1::ExportSweepResponse> points = Export(id);
  ASSERT_EQ(points.size(), 10u);
  const v1::SweepSpec spec = *client::ParseSweepJson(SmallSweep(20));
  for (const v1::ExportSweepResponse& p : points) {
    absl::StatusOr<engine::PointSpec> point = wire::PointSpecFromProto(spec, p.coordinates());
    ASSERT_TRUE(point.ok());
    absl::StatusOr<engine::PointResult> stored = wire::PointResultFromProto(p.result());
    ASSERT_TRUE(stored.ok()) << stored.status();
    EXPECT_EQ(engine::Fingerprint(*stored), engine::Fingerprint(engine::RunPoint(*point)))
        << "point " << p.coordinates().index();
  }
  // The surface is the engine's numbers too.
  v1::GetSurfaceRequest request;
  request.set_sweep_id(id);
  request.set_metric("dim_c");
  request.set_x_axis("r");
  v1::GetSurfaceResponse surface;
  ASSERT_TRUE(Client().stub().GetSurface(Client().Context().get(), request, &surface).ok());
  ASSERT_EQ(surface.surface().series_size(), 2);  // one per robot
  for (const v1::Series& series : surface.surface().series()) {
    ASSERT_EQ(series.x_size(), 5);
    for (int i = 0; i < 5; ++i) {
      EXPECT_TRUE(series.done(i));
      const int joints = std::stoi(series.labels().at("robot").substr(0, 1));
      const v1::ExportSweepResponse& p = points[(joints - 3) * 5 + i];
      EXPECT_EQ(series.values(i), p.result().joints(0).dim_c());
    }
  }
  ExpectEveryPointOnce(id, 10);
}

TEST_F(ServiceTest, KilledWorkerLosesNothing) {
  StartServer(0, {"--lease-ttl", "1.5"});
  Process& doomed = StartWorker(1);
  const int64_t id = Submit(SmallSweep(150, 1));
  // Kill it in the middle of a job: after the first result, while it holds
  // the next lease.
  WaitUntil(
      id, [](const v1::SweepStatus& s) { return s.points_done() >= 1; }, 60);
  doomed.Signal(SIGKILL);
  doomed.Wait();
  const int64_t done_at_kill = Status(id).points_done();
  EXPECT_LT(done_at_kill, 10);
  StartWorker(2);
  const v1::SweepStatus done = WaitDone(id);
  EXPECT_EQ(done.state(), v1::SWEEP_STATE_DONE);
  EXPECT_EQ(done.points_done(), 10);
  EXPECT_EQ(done.points_failed(), 0);
  ExpectEveryPointOnce(id, 10);
}

TEST_F(ServiceTest, CoordinatorKilledAndRestartedLosesAndDuplicatesNothing) {
  const int port = StartServer(0, {"--lease-ttl", "2"});
  StartWorker(2);
  const int64_t id = Submit(SmallSweep(150, 1));
  WaitUntil(
      id, [](const v1::SweepStatus& s) { return s.points_done() >= 2; }, 60);
  server_.Signal(SIGKILL);
  server_.Wait();
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  StartServer(port, {"--lease-ttl", "2"});  // same file, same port: the worker reconnects
  const v1::SweepStatus done = WaitDone(id);
  EXPECT_EQ(done.state(), v1::SWEEP_STATE_DONE);
  EXPECT_EQ(done.points_done(), 10);
  ExpectEveryPointOnce(id, 10);
}

TEST_F(ServiceTest, ResultFromAnExpiredLeaseIsRefusedAcrossARestart) {
  const int port = StartServer(0, {"--lease-ttl", "1"});
  const int64_t id = Submit(SmallSweep(5, 10));  // one job of 10 points
  // A hand-driven worker takes the lease...
  auto channel =
      grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials());
  auto workers = v1::WorkerService::NewStub(channel);
  auto context = [] {
    auto c = std::make_unique<grpc::ClientContext>();
    c->AddMetadata("authorization", absl::StrCat("Bearer ", kWorkerToken));
    return c;
  };
  v1::LeaseJobsRequest lease;
  lease.set_worker_id("slow");
  lease.set_engine_version(std::string(engine::EngineVersion()));
  lease.set_max_jobs(1);
  v1::LeaseJobsResponse leased;
  ASSERT_TRUE(workers->LeaseJobs(context().get(), lease, &leased).ok());
  ASSERT_EQ(leased.jobs_size(), 1);
  const v1::Job old_job = leased.jobs(0);
  // ...the coordinator dies and comes back, the lease expires, a real worker
  // takes the job again and finishes the sweep.
  server_.Signal(SIGKILL);
  server_.Wait();
  StartServer(port, {"--lease-ttl", "1"});
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  StartWorker(2);
  EXPECT_EQ(WaitDone(id).state(), v1::SWEEP_STATE_DONE);
  // The late answer under the old lease is refused and changes nothing.
  v1::CompleteJobRequest late;
  late.set_worker_id("slow");
  late.set_job_id(old_job.job_id());
  late.set_lease_token(old_job.lease_token());
  late.set_engine_version(std::string(engine::EngineVersion()));
  for (const v1::PointJob& p : old_job.points()) {
    v1::PointResult* r = late.add_results();
    r->set_key(p.key());
    r->set_status(v1::POINT_STATUS_FAILED);
    r->set_error("late");
  }
  auto channel2 =
      grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials());
  auto workers2 = v1::WorkerService::NewStub(channel2);
  v1::CompleteJobResponse ignored;
  const grpc::Status refused = workers2->CompleteJob(context().get(), late, &ignored);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << refused.error_message();
  EXPECT_EQ(Status(id).points_failed(), 0);
  ExpectEveryPointOnce(id, 10);
}

// CompleteJobs over gRPC: each job answered as its own CompleteJob, in its
// place (stored; a stale lease refused; a stray key refused), the call
// itself OK; a call of no jobs, or without the worker token, refused whole.
TEST_F(ServiceTest, CompleteJobsAnswersEachJobInItsPlace) {
  const int port = StartServer();
  const int64_t id = Submit(SmallSweep(5, 2));  // 10 points, 5 jobs of 2
  auto workers = v1::WorkerService::NewStub(
      grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials()));
  auto context = [](bool token = true) {
    auto c = std::make_unique<grpc::ClientContext>();
    if (token) c->AddMetadata("authorization", absl::StrCat("Bearer ", kWorkerToken));
    return c;
  };
  v1::LeaseJobsRequest lease;
  lease.set_worker_id("hand");
  lease.set_engine_version(std::string(engine::EngineVersion()));
  lease.set_max_jobs(3);
  v1::LeaseJobsResponse leased;
  ASSERT_TRUE(workers->LeaseJobs(context().get(), lease, &leased).ok());
  ASSERT_EQ(leased.jobs_size(), 3);
  v1::CompleteJobsRequest request;
  for (const v1::Job& job : leased.jobs()) {
    v1::CompleteJobRequest* done = request.add_jobs();
    done->set_worker_id("hand");
    done->set_job_id(job.job_id());
    done->set_lease_token(job.lease_token());
    done->set_engine_version(std::string(engine::EngineVersion()));
    for (const v1::PointJob& p : job.points()) {
      v1::PointResult* r = done->add_results();
      r->set_key(p.key());
      r->set_engine_version(std::string(engine::EngineVersion()));
      r->set_status(v1::POINT_STATUS_FAILED);
      r->set_error("by hand");
    }
  }
  request.mutable_jobs(1)->set_lease_token(leased.jobs(1).lease_token() + 100);
  request.mutable_jobs(2)->mutable_results(0)->set_key(std::string(64, 'a'));
  v1::CompleteJobsResponse response;
  const grpc::Status call = workers->CompleteJobs(context().get(), request, &response);
  ASSERT_TRUE(call.ok()) << call.error_message();
  ASSERT_EQ(response.outcomes_size(), 3);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(response.outcomes(i).job_id(), leased.jobs(i).job_id());
  EXPECT_EQ(response.outcomes(0).code(), 0) << response.outcomes(0).message();
  EXPECT_EQ(response.outcomes(1).code(), static_cast<int>(grpc::StatusCode::FAILED_PRECONDITION));
  EXPECT_NE(response.outcomes(1).message().find("not current"), std::string::npos)
      << response.outcomes(1).message();
  EXPECT_EQ(response.outcomes(2).code(), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_NE(response.outcomes(2).message().find("not one of the job's"), std::string::npos)
      << response.outcomes(2).message();
  const v1::SweepStatus status = Status(id);
  EXPECT_EQ(status.points_done(), 2);  // job 0's points, FAILED by hand
  EXPECT_EQ(CountRows("SELECT count(*) FROM results"), 2);

  v1::CompleteJobsResponse none;
  EXPECT_EQ(workers->CompleteJobs(context().get(), v1::CompleteJobsRequest(), &none).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(workers->CompleteJobs(context(false).get(), request, &none).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
}

TEST_F(ServiceTest, SameSweepAgainIsServedFromTheCache) {
  StartServer();
  StartWorker(2);
  const int64_t first = Submit(SmallSweep(10));
  ASSERT_EQ(WaitDone(first).state(), v1::SWEEP_STATE_DONE);
  const int64_t jobs_before = CountRows("SELECT count(*) FROM jobs");
  const int64_t second = Submit(SmallSweep(10));
  const v1::SweepStatus status = Status(second);
  EXPECT_EQ(status.state(), v1::SWEEP_STATE_DONE);
  EXPECT_EQ(status.points_cached(), 10);
  EXPECT_EQ(status.points_done(), 10);
  EXPECT_EQ(status.jobs_total(), 0);
  EXPECT_EQ(CountRows("SELECT count(*) FROM jobs"), jobs_before);  // no job run
  EXPECT_EQ(CountRows("SELECT count(*) FROM results"), 10);
}

// A sweep of more points than the coordinator writes at once is stored
// after its submission returns: the submission says how many points it
// has, the coordinator writes them and their jobs, and the worker runs
// them; every point ends with one result, and the status and the file
// have nothing left to write.
TEST_F(ServiceTest, ALargerSweepIsStoredAfterItsSubmissionReturns) {
  StartServer(0, {"--write-at-once", "4"});
  const int64_t id = Submit(SmallSweep(40, 3));
  EXPECT_EQ(Status(id).points_total(), 10);
  StartWorker(2);
  const v1::SweepStatus done = WaitDone(id);
  EXPECT_EQ(done.state(), v1::SWEEP_STATE_DONE);
  EXPECT_EQ(done.points_done(), 10);
  EXPECT_EQ(done.points_to_write(), 0);
  EXPECT_EQ(done.jobs_total(), 4);  // 3 a job, as written whole
  ExpectEveryPointOnce(id, 10);
  EXPECT_EQ(CountRows(absl::StrCat("SELECT points_to_write FROM sweeps WHERE id = ", id)), 0);
}

// kill -9 of the coordinator while it stores a sweep's points loses
// nothing: restarted on the same file, it goes on from the last piece
// committed, and the sweep ends with every point once, each in one job of
// the sweep's size, as if it had been written whole.
TEST_F(ServiceTest, ACoordinatorKilledWhileStoringASweepGoesOnWhereItStopped) {
  const int port = StartServer(0, {"--write-at-once", "4"});
  const int64_t id = Submit(R"({"name": "stored in pieces", "robots": [{"joints": 3}],
    "resolver": "CLP", "r": {"start": 0.5, "stop": 2.5, "count": 500},
    "rho": {"start": 0.01, "stop": 0.4, "count": 20}, "w0": {"start": 1, "stop": 10, "count": 10},
    "cycles": 20, "transient_cycles": 2, "points_per_job": 3})");
  ASSERT_EQ(Status(id).points_total(), 100000);
  const v1::SweepStatus midway = WaitUntil(
      id, [](const v1::SweepStatus& s) { return s.points_to_write() < s.points_total(); }, 60);
  server_.Signal(SIGKILL);
  server_.Wait();
  ASSERT_GT(midway.points_to_write(), 0) << "stored whole before the kill";
  StartServer(port, {"--write-at-once", "4"});
  const v1::SweepStatus stored = WaitUntil(
      id, [](const v1::SweepStatus& s) { return s.points_to_write() == 0; }, 120);
  EXPECT_EQ(stored.points_total(), 100000);
  EXPECT_EQ(stored.jobs_total(), 33334);  // 3 a job, the last of 1
  const std::string sweep = absl::StrCat(" WHERE sweep_id = ", id);
  EXPECT_EQ(CountRows("SELECT count(*) FROM sweep_points" + sweep), 100000);
  EXPECT_EQ(CountRows("SELECT count(DISTINCT idx) FROM sweep_points" + sweep), 100000);
  EXPECT_EQ(CountRows("SELECT max(idx) FROM sweep_points" + sweep), 99999);
  EXPECT_EQ(CountRows("SELECT count(*) FROM sweep_points" + sweep + " AND job_id IS NULL"), 0);
  EXPECT_EQ(CountRows("SELECT count(*) FROM jobs" + sweep), 33334);
  EXPECT_EQ(CountRows("SELECT count(*) FROM (SELECT job_id, count(*) AS n, min(idx) AS lo FROM"
                      " sweep_points" + sweep + " GROUP BY job_id HAVING n <> 3 AND lo <> 99999)"),
            0);
  EXPECT_EQ(CountRows("SELECT count(*) FROM jobs j WHERE j.sweep_id = " + std::to_string(id) +
                      " AND j.first_idx <> 3 * (j.id - (SELECT min(id) FROM jobs))"),
            0);
}

TEST_F(ServiceTest, CancelStopsTheJobsAndTheWorkerMovesOn) {
  StartServer();
  StartWorker(1);
  const int64_t slow = Submit(SmallSweep(100, 1));
  WaitUntil(
      slow, [](const v1::SweepStatus& s) { return s.points_done() >= 1; }, 60);
  v1::CancelSweepRequest cancel;
  cancel.set_sweep_id(slow);
  v1::CancelSweepResponse cancelled;
  ASSERT_TRUE(Client().stub().CancelSweep(Client().Context().get(), cancel, &cancelled).ok());
  EXPECT_EQ(cancelled.status().state(), v1::SWEEP_STATE_CANCELLED);
  const int64_t next = Submit(SmallSweep(5));
  EXPECT_EQ(WaitDone(next, 60).state(), v1::SWEEP_STATE_DONE);
  const v1::SweepStatus after = Status(slow);
  EXPECT_EQ(after.state(), v1::SWEEP_STATE_CANCELLED);
  EXPECT_LT(after.points_done(), 10);
  EXPECT_EQ(CountRows(absl::StrCat("SELECT count(*) FROM jobs WHERE sweep_id = ", slow,
                                   " AND state IN ('QUEUED', 'LEASED')")),
            0);
}

TEST_F(ServiceTest, TokensAndRolesAreEnforced) {
  const int port = StartServer();
  v1::ListSweepsRequest list;
  v1::ListSweepsResponse listed;
  auto call = [&](const std::string& token) {
    auto channel =
        grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials());
    auto stub = v1::SweepService::NewStub(channel);
    grpc::ClientContext context;
    if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
    return stub->ListSweeps(&context, list, &listed).error_code();
  };
  EXPECT_EQ(call(""), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(call("not-the-token-at-all"), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(call(kWorkerToken), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(call(kClientToken), grpc::StatusCode::OK);

  auto lease = [&](const std::string& token) {
    auto channel =
        grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials());
    auto stub = v1::WorkerService::NewStub(channel);
    grpc::ClientContext context;
    if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
    v1::LeaseJobsRequest request;
    request.set_worker_id("w");
    request.set_engine_version(std::string(engine::EngineVersion()));
    v1::LeaseJobsResponse response;
    return stub->LeaseJobs(&context, request, &response).error_code();
  };
  EXPECT_EQ(lease(""), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(lease(kClientToken), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(lease(kWorkerToken), grpc::StatusCode::OK);

  // A worker of another engine version is refused.
  auto channel =
      grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials());
  auto stub = v1::WorkerService::NewStub(channel);
  grpc::ClientContext context;
  context.AddMetadata("authorization", absl::StrCat("Bearer ", kWorkerToken));
  v1::LeaseJobsRequest request;
  request.set_worker_id("old");
  request.set_engine_version("clpsweep-engine/0");
  v1::LeaseJobsResponse response;
  EXPECT_EQ(stub->LeaseJobs(&context, request, &response).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
}

TEST_F(ServiceTest, TlsWorksAndPlaintextIsRefused) {
  const std::string key = (dir_ / "key.pem").string(), cert = (dir_ / "cert.pem").string();
  const std::string command = absl::StrCat(
      "openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost -addext "
      "subjectAltName=DNS:localhost,IP:127.0.0.1 -keyout ",
      key, " -out ", cert, " 2>/dev/null");
  ASSERT_EQ(std::system(command.c_str()), 0);
  StartServer(0, {"--tls-cert", cert, "--tls-key", key});
  client::ConnectionOptions options;
  options.server = absl::StrCat("localhost:", port_);
  options.token = kClientToken;
  options.tls_ca_file = cert;
  options.timeout_s = 10;
  auto secure = client::Connection::Open(options);
  ASSERT_TRUE(secure.ok());
  v1::ListSweepsRequest list;
  v1::ListSweepsResponse listed;
  grpc::Status ok = (*secure)->stub().ListSweeps((*secure)->Context().get(), list, &listed);
  EXPECT_TRUE(ok.ok()) << ok.error_message();
  options.tls_ca_file.clear();
  options.timeout_s = 3;
  auto plain = client::Connection::Open(options);
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE((*plain)->stub().ListSweeps((*plain)->Context().get(), list, &listed).ok());
  // A TLS worker completes a sweep.
  StartWorker(2, {"--tls-ca", cert, "--tls-server-name", "localhost"});
  absl::StatusOr<v1::SweepSpec> spec = client::ParseSweepJson(SmallSweep(5));
  v1::SubmitSweepRequest submit;
  *submit.mutable_spec() = *spec;
  v1::SubmitSweepResponse submitted;
  ASSERT_TRUE((*secure)->stub().SubmitSweep((*secure)->Context().get(), submit, &submitted).ok());
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  v1::GetSweepResponse got;
  while (std::chrono::steady_clock::now() < deadline) {
    v1::GetSweepRequest get;
    get.set_sweep_id(submitted.sweep_id());
    ASSERT_TRUE((*secure)->stub().GetSweep((*secure)->Context().get(), get, &got).ok());
    if (got.status().state() == v1::SWEEP_STATE_DONE) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_EQ(got.status().state(), v1::SWEEP_STATE_DONE);
}

TEST_F(ServiceTest, WorkerStopsCleanlyOnSigterm) {
  StartServer();
  Process& worker = StartWorker(1, {"--grace", "30"});
  const int64_t id = Submit(SmallSweep(100, 1));
  WaitUntil(
      id, [](const v1::SweepStatus& s) { return s.points_done() >= 1; }, 60);
  worker.Signal(SIGTERM);
  EXPECT_EQ(worker.WaitFor(30), 0);  // finished its job in hand and left
  // Nothing is left leased: the job in hand was uploaded.
  EXPECT_EQ(CountRows(absl::StrCat("SELECT count(*) FROM jobs WHERE sweep_id = ", id,
                                   " AND state = 'LEASED'")),
            0);
}

// grpc.health.v1.Health/Check of the whole server (an empty request) on a
// loopback port: the status it answers (1 SERVING, 2 NOT_SERVING), or -1
// when the call fails. The response's status is field 1, a varint: the
// bytes 08 NN.
int HealthStatus(int port) {
  auto channel =
      grpc::CreateChannel(absl::StrCat("127.0.0.1:", port), grpc::InsecureChannelCredentials());
  grpc::GenericStub generic(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  grpc::Slice empty(std::string{});
  grpc::ByteBuffer request(&empty, 1), response;
  grpc::Status status;
  std::mutex mutex;
  std::condition_variable cv;
  bool done = false;
  generic.UnaryCall(&context, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request,
                    &response, [&](grpc::Status s) {
                      std::lock_guard<std::mutex> lock(mutex);
                      status = s;
                      done = true;
                      cv.notify_all();
                    });
  {
    std::unique_lock<std::mutex> lock(mutex);
    cv.wait(lock, [&] { return done; });
  }
  if (!status.ok()) return -1;
  std::vector<grpc::Slice> slices;
  if (!response.Dump(&slices).ok()) return -1;
  std::string bytes;
  for (const grpc::Slice& slice : slices) {
    bytes.append(reinterpret_cast<const char*>(slice.begin()), slice.size());
  }
  return bytes.size() == 2 && bytes[0] == '\x08' ? bytes[1] : -1;
}

TEST_F(ServiceTest, HealthServiceAnswersAndSigtermStopsGracefully) {
  const int port = StartServer();
  EXPECT_EQ(HealthStatus(port), 1);
  server_.Signal(SIGTERM);
  EXPECT_EQ(server_.WaitFor(15), 0);
}

// Runs the clpsweep client binary against the test's coordinator.
struct CliRun {
  int code = -1;
  std::string out, err;
};

CliRun Clpsweep(const std::vector<std::string>& args, const std::map<std::string, std::string>& env,
                const std::filesystem::path& dir) {
  std::vector<std::string> argv = {CLPSWEEP_CLIENT_BIN};
  argv.insert(argv.end(), args.begin(), args.end());
  const std::string err_path = (dir / "cli.err").string();
  std::filesystem::remove(err_path);
  Process p = Process::Start(argv, env, err_path);
  CliRun run;
  run.out = p.ReadAll(240);
  run.code = p.Wait();
  std::ifstream err(err_path);
  run.err.assign(std::istreambuf_iterator<char>(err), std::istreambuf_iterator<char>());
  return run;
}

TEST_F(ServiceTest, BadSpecsAreRefusedWithTheirReasonAndLeaveNothing) {
  StartServer();
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  const std::vector<std::pair<std::string, std::string>> cases = {
      {R"({"robots": [3], "r": [2.95], "rho": [0.1]})", "unreachable"},
      {R"({"robots": [3], "r": [1.0], "rho": [0.0]})", "rho"},
      {R"({"robots": [3], "r": [1.0], "rho": [-0.1]})", "rho"},
      {R"({"robots": [3], "r": {"values": []}, "rho": [0.1]})", "r"},
      {R"({"robots": [3], "r": {"start": 0.1, "stop": 2.0, "step": 1e-7}, "rho": [0.1]})", "limit"},
      {R"({"robots": [3], "r": [1.0], "rho": [0.1], "cylces": 5})", "cylces"},
      {R"({"robots": [3], "r": [NaN], "rho": [0.1]})", "JSON"},
      {R"({"robots": [3], "r": ["one"], "rho": [0.1]})", "r"},
      {R"({"robots": [3], "r": [1.0], "rho": [0.1], "cycles": "many"})", "cycles"},
      {R"({"robots": [1], "r": [1.0], "rho": [0.1]})", "joints"},
      // The transient and the protocols.
      {R"({"robots": [3], "r": [1.0], "rho": [0.1], "settle_tol": 0})",
       "the settle tolerance must be finite and > 0 rad, got 0"},
      {R"({"robots": [3], "r": [1.0], "rho": [0.1], "settle_tol": -1e-7})", "tolerance"},
      {R"({"robots": [3], "r": [1.0], "rho": [0.1], "max_transient_cycles": 2})",
       "the most transient cycles (2) must be at least the settle cycles (3)"},
      {R"({"robots": [3], "r": [1.0], "rho": [0.1], "transient": "settle",
           "transient_cycles": 10})",
       "transient_cycles applies to the fixed transient"},
      {R"({"robots": [3], "r": [1.0], "rho": [0.1], "options": {"estimator": "welch"}})",
       "unknown estimator \"welch\""},
      {R"({"robots": [3], "r": [1.0], "rho": [0.1], "options": {"dim_l_blocks": 1}})",
       "dim_L blocks must be in 2..1000"},
      {R"({"robots": [3], "r": [2.0], "rho": [0.1], "analyses": ["NOISE"],
           "options": {"w_min": 200}})",
       "w_min"},
      // LYAPUNOV: m <= 0, and a window too short for its re-orthonormalisations.
      {R"({"robots": [3], "r": [1.0], "rho": [0.1], "analyses": ["LYAPUNOV"],
           "options": {"lyapunov_every": 0}})",
       "the steps between re-orthonormalisations must be >= 1, got 0"},
      {R"({"robots": [3], "r": [1.0], "rho": [0.1], "cycles": 1, "analyses": ["LYAPUNOV"],
           "options": {"lyapunov_every": 300}})",
       "too short for one re-orthonormalisation every 300 steps in each of 10 blocks"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const std::string path = (dir_ / absl::StrCat("bad", i, ".json")).string();
    std::ofstream(path) << cases[i].first;
    const CliRun run = Clpsweep({"submit", path}, env, dir_);
    EXPECT_NE(run.code, 0) << cases[i].first;
    EXPECT_NE(run.err.find(cases[i].second), std::string::npos)
        << cases[i].first << " -> " << run.err;
  }
  EXPECT_EQ(CountRows("SELECT count(*) FROM sweeps"), 0);
  EXPECT_EQ(CountRows("SELECT count(*) FROM jobs"), 0);
  EXPECT_EQ(CountRows("SELECT count(*) FROM sweep_points"), 0);
}

// What a client's file parser would catch is refused by the coordinator as
// well, for a client that sends the message itself: unknown enum values,
// and options out of range, each with its reason and nothing stored.
TEST_F(ServiceTest, TheCoordinatorRefusesBadTransientsAndProtocolsOnTheWire) {
  StartServer();
  auto stub = v1::SweepService::NewStub(grpc::CreateChannel(
      absl::StrCat("127.0.0.1:", port_), grpc::InsecureChannelCredentials()));
  v1::SweepSpec good;
  good.add_robots()->set_joints(3);
  good.mutable_r()->add_values(1.0);
  good.mutable_rho()->add_values(0.1);
  std::vector<std::pair<v1::SweepSpec, std::string>> cases;
  v1::SweepSpec bad = good;
  bad.mutable_options()->set_estimator(static_cast<v1::ResponseEstimator>(9));
  cases.push_back({bad, "options.estimator: unknown value 9"});
  bad = good;
  bad.set_transient(static_cast<v1::TransientMode>(7));
  cases.push_back({bad, "transient: unknown mode 7"});
  bad = good;
  bad.set_settle_tol(0);
  cases.push_back({bad, "the settle tolerance must be finite and > 0 rad"});
  bad = good;
  bad.set_max_transient_cycles(1);
  cases.push_back({bad, "must be at least the settle cycles"});
  bad = good;
  bad.set_stall_cycles(0);
  cases.push_back({bad, "the stall cycles must be >= 1"});
  bad = good;
  bad.mutable_options()->set_dc_scale(static_cast<v1::DcScale>(5));
  cases.push_back({bad, "options.dc_scale: unknown value 5"});
  bad = good;
  bad.add_analyses(v1::ANALYSIS_LYAPUNOV);
  bad.mutable_options()->set_lyapunov_every(-3);
  cases.push_back({bad, "the steps between re-orthonormalisations must be >= 1, got -3"});
  bad = good;
  bad.add_analyses(v1::ANALYSIS_LYAPUNOV);
  bad.set_cycles(1);
  bad.mutable_options()->set_lyapunov_blocks(100);
  bad.mutable_options()->set_lyapunov_every(21);
  cases.push_back({bad, "is too short for one re-orthonormalisation every 21 steps"});
  for (const auto& [spec, reason] : cases) {
    grpc::ClientContext context;
    context.AddMetadata("authorization", absl::StrCat("Bearer ", kClientToken));
    v1::SubmitSweepRequest request;
    *request.mutable_spec() = spec;
    v1::SubmitSweepResponse response;
    const grpc::Status status = stub->SubmitSweep(&context, request, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << reason;
    EXPECT_NE(status.error_message().find(reason), std::string::npos)
        << reason << " -> " << status.error_message();
  }
  EXPECT_EQ(CountRows("SELECT count(*) FROM sweeps"), 0);
  EXPECT_EQ(CountRows("SELECT count(*) FROM sweep_points"), 0);
  EXPECT_EQ(CountRows("SELECT count(*) FROM jobs"), 0);
}

// The probe's 10 MB names: refused, and neither the log nor the database
// grows by what a client sent.
TEST_F(ServiceTest, LongTextFromAClientIsRefusedAndNeverLogged) {
  StartServer();
  absl::StatusOr<v1::SweepSpec> spec = client::ParseSweepJson(SmallSweep(5));
  ASSERT_TRUE(spec.ok()) << spec.status();
  spec->set_name(std::string(4 << 20, 'n') + "\nE forged log line");
  for (int i = 0; i < 3; ++i) {
    v1::SubmitSweepRequest request;
    *request.mutable_spec() = *spec;
    v1::SubmitSweepResponse response;
    grpc::Status status = Client().stub().SubmitSweep(Client().Context().get(), request, &response);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_LT(status.error_message().size(), 300u);
  }
  v1::GetSurfaceRequest surface;
  surface.set_sweep_id(1);
  surface.set_metric(std::string(4 << 20, 'm'));
  v1::GetSurfaceResponse surface_response;
  EXPECT_FALSE(
      Client().stub().GetSurface(Client().Context().get(), surface, &surface_response).ok());
  v1::ListSweepsResponse list;
  EXPECT_TRUE(
      Client().stub().ListSweeps(Client().Context().get(), v1::ListSweepsRequest(), &list).ok());
  EXPECT_EQ(list.sweeps_size(), 0);
  server_.Signal(SIGTERM);
  EXPECT_EQ(server_.WaitFor(20), 0);
  EXPECT_LT(std::filesystem::file_size(dir_ / "server.log"), 64u << 10);
  std::ifstream log(dir_ / "server.log");
  for (std::string line; std::getline(log, line);) {
    EXPECT_EQ(line.find("forged"), std::string::npos) << line.substr(0, 200);
  }
}

// What clpsweep-server says, and its exit code, when it refuses to start on db_.
std::pair<int, std::string> StartRefused(const std::string& db, const std::filesystem::path& dir,
                                         const std::map<std::string, std::string>& env,
                                         std::vector<std::string> extra = {}, double wait_s = 30) {
  std::vector<std::string> argv = {CLPSWEEP_SERVER_BIN, "--listen", "127.0.0.1:0", "--db", db};
  argv.insert(argv.end(), extra.begin(), extra.end());
  const std::string log = (dir / "refused.log").string();
  std::filesystem::remove(log);
  Process p = Process::Start(argv, env, log);
  const int code = p.WaitFor(wait_s);
  std::ifstream in(log);
  std::stringstream text;
  text << in.rdbuf();
  return {code, text.str()};
}

// The probe's corrupt files (a table dropped, 64 KiB of garbage midway) and
// a second coordinator on a file in use: each refused at start, saying why.
TEST_F(ServiceTest, RefusesACorruptOrSharedDatabaseAtStart) {
  StartServer();
  const int64_t id = Submit(SmallSweep(5));
  StartWorker(2);
  WaitDone(id);
  auto [code, said] = StartRefused(db_, dir_, Env());
  EXPECT_EQ(code, 1);
  EXPECT_NE(said.find("in use by another coordinator"), std::string::npos) << said;
  EXPECT_EQ(Status(id).state(), v1::SWEEP_STATE_DONE);  // the first one serves on
  workers_.clear();
  server_.Signal(SIGTERM);
  ASSERT_EQ(server_.WaitFor(20), 0);

  std::tie(code, said) = StartRefused(db_, dir_, Env(), {"--full-check"}, 3);
  EXPECT_EQ(code, -1) << said;  // a sound file: it started and serves
  const std::string copy = (dir_ / "copy.db").string();
  std::filesystem::copy_file(db_, copy);
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(copy.c_str(), &db), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(db, "DROP TABLE result_joints", nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(db);
  }
  std::tie(code, said) = StartRefused(copy, dir_, Env());
  EXPECT_EQ(code, 1);
  EXPECT_NE(said.find("is corrupt"), std::string::npos) << said;
  EXPECT_NE(said.find("result_joints is missing"), std::string::npos) << said;
}

// The probe's endless refusal: a job whose results the store cannot take
// (a fault injected on one key here) fails with the store's reason, runs
// again, and ends FAILED; the sweep finishes.
TEST_F(ServiceTest, AStoreErrorFailsTheJobInsteadOfLooping) {
  StartServer(0, {"--max-attempts", "2"});
  const int64_t id = Submit(SmallSweep(5));
  server_.Signal(SIGTERM);
  ASSERT_EQ(server_.WaitFor(20), 0);
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(db_.c_str(), &db), SQLITE_OK);
    const std::string trigger =
        "CREATE TRIGGER fault BEFORE INSERT ON result_joints WHEN NEW.point_id = (SELECT "
        "point_id FROM sweep_points WHERE idx = 0) BEGIN SELECT RAISE(ABORT, 'injected fault'); "
        "END";
    ASSERT_EQ(sqlite3_exec(db, trigger.c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
    sqlite3_close(db);
  }
  StartServer(0, {"--max-attempts", "2"});
  StartWorker(2);
  const v1::SweepStatus done = WaitDone(id, 60);
  EXPECT_EQ(done.state(), v1::SWEEP_STATE_DONE);
  EXPECT_EQ(done.points_failed(), 2);  // the two points of the job holding point 0
  v1::GetPointRequest request;
  request.set_sweep_id(id);
  request.set_index(0);
  v1::GetPointResponse point;
  ASSERT_TRUE(Client().stub().GetPoint(Client().Context().get(), request, &point).ok());
  EXPECT_EQ(point.result().status(), v1::POINT_STATUS_FAILED);
  EXPECT_NE(point.result().error().find("injected fault"), std::string::npos)
      << point.result().error();
}

// Resident memory of a process, bytes.
int64_t ResidentBytes(pid_t pid) {
  std::ifstream status(absl::StrCat("/proc/", pid, "/status"));
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6)) * 1024;
  }
  return -1;
}

// CPU time a process has used, seconds.
double CpuSeconds(pid_t pid) {
  std::ifstream stat(absl::StrCat("/proc/", pid, "/stat"));
  std::string text((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
  std::istringstream fields(text.substr(text.rfind(')') + 2));
  std::vector<std::string> f{std::istream_iterator<std::string>(fields), {}};
  return (std::stod(f[11]) + std::stod(f[12])) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

// A sweep of `points` 3R points written into `db` through the store, each
// with a spectrum of `bins` entries per joint (about 48 KiB a point at
// 1000): what an export of a large finished sweep has to read.
int64_t WriteBigSweep(const std::string& db, int points, int bins) {
  absl::StatusOr<std::unique_ptr<server::Store>> store = server::OpenSqliteStore(db, {});
  EXPECT_TRUE(store.ok()) << store.status();
  if (!store.ok()) return 0;
  server::NewSweep sweep;
  sweep.name = "big";
  client::ParseSweepJson(SmallSweep(5))->SerializeToString(&sweep.spec);
  for (int i = 0; i < points; ++i) {
    engine::SweepPoint& p = sweep.points.emplace_back();
    p.index = i;
    p.r = 1.0 + 1e-4 * i;
    p.rho = 0.1;
    p.w0 = 3.0;
    p.spec.arm = engine::EqualArm(3);
    p.key = absl::StrCat("big-", i);
  }
  sweep.points_per_job = 100;
  absl::StatusOr<server::SweepInfo> info = (*store)->CreateSweep(sweep, 1000);
  EXPECT_TRUE(info.ok()) << info.status();
  engine::PointResult result;
  result.status = engine::PointStatus::kOk;
  result.q0 = {0.1, 0.2, 0.3};
  result.dim_l = 1.5;
  for (int j = 0; j < 3; ++j) {
    engine::JointMetrics& joint = result.joints.emplace_back();
    joint.spectrum.emplace();
    for (int b = 0; b < bins; ++b) {
      joint.spectrum->ratio.push_back(0.01 * b);
      joint.spectrum->magnitude.push_back(1.0 / (b + 1) + j);
    }
  }
  while (true) {
    absl::StatusOr<std::vector<server::LeasedJob>> jobs = (*store)->LeaseJobs("w", 4, 0, 1001, 1e6);
    EXPECT_TRUE(jobs.ok()) << jobs.status();
    if (!jobs.ok() || jobs->empty()) break;
    for (const server::LeasedJob& job : *jobs) {
      std::vector<server::KeyedResult> results;
      for (const server::PointRef& ref : job.points) results.push_back({ref.key, result});
      EXPECT_TRUE((*store)->CompleteJob(job.job_id, job.lease_token, "w", results, 1002).ok());
    }
  }
  return info.ok() ? info->id : 0;
}

// The probe's twenty exports that are never read: each used to load the
// whole sweep, arrays and all, before its first message, and hold it. An
// export now reads a page at a time, the next only once the last message
// of one is written: the server holds a page per stream, whatever the
// sweep's size, and lets it go when the stream ends.
TEST_F(ServiceTest, UnreadExportsHoldAPageEachNotTheSweep) {
  const int64_t id = WriteBigSweep(db_, 1200, 1000);
  StartServer();
  Status(id);
  const int64_t before = ResidentBytes(server_.pid());
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::ExportSweepResponse>>> readers;
  v1::ExportSweepRequest request;
  request.set_sweep_id(id);
  for (int i = 0; i < 20; ++i) {
    contexts.push_back(Client().Context(/*streaming=*/true));
    readers.push_back(Client().stub().ExportSweep(contexts.back().get(), request));
  }
  std::this_thread::sleep_for(std::chrono::seconds(4));
  const int64_t held = ResidentBytes(server_.pid());
  for (auto& context : contexts) context->TryCancel();
  for (auto& reader : readers) reader->Finish();
  readers.clear();
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const int64_t after = ResidentBytes(server_.pid());
  std::cout << "server RSS: " << before / (1 << 20) << " MiB before, " << held / (1 << 20)
            << " MiB with 20 unread exports of 1200 points, " << after / (1 << 20)
            << " MiB once they are cancelled\n";
  EXPECT_LT(held - before, int64_t{200} << 20);
  // Paging loses and repeats nothing.
  const std::vector<v1::ExportSweepResponse> all = Export(id);
  ASSERT_EQ(all.size(), 1200u);
  for (size_t i = 0; i < all.size(); ++i) {
    EXPECT_EQ(all[i].coordinates().index(), static_cast<int64_t>(i));
    EXPECT_EQ(all[i].result().joints(2).spectrum_magnitude_size(), 1000);
  }
}

// The probe's thirty exports opened and cancelled at once used to cost the
// server seconds of CPU each and hold up every call behind them. A
// cancelled export stops at its next page, and reads never wait behind it.
TEST_F(ServiceTest, CancelledExportsStopAndStallNothing) {
  const int64_t id = WriteBigSweep(db_, 1200, 1000);
  StartServer();
  Status(id);
  const double cpu_before = CpuSeconds(server_.pid());
  v1::ExportSweepRequest request;
  request.set_sweep_id(id);
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::ExportSweepResponse>>> readers;
  for (int i = 0; i < 30; ++i) {
    contexts.push_back(Client().Context(/*streaming=*/true));
    readers.push_back(Client().stub().ExportSweep(contexts.back().get(), request));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  for (auto& context : contexts) context->TryCancel();
  for (auto& reader : readers) reader->Finish();
  const auto start = std::chrono::steady_clock::now();
  Status(id);
  const double get_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const double cpu = CpuSeconds(server_.pid()) - cpu_before;
  std::cout << "30 cancelled exports: GetSweep right after took " << get_s * 1000
            << " ms; the server spent " << cpu << " s of CPU\n";
  EXPECT_LT(get_s, 1.0);
  EXPECT_LT(cpu, 1.0);
}

// Reads have threads and connections of their own: twenty submissions
// stuck behind another process's write lock on the file (the store's
// writer waiting out SQLite's busy timeout) hold up no query.
TEST_F(ServiceTest, QueriesDoNotWaitBehindStuckWrites) {
  StartServer();
  const int64_t id = Submit(SmallSweep(5));
  sqlite3* blocker = nullptr;
  ASSERT_EQ(sqlite3_open(db_.c_str(), &blocker), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(blocker, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK);
  const v1::SweepSpec spec = *client::ParseSweepJson(SmallSweep(6));
  std::vector<std::thread> submitters;
  for (int i = 0; i < 20; ++i) {
    submitters.emplace_back([&] {
      client::ConnectionOptions options;
      options.server = absl::StrCat("127.0.0.1:", port_);
      options.token = kClientToken;
      auto c = client::Connection::Open(options);
      v1::SubmitSweepRequest request;
      *request.mutable_spec() = spec;
      v1::SubmitSweepResponse response;
      (*c)->stub().SubmitSweep((*c)->Context().get(), request, &response);
    });
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto start = std::chrono::steady_clock::now();
  const v1::SweepStatus status = Status(id);
  v1::ListSweepsResponse list;
  EXPECT_TRUE(
      Client().stub().ListSweeps(Client().Context().get(), v1::ListSweepsRequest(), &list).ok());
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  sqlite3_exec(blocker, "ROLLBACK", nullptr, nullptr, nullptr);
  sqlite3_close(blocker);
  for (std::thread& t : submitters) t.join();
  EXPECT_EQ(status.sweep_id(), id);
  EXPECT_LT(waited, 1.0);
}

// An error the coordinator returns (here its database, locked by another
// process, UNAVAILABLE from SQLite) is reported as what it is; only a
// coordinator that cannot be reached is called unreachable.
TEST_F(ServiceTest, TheCliSaysWhatFailedNotUnreachable) {
  StartServer();
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  const std::string spec = (dir_ / "spec.json").string();
  std::ofstream(spec) << SmallSweep(5);
  sqlite3* blocker = nullptr;
  ASSERT_EQ(sqlite3_open(db_.c_str(), &blocker), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(blocker, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK);
  CliRun run = Clpsweep({"submit", spec}, env, dir_);
  sqlite3_exec(blocker, "ROLLBACK", nullptr, nullptr, nullptr);
  sqlite3_close(blocker);
  EXPECT_EQ(run.code, 1);
  EXPECT_EQ(run.err.find("unreachable"), std::string::npos) << run.err;
  EXPECT_NE(run.err.find("database is locked"), std::string::npos) << run.err;
  server_ = Process();  // gone
  run = Clpsweep({"status", "1"}, env, dir_);
  EXPECT_EQ(run.code, 1);
  EXPECT_NE(run.err.find("unreachable"), std::string::npos) << run.err;
}

// The probe's `export 1 --format csv > /dev/full` returned 0, as did
// surface, table, list and status: every command now checks its writes.
TEST_F(ServiceTest, OutputCommandsFailWhenTheirOutputCannotBeWritten) {
  StartServer();
  const int64_t id = Submit(SmallSweep(5));
  StartWorker(2);
  WaitDone(id);
  const std::string base =
      absl::StrCat("CLPSWEEP_SERVER=127.0.0.1:", port_, " CLPSWEEP_CLIENT_TOKEN=", kClientToken,
                   " ", CLPSWEEP_CLIENT_BIN, " ");
  const std::string err = (dir_ / "full.err").string();
  for (const std::string args :
       {"export 1 --format csv", "export 1 --format json", "surface 1 --metric dim_c --x r",
        "table 1", "list", "list --json", "status 1", "status 1 --json", "point 1 0 --json",
        "stats", "export 1 --format csv --out /dev/full"}) {
    const int status = std::system((base + args + " > /dev/full 2> " + err).c_str());
    std::ifstream in(err);
    const std::string said((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_EQ(WEXITSTATUS(status), 1) << args << ": " << said;
    EXPECT_NE(said.find("No space left on device"), std::string::npos) << args << ": " << said;
    EXPECT_EQ(std::count(said.begin(), said.end(), '\n'), 1) << args << ": " << said;
  }
}

TEST_F(ServiceTest, ClientCommandsOverRpc) {
  StartServer();
  StartWorker(2);
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  const std::string spec = (dir_ / "small.json").string();
  std::ofstream(spec) << SmallSweep(10);
  CliRun run = Clpsweep({"submit", spec, "--wait"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  run = Clpsweep({"status", "1", "--json"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const nlohmann::json status = nlohmann::json::parse(run.out);
  EXPECT_EQ(status["state"], "DONE");
  EXPECT_EQ(status["points_total"], 10);
  EXPECT_EQ(status["points_done"], 10);
  EXPECT_EQ(status["points_failed"], 0);
  EXPECT_EQ(status["points_cached"], 0);
  run = Clpsweep({"export", "1", "--format", "csv"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_EQ(run.out.substr(0, run.out.find('\n'))
                .rfind("index,robot,resolver,r,rho,w0,status,dim_c_1", 0),
            0u)
      << run.out.substr(0, 200);
  EXPECT_EQ(std::count(run.out.begin(), run.out.end(), '\n'), 11);
  run = Clpsweep({"surface", "1", "--metric", "dim_c", "--x", "r", "--format", "csv"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_EQ(std::count(run.out.begin(), run.out.end(), '\n'), 11);  // header + 2 robots x 5 r
  run = Clpsweep({"point", "1", "3", "--json"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_EQ(nlohmann::json::parse(run.out)["status"], "OK");
  run = Clpsweep({"list"}, env, dir_);
  EXPECT_EQ(run.code, 0);
  EXPECT_NE(run.out.find("small"), std::string::npos);
  run = Clpsweep({"status", "99"}, env, dir_);
  EXPECT_NE(run.code, 0);
  EXPECT_NE(run.err.find("99"), std::string::npos) << run.err;
  // The export stream's error, from the store read on the handlers' pool.
  run = Clpsweep({"export", "99", "--format", "csv"}, env, dir_);
  EXPECT_NE(run.code, 0);
  EXPECT_NE(run.err.find("99"), std::string::npos) << run.err;
  EXPECT_EQ(run.out, "");
  env.erase("CLPSWEEP_CLIENT_TOKEN");
  run = Clpsweep({"list"}, env, dir_);
  EXPECT_NE(run.code, 0);
}

// GET http://127.0.0.1:PORT/PATH over HTTP/1.0: the whole response, status
// line and headers included, or "" when it cannot connect.
std::string HttpGet(int port, const std::string& path) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string response;
  if (connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0) {
    const std::string request = "GET " + path + " HTTP/1.0\r\nHost: localhost\r\n\r\n";
    if (send(fd, request.data(), request.size(), 0) == static_cast<ssize_t>(request.size())) {
      char buffer[4096];
      ssize_t n;
      while ((n = recv(fd, buffer, sizeof buffer, 0)) > 0) response.append(buffer, n);
    }
  }
  close(fd);
  return response;
}

// The value of one sample (name with its labels) in Prometheus text, or -1.
double Sample(const std::string& text, const std::string& name) {
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(name + " ", 0) == 0) return std::stod(line.substr(name.size() + 1));
  }
  return -1;
}

TEST_F(ServiceTest, MetricsStatsAndWorkerHealthTellTheSameStory) {
  StartServer(0, {"--metrics-listen", "127.0.0.1:0"});
  ASSERT_GT(metrics_port_, 0);
  Process& worker = StartWorker(2, {"--health-listen", "127.0.0.1:0", "--worker-id", "w-1"});
  const std::string line = worker.ReadLine(20);
  ASSERT_EQ(line.rfind("health ", 0), 0u) << "worker said: '" << line << "'";
  const int health = std::stoi(line.substr(7));
  // SERVING once its first lease call is answered.
  for (int i = 0; i < 100 && HealthStatus(health) != 1; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(HealthStatus(health), 1);

  const int64_t id = Submit(SmallSweep(10));
  ASSERT_EQ(WaitDone(id).state(), v1::SWEEP_STATE_DONE);
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  CliRun run = Clpsweep({"stats", "--json"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const nlohmann::json stats = nlohmann::json::parse(run.out);
  EXPECT_EQ(stats["results_stored"], 10);
  EXPECT_EQ(stats["results_ingested"], 10);
  EXPECT_EQ(stats["results_refused"], 0);
  EXPECT_EQ(stats["jobs_done"], CountRows("SELECT count(*) FROM jobs WHERE state = 'DONE'"));
  EXPECT_EQ(stats["jobs_queued"], 0);
  EXPECT_EQ(stats["jobs_leased"], 0);
  EXPECT_EQ(stats["workers_seen"], 1);
  EXPECT_EQ(stats["workers_active"], 1);
  EXPECT_GT(stats["results_per_s"].get<double>(), 0);
  EXPECT_EQ(stats["engine_version"], std::string(engine::EngineVersion()));
  run = Clpsweep({"stats"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("10 stored; since start 10 ingested, 0 refused"), std::string::npos)
      << run.out;

  const std::string metrics = HttpGet(metrics_port_, "/metrics");
  ASSERT_EQ(metrics.rfind("HTTP/1.1 200", 0), 0u) << metrics;
  EXPECT_EQ(Sample(metrics, "clpsweep_results_stored"), 10);
  EXPECT_EQ(Sample(metrics, "clpsweep_results_ingested_total"), 10);
  EXPECT_EQ(Sample(metrics, "clpsweep_jobs{state=\"done\"}"), stats["jobs_done"].get<double>());
  EXPECT_EQ(Sample(metrics, "clpsweep_jobs{state=\"queued\"}"), 0);
  EXPECT_EQ(Sample(metrics, "clpsweep_workers_seen"), 1);

  // The coordinator gone, the worker reports NOT_SERVING.
  server_.Signal(SIGKILL);
  server_.Wait();
  for (int i = 0; i < 200 && HealthStatus(health) != 2; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(HealthStatus(health), 2);
}

TEST_F(ServiceTest, RunDoesAWholeSweepLocally) {
  std::map<std::string, std::string> env;
  const std::string spec = (dir_ / "small.json").string();
  std::ofstream(spec) << SmallSweep(10);
  const std::string out = (dir_ / "out").string();
  CliRun run = Clpsweep({"run", spec, "--out", out}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("DONE"), std::string::npos) << run.out;
  std::ifstream csv(out + "/results.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("index,robot,resolver,r,rho,w0,status,dim_c_1,dim_c_2,dim_c_3,dim_c_4", 0),
            0u)
      << header;
  int rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, 10);
  EXPECT_TRUE(std::filesystem::exists(out + "/clpsweep.db"));
  // Again on the same database: everything from the cache.
  run = Clpsweep({"run", spec, "--out", out}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("10 cached"), std::string::npos) << run.out;
}

bool IsPng(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[8] = {0};
  in.read(magic, 8);
  return in.gcount() == 8 && std::string(magic, 8) == std::string("\x89PNG\r\n\x1a\n", 8) &&
         std::filesystem::file_size(path) > 1000;
}

bool IsSvg(const std::string& path) {
  std::ifstream in(path);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return text.find("<svg") != std::string::npos && text.find("</svg>") != std::string::npos;
}

int CountLines(const std::string& path) {
  std::ifstream in(path);
  int lines = 0;
  for (std::string line; std::getline(in, line);) lines += !line.empty();
  return lines;
}

// What each preset draws, by file name.
const std::map<std::string, std::vector<std::string>>& PresetOutputs() {
  static const auto* outputs = new std::map<std::string, std::vector<std::string>>{
      {"fig3", {"fig3-phase-planes"}},
      {"fig4", {"fig4-dimensions"}},
      {"fig4-lyapunov", {"fig4-lyapunov"}},
      {"doublet", {"doublet-bode-3R", "doublet-bode-4R"}},
      {"noise", {"noise-bode-3R", "noise-bode-4R"}},
      {"spectra", {"spectra-3R", "spectra-3R-3d", "spectra-4R", "spectra-4R-3d"}},
      {"dclaw", {}},
      {"dclaw-transient", {}},
      {"regime-map", {"map-3R", "map-4R"}},
  };
  return *outputs;
}

TEST_F(ServiceTest, EveryQuickPresetRunsEndToEndWithItsPicturesAndTables) {
  for (const auto& [preset, pictures] : PresetOutputs()) {
    const std::string out = (dir_ / preset).string();
    const CliRun run = Clpsweep({"run", "--preset", preset, "--quick", "--out", out}, {}, dir_);
    ASSERT_EQ(run.code, 0) << preset << ": " << run.err;
    EXPECT_NE(run.out.find("DONE"), std::string::npos) << run.out;
    for (const std::string& picture : pictures) {
      EXPECT_TRUE(IsPng(out + "/" + picture + ".png")) << preset << " " << picture;
      EXPECT_TRUE(IsSvg(out + "/" + picture + ".svg")) << preset << " " << picture;
    }
    if (preset == "doublet" || preset == "noise") {
      // Tables I-IV: one row per robot, joint and rho: 3 x (3 + 4) fits.
      EXPECT_EQ(CountLines(out + "/" + preset + "-table.csv"), 1 + 3 * 7) << preset;
      // The Markdown table ends with the protocol it was measured under.
      EXPECT_EQ(CountLines(out + "/" + preset + "-table.md"), 3 + 3 * 7) << preset;
      std::ifstream table(out + "/" + preset + "-table.md");
      const std::string text((std::istreambuf_iterator<char>(table)),
                             std::istreambuf_iterator<char>());
      EXPECT_NE(text.find(preset == "noise" ? "POWER_RATIO estimator" : "H1 estimator"),
                std::string::npos)
          << text;
    }
    if (preset == "dclaw" || preset == "dclaw-transient") {
      // Table V: per joint, the all-rho fit and one per rho.
      EXPECT_EQ(CountLines(out + "/" + preset + "-table.csv"), 1 + 3 * 5);
      EXPECT_EQ(CountLines(out + "/" + preset + "-table.md"), 3 + 3 * 5);
    }
  }
}

TEST_F(ServiceTest, QuickPresetsThroughACoordinatorAndShapeClaims) {
  StartServer();
  StartWorker(2);
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  CliRun run = Clpsweep({"submit", "--preset", "fig4", "--quick", "--wait"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const std::string png = (dir_ / "fig4.png").string(), svg = (dir_ / "fig4.svg").string();
  ASSERT_EQ(Clpsweep({"plot", "1", "--kind", "dims", "--out", png}, env, dir_).code, 0);
  ASSERT_EQ(Clpsweep({"plot", "1", "--kind", "dims", "--out", svg}, env, dir_).code, 0);
  EXPECT_TRUE(IsPng(png));
  EXPECT_TRUE(IsSvg(svg));
  // docs/MODEL.md section 6, at quick size: the non-redundant 2R repeats (dim_C near
  // 1), the redundant 3R fills its phase plane (well above 1) where it is
  // chaotic, below r_s.
  run = Clpsweep({"surface", "1", "--metric", "dim_c", "--x", "r", "--format", "json"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const nlohmann::json surface = nlohmann::json::parse(run.out);
  for (const nlohmann::json& series : surface["series"]) {
    const std::string robot = series["labels"]["robot"];
    std::vector<double> values;
    for (const nlohmann::json& v : series["values"]) values.push_back(v.get<double>());
    if (robot == "2") {
      for (double v : values) EXPECT_NEAR(v, 1.0, 0.1) << "2R";
    }
    if (robot == "3") {
      EXPECT_GT(values[1], 1.3) << "3R at r = 0.6";  // r grid 0.2, 0.6, ...
    }
  }
  for (const char* preset : {"doublet", "spectra", "fig3", "dclaw", "noise"}) {
    run = Clpsweep({"submit", "--preset", preset, "--quick", "--wait"}, env, dir_);
    ASSERT_EQ(run.code, 0) << preset << ": " << run.err;
  }
  const std::string bode = (dir_ / "bode.png").string();
  EXPECT_EQ(
      Clpsweep({"plot", "2", "--kind", "bode", "--robot", "#1", "--out", bode}, env, dir_).code, 0);
  EXPECT_TRUE(IsPng(bode));
  const std::string map = (dir_ / "map.svg").string();
  EXPECT_EQ(Clpsweep({"plot", "3", "--kind", "spectrum", "--out", map}, env, dir_).code, 0);
  EXPECT_TRUE(IsSvg(map));
  const std::string phase = (dir_ / "phase.png").string();
  EXPECT_EQ(Clpsweep({"plot", "4", "--kind", "phase", "--out", phase}, env, dir_).code, 0);
  EXPECT_TRUE(IsPng(phase));
  // Sweep 6 is noise: its Bode magnitudes and Tables III-IV.
  const std::string noise = (dir_ / "noise.svg").string();
  EXPECT_EQ(
      Clpsweep({"plot", "6", "--kind", "bode", "--robot", "#0", "--out", noise}, env, dir_).code, 0);
  EXPECT_TRUE(IsSvg(noise));
  const std::string tables34 = (dir_ / "tables34.csv").string();
  EXPECT_EQ(
      Clpsweep({"plot", "6", "--kind", "fractional-table", "--out", tables34}, env, dir_).code, 0);
  EXPECT_EQ(CountLines(tables34), 1 + 3 * 7);
  const std::string surface3d = (dir_ / "surface3d.png").string();
  EXPECT_EQ(
      Clpsweep({"plot", "3", "--kind", "spectrum3d", "--robot", "#1", "--out", surface3d}, env, dir_)
          .code,
      0);
  EXPECT_TRUE(IsPng(surface3d));
  const std::string table = (dir_ / "table5.md").string();
  EXPECT_EQ(Clpsweep({"plot", "5", "--kind", "dclaw-table", "--out", table}, env, dir_).code, 0);
  EXPECT_EQ(CountLines(table), 3 + 3 * 5);  // header, rows, the protocol
  // Bad kinds and formats are refused.
  EXPECT_NE(Clpsweep({"plot", "1", "--kind", "pie", "--out", png}, env, dir_).code, 0);
  EXPECT_NE(Clpsweep({"plot", "1", "--kind", "dims", "--out", "x.jpg"}, env, dir_).code, 0);
  EXPECT_NE(Clpsweep({"run", "--preset", "fig5", "--quick"}, env, dir_).code, 0);
}

TEST_F(ServiceTest, RefineAddsPointsAndBracketsTheBoundary) {
  StartServer();
  StartWorker(2);
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  const std::string spec = (dir_ / "coarse.json").string();
  std::ofstream(spec) << R"({"name": "coarse", "robots": [3], "r": {"start": 0.3, "stop": 2.7,
      "step": 0.3}, "rho": [0.1], "cycles": 40, "transient_cycles": 2, "analyses": ["DIMENSIONS"]})";
  ASSERT_EQ(Clpsweep({"submit", spec, "--wait"}, env, dir_).code, 0);
  const int64_t before = Status(1).points_total();
  // The drift per cycle falls by an order of magnitude between r = 0.6 and
  // 0.9 m at this size: a boundary the finder must bracket.
  const CliRun run =
      Clpsweep({"refine", "1", "--metric", "drift_norm", "--tolerance", "0.05"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("3R: r_s = "), std::string::npos) << run.out;
  const double r_s = std::stod(run.out.substr(run.out.find("r_s = ") + 6));
  EXPECT_GT(r_s, 0.6);
  EXPECT_LT(r_s, 0.9);
  const v1::SweepStatus after = Status(1);
  // Bisecting a 0.3 m gap down to 0.05 m takes three points, and they are
  // stored in the same sweep.
  EXPECT_GE(after.points_total(), before + 3);
  EXPECT_EQ(after.state(), v1::SWEEP_STATE_DONE);
  ExpectEveryPointOnce(1, after.points_total());
}

// The number after "3R: " in a map's summary line (its points).
int64_t MapPoints(const std::string& out) {
  const size_t at = out.find("3R: ");
  return at == std::string::npos ? -1 : std::stoll(out.substr(at + 4));
}

TEST_F(ServiceTest, MapAddsPointsThroughExtendSweepOnceAndResumes) {
  StartServer();
  StartWorker(2);
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  const std::string spec = (dir_ / "plane.json").string();
  std::ofstream(spec) << R"({"name": "plane", "robots": [3], "r": [0.3, 0.9, 1.5],
      "rho": [0.05, 0.25], "cycles": 40, "transient_cycles": 2, "analyses": ["DIMENSIONS"]})";
  ASSERT_EQ(Clpsweep({"submit", spec, "--wait"}, env, dir_).code, 0);
  ASSERT_EQ(Status(1).points_total(), 6);

  // Bad input: a clear error, and nothing added.
  const std::pair<std::vector<std::string>, std::string> bad[] = {
      {{"--y", "q"}, "unknown map axis 'q'"},
      {{"--metric", "nope"}, "unknown metric"},
      {{"--budget", "5"}, "below the coarse grid's 6"},
      {{"--resolution", "0"}, "resolution must be > 0"},
      {{"--resolution", "-0.1"}, "resolution must be > 0"},
      {{"--y", "w0"}, "axis w0 has 1 value"},
      {{"--where", "r=0.3"}, "may not fix r"},
      {{"--metric", "regime", "--level", "0.5"}, "level is for a numeric metric"},
  };
  for (const auto& [flags, message] : bad) {
    std::vector<std::string> args = {"map", "1", "--out", (dir_ / "bad").string()};
    if (flags[0] != "--metric") args.insert(args.end(), {"--metric", "drift_norm"});
    args.insert(args.end(), flags.begin(), flags.end());
    const CliRun run = Clpsweep(args, env, dir_);
    EXPECT_EQ(run.code, 1) << message;
    EXPECT_NE(run.err.find(message), std::string::npos) << run.err;
  }
  EXPECT_EQ(Status(1).points_total(), 6);

  // A numeric metric has a loss everywhere: the map runs to its budget.
  const std::string out = (dir_ / "map").string();
  const std::vector<std::string> args = {"map",     "1",    "--metric", "drift_norm",
                                         "--resolution", "0.05", "--batch", "4",
                                         "--out",   out};
  auto with_budget = [&](const char* budget) {
    std::vector<std::string> a = args;
    a.insert(a.end(), {"--budget", budget});
    return a;
  };
  CliRun run = Clpsweep(with_budget("14"), env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const int64_t first = MapPoints(run.out);
  EXPECT_GT(first, 6) << run.out;
  EXPECT_LE(first, 14) << run.out;
  EXPECT_NE(run.out.find("stopped at the budget"), std::string::npos) << run.out;
  EXPECT_EQ(Status(1).points_total(), first);  // each of the map's points is one of the sweep's
  ExpectEveryPointOnce(1, first);
  EXPECT_EQ(CountLines(out + "/map-3R.points.csv"), 1 + first);
  EXPECT_GE(CountLines(out + "/map-3R.boundary.csv"), 1);
  EXPECT_TRUE(IsPng(out + "/map-3R.png"));
  EXPECT_TRUE(IsSvg(out + "/map-3R.svg"));

  // Again with the same budget: a resumed map with nothing to add.
  run = Clpsweep(with_budget("14"), env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_EQ(MapPoints(run.out), first);
  EXPECT_NE(run.out.find("(0 added"), std::string::npos) << run.out;
  EXPECT_EQ(Status(1).points_total(), first);

  // A larger budget goes on from there, adding no point twice.
  run = Clpsweep(with_budget("20"), env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const int64_t second = MapPoints(run.out);
  EXPECT_GT(second, first);
  EXPECT_LE(second, 20);
  EXPECT_EQ(Status(1).points_total(), second);
  ExpectEveryPointOnce(1, second);
  std::ifstream csv(out + "/map-3R.points.csv");
  std::set<std::string> places;
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "r,rho,drift_norm,added");
  while (std::getline(csv, line)) {
    const std::vector<std::string> cells = absl::StrSplit(line, ',');
    ASSERT_EQ(cells.size(), 4u) << line;
    EXPECT_TRUE(places.insert(cells[0] + "," + cells[1]).second) << "twice: " << line;
  }
  EXPECT_EQ(static_cast<int64_t>(places.size()), second);

  // The regime, CHAOTIC against the rest, and the picture rebuilt from the
  // points stored.
  run = Clpsweep({"map", "1", "--metric", "regime", "--chaotic", "--resolution", "0.1",
                  "--budget", "30", "--out", out, "--no-plot"},
                 env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("3R: "), std::string::npos) << run.out;
  ExpectEveryPointOnce(1, Status(1).points_total());
  const std::string png = (dir_ / "rebuilt.png").string();
  run = Clpsweep({"plot", "1", "--kind", "map", "--metric", "drift_norm", "--out", png}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_TRUE(IsPng(png));
}

// The optional axes end to end: a DLS 3R arm over (r, dls_lambda) run on
// this machine, then through a coordinator a surface over both and a map
// over both whose new points go through ExtendSweep once each; bad axes are
// refused with their reason and leave nothing.
constexpr char kDlsPlane[] = R"({"name": "dls-plane", "robots": [3], "resolver": "DLS",
    "r": [0.5, 1.5], "rho": 0.1, "dls_lambda": [0.01, 0.3], "cycles": 30,
    "transient_cycles": 2, "analyses": ["DIMENSIONS"]})";

TEST_F(ServiceTest, SweepsMapsAndSurfacesOverDlsLambda) {
  const std::string spec = (dir_ / "dls.json").string();
  std::ofstream(spec) << kDlsPlane;
  const std::string local = (dir_ / "local").string();
  CliRun run = Clpsweep({"run", spec, "--out", local}, {}, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  {
    std::ifstream csv(local + "/results.csv");
    std::string line;
    std::getline(csv, line);
    const std::vector<std::string> header = absl::StrSplit(line, ',');
    ASSERT_EQ(header.back(), "dls_lambda") << line;
    std::set<std::pair<std::string, std::string>> places;  // (r, dls_lambda)
    while (std::getline(csv, line)) {
      const std::vector<std::string> cells = absl::StrSplit(line, ',');
      ASSERT_EQ(cells.size(), header.size()) << line;
      EXPECT_EQ(cells[6], "OK") << line;
      places.insert({cells[3], cells.back()});
    }
    EXPECT_EQ(places, (std::set<std::pair<std::string, std::string>>{
                          {"0.5", "0.01"}, {"0.5", "0.3"}, {"1.5", "0.01"}, {"1.5", "0.3"}}));
  }

  StartServer();
  StartWorker(2);
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  // Bad axes: refused by the coordinator with the reason, nothing stored.
  const std::pair<std::string, std::string> bad[] = {
      {R"({"robots": [3], "r": 1, "rho": 0.1, "dls_lambda": [0.1]})",
       "dls_lambda: an axis over a parameter of dls, but no resolver of the sweep is dls"},
      {R"({"robots": [3], "resolver": "DLS", "r": 1, "rho": 0.1, "dls_lambda": [0.1, 0]})",
       "dls_lambda: a value must be finite and > 0, got 0"},
      {R"({"robots": [3], "r": 1, "rho": 0.1, "link_scale": [-1]})",
       "link_scale: a value must be finite and > 0, got -1"},
      {R"({"robots": [3], "resolver": "GP", "r": 1, "rho": 0.1, "gp_gain": [0.1, -0.1]})",
       "gp_gain: a value must be finite and > 0, got -0.1"},
      {R"({"robots": [3], "resolver": {"kind": "DLS", "dls_lambda": 0.1}, "r": 1, "rho": 0.1,
           "dls_lambda": [0.2]})",
       "the sweep's dls_lambda axis sets it"},
  };
  for (size_t i = 0; i < std::size(bad); ++i) {
    const std::string path = (dir_ / absl::StrCat("bad-axis", i, ".json")).string();
    std::ofstream(path) << bad[i].first;
    run = Clpsweep({"submit", path}, env, dir_);
    EXPECT_NE(run.code, 0) << bad[i].first;
    EXPECT_NE(run.err.find(bad[i].second), std::string::npos) << bad[i].first << " -> " << run.err;
  }
  EXPECT_EQ(CountRows("SELECT count(*) FROM sweeps"), 0);
  EXPECT_EQ(CountRows("SELECT count(*) FROM sweep_points"), 0);

  ASSERT_EQ(Clpsweep({"submit", spec, "--wait"}, env, dir_).code, 0);
  ASSERT_EQ(Status(1).points_total(), 4);
  EXPECT_EQ(CountRows("SELECT count(*) FROM sweep_points WHERE dls_lambda = 0.3"), 2);
  run = Clpsweep({"surface", "1", "--metric", "drift_norm", "--x", "r", "--y", "dls_lambda",
                  "--format", "json"},
                 env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const nlohmann::json surface = nlohmann::json::parse(run.out);
  ASSERT_EQ(surface["series"].size(), 1u) << run.out;
  EXPECT_EQ(surface["series"][0]["x"], nlohmann::json::parse("[0.5, 1.5]"));
  EXPECT_EQ(surface["series"][0]["y"], nlohmann::json::parse("[0.01, 0.3]"));
  for (const nlohmann::json& v : surface["series"][0]["values"]) EXPECT_TRUE(v.is_number());
  run = Clpsweep({"surface", "1", "--metric", "drift_norm", "--x", "r", "--where", "dls_lambda=0.3",
                  "--format", "csv"},
                 env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_EQ(std::count(run.out.begin(), run.out.end(), '\n'), 3) << run.out;  // header + 2 r

  // A map over (r, dls_lambda) with a tiny budget: each point it adds is a
  // DLS point at its lambda, stored once.
  const std::string out = (dir_ / "map").string();
  run =
      Clpsweep({"map", "1", "--x", "r", "--y", "dls_lambda", "--metric", "drift_norm",
                "--resolution", "0.01", "--batch", "2", "--budget", "8", "--out", out, "--no-plot"},
               env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const int64_t mapped = MapPoints(run.out);
  EXPECT_GT(mapped, 4) << run.out;
  EXPECT_LE(mapped, 8) << run.out;
  EXPECT_EQ(Status(1).points_total(), mapped);
  ExpectEveryPointOnce(1, mapped);
  EXPECT_EQ(CountRows("SELECT count(*) FROM sweep_points WHERE dls_lambda IS NULL"), 0);
  EXPECT_EQ(CountRows("SELECT count(DISTINCT r || ',' || dls_lambda) FROM sweep_points"), mapped);
  std::ifstream csv(out + "/map-3R.points.csv");
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "r,dls_lambda,drift_norm,added");
  // Resumed with the same budget, it adds nothing.
  run =
      Clpsweep({"map", "1", "--x", "r", "--y", "dls_lambda", "--metric", "drift_norm",
                "--resolution", "0.01", "--batch", "2", "--budget", "8", "--out", out, "--no-plot"},
               env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_EQ(Status(1).points_total(), mapped);
  // A map over an axis the sweep lacks is refused before any point.
  run = Clpsweep({"map", "1", "--x", "r", "--y", "gp_gain", "--metric", "drift_norm", "--out", out,
                  "--no-plot"},
                 env, dir_);
  EXPECT_EQ(run.code, 1);
  EXPECT_NE(run.err.find("the sweep has no gp_gain axis"), std::string::npos) << run.err;
  EXPECT_EQ(Status(1).points_total(), mapped);
}

// A newcomer's day, as the issue of that name tells it: the points that are
// not OK counted apart, the CLI's conventions, and Fig. 4 with every joint.

// The 2R arm at r = 0.1 m, rho = 0.1 m: the circle passes through the base,
// where the 2R Jacobian loses rank, so the point is SINGULAR (as fig4's is);
// the 3R arm at r = 1 m is OK.
constexpr char kMixedSweep[] = R"({"name": "mixed", "robots": [2, 3], "r": [0.1, 1],
    "rho": 0.1, "cycles": 10, "transient_cycles": 2})";

TEST_F(ServiceTest, SingularPointsAreCountedApartFromOk) {
  const std::string spec = (dir_ / "mixed.json").string();
  std::ofstream(spec) << kMixedSweep;
  // The run summary.
  CliRun run = Clpsweep({"run", spec, "--out", (dir_ / "out").string()}, {}, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("4 points done (3 OK, 1 SINGULAR, 0 DIVERGED, 0 FAILED)"),
            std::string::npos)
      << run.out;
  // The pictures that fit the sweep's axes and analyses, without a preset.
  for (const char* picture : {"dimensions", "spectrum-2R-0", "spectrum-3R-1"}) {
    EXPECT_TRUE(IsPng((dir_ / "out" / absl::StrCat(picture, ".png")).string())) << picture;
    EXPECT_TRUE(IsSvg((dir_ / "out" / absl::StrCat(picture, ".svg")).string())) << picture;
    EXPECT_NE(run.out.find(absl::StrCat(picture, ".png")), std::string::npos) << run.out;
  }
  // A spectrum names its robot and joint, in its title and its caption.
  std::ifstream svg(dir_ / "out" / "spectrum-3R-1.svg");
  const std::string text((std::istreambuf_iterator<char>(svg)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("'s velocity, 3R (robot #1), joint 1"), std::string::npos);
  EXPECT_NE(text.find(": 3R (robot #1), joint 1; "), std::string::npos);
  // Through a coordinator: the progress lines, status, its JSON and list.
  StartServer();
  StartWorker(2);
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  run = Clpsweep({"submit", spec, "--wait"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("DONE 4/4 points (3 OK, 1 SINGULAR, 0 DIVERGED, 0 FAILED; 0 cached)"),
            std::string::npos)
      << run.out;
  run = Clpsweep({"status", "1"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("4 done (3 OK, 1 SINGULAR, 0 DIVERGED, 0 FAILED; 0 cached)"),
            std::string::npos)
      << run.out;
  run = Clpsweep({"status", "1", "--json"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const nlohmann::json status = nlohmann::json::parse(run.out);
  EXPECT_EQ(status["points_ok"], 3);
  EXPECT_EQ(status["points_singular"], 1);
  EXPECT_EQ(status["points_diverged"], 0);
  EXPECT_EQ(status["points_failed"], 0);
  run = Clpsweep({"list"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  std::istringstream lines(run.out);
  std::string header, row;
  std::getline(lines, header);
  std::getline(lines, row);
  EXPECT_NE(header.find("ok  singular  diverged   failed"), std::string::npos) << header;
  std::vector<std::string> cells = absl::StrSplit(row, ' ', absl::SkipEmpty());
  ASSERT_GE(cells.size(), 9u) << row;
  EXPECT_EQ(cells[4], "3") << row;  // ok
  EXPECT_EQ(cells[5], "1") << row;  // singular
}

// r = 2.95 and 3.5 are out of the 3R arm's reach (l_T = 3 m) at rho = 0.1.
constexpr char kOutOfReach[] = R"({"name": "holes", "robots": [3], "r": [1, 2, 2.95, 3.5],
    "rho": 0.1, "cycles": 10, "transient": "fixed", "transient_cycles": 2)";

// A sweep with a radius out of reach: refused whole, leaving nothing, by
// default; with "unreachable": "skip" it runs the rest and keeps the two
// points as UNREACHABLE holes, with their reasons, in every view.
TEST_F(ServiceTest, UnreachablePointsAreHolesWhenTheSweepSkipsThem) {
  const std::string refused = (dir_ / "refused.json").string();
  std::ofstream(refused) << kOutOfReach << "}";
  CliRun run = Clpsweep({"run", refused, "--out", (dir_ / "refused").string()}, {}, dir_);
  EXPECT_NE(run.code, 0);
  EXPECT_NE(run.err.find("2 of 4 points are invalid"), std::string::npos) << run.err;
  EXPECT_NE(run.err.find("unreachable: r + rho = 3.05 m exceeds the workspace radius"),
            std::string::npos)
      << run.err;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "refused"));  // no folder, no database

  const std::string spec = (dir_ / "holes.json").string();
  std::ofstream(spec) << kOutOfReach << R"(, "unreachable": "skip"})";
  const std::filesystem::path out = dir_ / "out";
  run = Clpsweep({"run", spec, "--out", out.string()}, {}, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("DONE: 4 points done (2 OK, 0 SINGULAR, 0 DIVERGED, 0 FAILED, "
                         "2 UNREACHABLE)"),
            std::string::npos)
      << run.out;
  // The run's export: every point, the holes with their status and reason.
  std::ifstream csv(out / "results.csv");
  std::string header;
  std::getline(csv, header);
  const std::vector<std::string> columns = absl::StrSplit(header, ',');
  const auto status_at = std::find(columns.begin(), columns.end(), "status") - columns.begin();
  const auto error_at = std::find(columns.begin(), columns.end(), "error") - columns.begin();
  ASSERT_LT(error_at, static_cast<std::ptrdiff_t>(columns.size())) << header;
  std::vector<std::string> statuses, errors;
  for (std::string line; std::getline(csv, line);) {
    const std::vector<std::string> cells = absl::StrSplit(line, ',');
    ASSERT_EQ(cells.size(), columns.size()) << line;
    statuses.push_back(cells[status_at]);
    errors.push_back(cells[error_at]);
  }
  EXPECT_EQ(statuses, (std::vector<std::string>{"OK", "OK", "UNREACHABLE", "UNREACHABLE"}));
  EXPECT_EQ(errors[0], "");
  EXPECT_NE(errors[2].find("unreachable: r + rho = 3.05 m exceeds"), std::string::npos)
      << errors[2];
  EXPECT_NE(errors[3].find("unreachable: r + rho = 3.6 m exceeds"), std::string::npos)
      << errors[3];

  // Through a coordinator: status, list, surface (holes, not zeros), export.
  StartServer();
  StartWorker(1);
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  run = Clpsweep({"submit", spec, "--wait"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("DONE 4/4 points (2 OK, 0 SINGULAR, 0 DIVERGED, 0 FAILED, "
                         "2 UNREACHABLE; 0 cached)"),
            std::string::npos)
      << run.out;
  run = Clpsweep({"status", "1", "--json"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const nlohmann::json status = nlohmann::json::parse(run.out);
  EXPECT_EQ(status["state"], "DONE");
  EXPECT_EQ(status["points_ok"], 2);
  EXPECT_EQ(status["points_unreachable"], 2);
  EXPECT_EQ(status["points_failed"], 0);
  EXPECT_EQ(status["jobs_total"], 1);  // the two reachable points only: 4 a job by default
  run = Clpsweep({"list"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("failed  unreachable"), std::string::npos) << run.out;
  run = Clpsweep({"surface", "1", "--metric", "dim_c", "--x", "r", "--format", "csv"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  // Holes: the unreachable r values have no value (not a zero).
  EXPECT_EQ(run.out.rfind("r,dim_c\n1,1.", 0), 0u) << run.out;  // dim_C of a curve: 1.x
  EXPECT_NE(run.out.find("\n2,1."), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("\n2.95,\n3.5,\n"), std::string::npos) << run.out;
  EXPECT_EQ(std::count(run.out.begin(), run.out.end(), '\n'), 5) << run.out;  // header + 4 r
  run = Clpsweep({"export", "1", "--format", "json"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const nlohmann::json points = nlohmann::json::parse(run.out);
  ASSERT_EQ(points.size(), 4u);
  EXPECT_EQ(points[1]["status"], "OK");
  EXPECT_EQ(points[2]["status"], "UNREACHABLE");
  EXPECT_NE(points[2]["error"].get<std::string>().find("exceeds the workspace radius"),
            std::string::npos)
      << points[2];
  run = Clpsweep({"point", "1", "3"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("UNREACHABLE"), std::string::npos) << run.out;
}

std::string FileBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// The query commands read a `clpsweep run` folder's database with --db:
// no server, no token, the same output as a coordinator serving the same
// file gives, and the file's bytes untouched (no -wal or -shm made beside
// it either). A missing file, a file that is not SQLite and one of an
// older schema are refused with their reasons, and none is changed.
TEST_F(ServiceTest, QueryCommandsReadADatabaseFileWithoutAServer) {
  const std::string spec = (dir_ / "small.json").string();
  std::ofstream(spec) << SmallSweep(10);
  CliRun run = Clpsweep({"run", spec, "--out", (dir_ / "out").string()}, {}, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const std::filesystem::path file = dir_ / "out" / "clpsweep.db";
  ASSERT_FALSE(std::filesystem::exists(file.string() + "-wal"));
  const std::string bytes = FileBytes(file);
  ASSERT_GT(bytes.size(), 4096u);

  const std::vector<std::vector<std::string>> queries = {
      {"status", "1"},
      {"status", "1", "--json"},
      {"list", "--json"},
      {"surface", "1", "--metric", "dim_c", "--x", "r", "--format", "csv"},
      {"surface", "1", "--metric", "spectrum", "--x", "r", "--y", "w_over_w0", "--where",
       "robot=3", "--format", "json"},
      {"export", "1", "--format", "csv"},
      {"export", "1", "--format", "json"},
      {"point", "1", "3", "--json"},
      {"point", "1", "3"},
      {"plot", "1", "--kind", "dims", "--out", "PLOT.svg"},
  };
  std::vector<std::string> from_file;
  for (std::vector<std::string> args : queries) {
    if (args[0] == "plot") args.back() = (dir_ / "file.svg").string();
    args.push_back("--db");
    args.push_back(file.string());
    run = Clpsweep(args, {}, dir_);  // no token, no server
    ASSERT_EQ(run.code, 0) << args[0] << ": " << run.err;
    from_file.push_back(run.out);
  }
  EXPECT_NE(from_file[0].find("DONE"), std::string::npos) << from_file[0];
  EXPECT_EQ(nlohmann::json::parse(from_file[1])["points_done"], 10);
  EXPECT_EQ(std::count(from_file[3].begin(), from_file[3].end(), '\n'), 11);  // header + 10
  EXPECT_EQ(FileBytes(file), bytes);
  EXPECT_FALSE(std::filesystem::exists(file.string() + "-wal"));
  EXPECT_FALSE(std::filesystem::exists(file.string() + "-shm"));

  // The same file served by a coordinator (a copy: a coordinator writes its own).
  std::filesystem::copy_file(file, db_);
  StartServer();
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  for (size_t i = 0; i < queries.size(); ++i) {
    std::vector<std::string> args = queries[i];
    if (args[0] == "plot") args.back() = (dir_ / "served.svg").string();
    run = Clpsweep(args, env, dir_);
    ASSERT_EQ(run.code, 0) << args[0] << ": " << run.err;
    if (args[0] == "plot") {
      EXPECT_EQ(FileBytes(dir_ / "served.svg"), FileBytes(dir_ / "file.svg"));
    } else {
      EXPECT_EQ(run.out, from_file[i]) << absl::StrJoin(args, " ");
    }
  }

  // Refusals, each with its reason, exit code 1, nothing made or changed.
  const std::filesystem::path missing = dir_ / "missing.db";
  run = Clpsweep({"status", "1", "--db", missing.string()}, {}, dir_);
  EXPECT_EQ(run.code, 1);
  EXPECT_NE(run.err.find(absl::StrCat("database ", missing.string(), ": no such file")),
            std::string::npos)
      << run.err;
  EXPECT_FALSE(std::filesystem::exists(missing));
  const std::filesystem::path junk = dir_ / "notes.db";
  std::ofstream(junk) << std::string(8192, 'x');
  run = Clpsweep({"export", "1", "--format", "csv", "--db", junk.string()}, {}, dir_);
  EXPECT_EQ(run.code, 1);
  EXPECT_NE(run.err.find("not a SQLite database"), std::string::npos) << run.err;
  EXPECT_EQ(FileBytes(junk), std::string(8192, 'x'));
  // A file of schema 3, as an older build left it.
  const std::filesystem::path old = dir_ / "old.db";
  std::filesystem::copy_file(file, old);
  {
    sqlite3* raw = nullptr;
    ASSERT_EQ(sqlite3_open(old.c_str(), &raw), SQLITE_OK);
    ASSERT_EQ(sqlite3_exec(raw,
                           "PRAGMA journal_mode = DELETE;"
                           "UPDATE schema_meta SET value = 3 WHERE key = 'schema_version'",
                           nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_close(raw);
  }
  const std::string old_bytes = FileBytes(old);
  run = Clpsweep({"surface", "1", "--metric", "dim_c", "--x", "r", "--db", old.string()}, {},
                 dir_);
  EXPECT_EQ(run.code, 1);
  EXPECT_NE(run.err.find("schema version 3, older than this build's 9"), std::string::npos)
      << run.err;
  EXPECT_NE(run.err.find("opening it once with `clpsweep run`"), std::string::npos) << run.err;
  EXPECT_EQ(FileBytes(old), old_bytes);
  // --db and --server name two sources.
  run = Clpsweep({"list", "--db", file.string(), "--server", "127.0.0.1:1"}, {}, dir_);
  EXPECT_EQ(run.code, 1);
  EXPECT_NE(run.err.find("give --db or --server, not both"), std::string::npos) << run.err;
}

TEST_F(ServiceTest, TheCliConventionsANewcomerExpects) {
  StartServer();
  StartWorker(2);
  const std::string token = (dir_ / "client.token").string();
  std::ofstream(token) << kClientToken;
  const std::string server = absl::StrCat("127.0.0.1:", port_);
  const std::string spec = (dir_ / "mixed.json").string();
  std::ofstream(spec) << kMixedSweep;
  // The connection before the command, no environment.
  CliRun run = Clpsweep({"--server", server, "--token-file", token, "submit", spec, "--wait"}, {},
                        dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  run = Clpsweep({"--server", server, "--token-file", token, "status", "1"}, {}, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  // Without it, the default address, which is not this one.
  run = Clpsweep({"--token-file", token, "--server", "127.0.0.1:1", "status", "1"}, {}, dir_);
  EXPECT_EQ(run.code, 1);
  EXPECT_NE(run.err.find("127.0.0.1:1"), std::string::npos) << run.err;

  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = server;
  // export's format from the suffix of --out, and a clear refusal without one.
  const std::string csv = (dir_ / "sweep1.csv").string();
  run = Clpsweep({"export", "1", "--out", csv}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  std::ifstream in(csv);
  std::string first;
  std::getline(in, first);
  EXPECT_EQ(first.rfind("index,robot,resolver,r,rho,w0,status", 0), 0u) << first;
  const std::string json = (dir_ / "sweep1.JSON").string();
  ASSERT_EQ(Clpsweep({"export", "1", "--out", json}, env, dir_).code, 0);
  std::ifstream json_in(json);
  EXPECT_EQ(nlohmann::json::parse(json_in).size(), 4u);
  run = Clpsweep({"export", "1", "--out", (dir_ / "sweep1.txt").string()}, env, dir_);
  EXPECT_EQ(run.code, 1);
  EXPECT_NE(run.err.find("cannot tell the format from the suffix"), std::string::npos) << run.err;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "sweep1.txt"));
  // point: a summary a person reads, and everything with --json. Point 3
  // is the 3R arm at r = 1 m.
  run = Clpsweep({"point", "1", "3"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_EQ(run.out.rfind("point 3: 3R CLP, r = 1 m, rho = 0.1 m, w0 = 3 rad/s, 10 cycles\n"
                          "status OK, regime ",
                          0),
            0u)
      << run.out;
  EXPECT_NE(run.out.find("joint     dim_C  +-stderr     drift        DC\n    1 "),
            std::string::npos)
      << run.out;
  EXPECT_EQ(std::count(run.out.begin(), run.out.end(), '\n'), 8) << run.out;  // 5 + 3 joints
  run = Clpsweep({"point", "1", "0"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("status SINGULAR"), std::string::npos) << run.out;
  run = Clpsweep({"point", "1", "3", "--json"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  const nlohmann::json point = nlohmann::json::parse(run.out);
  ASSERT_TRUE(point["joints"].is_array()) << run.out.substr(0, 300);
  EXPECT_TRUE(point["joints"][0]["spectrum"]["magnitude"].is_array());
}

// The SVG's text, with the markup of gnuplot's enhanced text as it writes
// it: enough to find the words of a title or caption.
std::string ReadFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

TEST_F(ServiceTest, FigureFourDrawsEveryJointWithItsCaption) {
  StartServer();
  StartWorker(2);
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  const std::string spec = (dir_ / "arms.json").string();
  std::ofstream(spec) << R"({"name": "arms", "robots": [2, 3, 4], "r": [0.6, 1.2],
      "rho": [0.1, 0.2], "cycles": 10, "transient_cycles": 2, "analyses": ["DIMENSIONS"]})";
  ASSERT_EQ(Clpsweep({"submit", spec, "--wait"}, env, dir_).code, 0);
  const std::string svg = (dir_ / "dims.svg").string();
  // Several rho: a curve each, unless --where fixes one.
  CliRun run = Clpsweep({"plot", "1", "--kind", "dims", "--out", svg}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(ReadFile(svg).find("ρ = 0.2 m, 3R"), std::string::npos);  // a curve a rho
  EXPECT_NE(ReadFile(svg).find("ρ = 0.1, 0.2 m"), std::string::npos);
  run = Clpsweep({"plot", "1", "--kind", "dims", "--where", "rho=0.1", "--out", svg}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  std::string text = ReadFile(svg);
  for (int joint = 1; joint <= 4; ++joint) {
    EXPECT_NE(text.find(absl::StrCat("of joint ", joint, "'s phase plane")), std::string::npos)
        << joint;
  }
  EXPECT_NE(text.find("of the reference, on its own scale"), std::string::npos);
  EXPECT_NE(text.find("(reference, not in the paper)"), std::string::npos);
  // The caption: robots, joints, rho, w0, cycles, transient, engine.
  for (const std::string& part :
       {std::string("2R (reference), 3R, 4R, joints 1-4"), std::string("0.1 m"),
        std::string("3 rad/s"), std::string("10 cycles after a fixed transient of 2 cycles"),
        absl::StrCat("engine ", engine::EngineVersion())}) {
    EXPECT_NE(text.find(part), std::string::npos) << part;
  }
  // One joint of the 4R arm alone, the robot by its joints; joint 3 of a
  // sweep with a 2R arm in it is no error.
  run = Clpsweep({"plot", "1", "--kind", "dims", "--where", "rho=0.2", "--robot", "4R", "--joint",
                  "3", "--out", svg},
                 env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  text = ReadFile(svg);
  EXPECT_NE(text.find("of joint 3's phase plane"), std::string::npos);
  EXPECT_EQ(text.find("of joint 1's phase plane"), std::string::npos);
  EXPECT_NE(text.find("4R, joint 3"), std::string::npos);
  EXPECT_EQ(text.find("3R"), std::string::npos);
  // The same robot by its place in the sweep, from 0.
  run = Clpsweep({"plot", "1", "--kind", "dims", "--where", "rho=0.2", "--robot", "#2", "--joint",
                  "3", "--out", svg},
                 env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(ReadFile(svg).find("4R, joint 3"), std::string::npos);
  // Names that fit no robot say which robots there are.
  run = Clpsweep({"plot", "1", "--kind", "dims", "--robot", "5", "--out", svg}, env, dir_);
  EXPECT_EQ(run.code, 1);
  EXPECT_NE(run.err.find("#0 2R, #1 3R, #2 4R"), std::string::npos) << run.err;
  run = Clpsweep({"plot", "1", "--kind", "dims", "--robot", "2", "--joint", "3", "--out", svg},
                 env, dir_);
  EXPECT_EQ(run.code, 1);
  EXPECT_NE(run.err.find("at most 2 joints"), std::string::npos) << run.err;
  // surface takes the same names.
  run = Clpsweep({"surface", "1", "--metric", "dim_c", "--x", "r", "--where", "robot=3R",
                  "--where", "rho=0.1", "--format", "csv"},
                 env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_EQ(std::count(run.out.begin(), run.out.end(), '\n'), 3) << run.out;  // header + 2 r
}

TEST_F(ServiceTest, StatusSaysWhenNoWorkerAsksForWork) {
  StartServer();
  std::map<std::string, std::string> env = Env();
  env["CLPSWEEP_SERVER"] = absl::StrCat("127.0.0.1:", port_);
  const std::string spec = (dir_ / "mixed.json").string();
  std::ofstream(spec) << kMixedSweep;
  ASSERT_EQ(Clpsweep({"submit", spec}, env, dir_).code, 0);
  CliRun run = Clpsweep({"status", "1"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_NE(run.out.find("no worker has asked for work in the last"), std::string::npos) << run.out;
  EXPECT_NE(run.out.find("clpsweep-worker --coordinator 127.0.0.1:"), std::string::npos) << run.out;
  StartWorker(2);
  WaitDone(1);
  run = Clpsweep({"status", "1"}, env, dir_);
  ASSERT_EQ(run.code, 0) << run.err;
  EXPECT_EQ(run.out.find("no worker"), std::string::npos) << run.out;
}

// `run --lockstep`: a word it does not know is refused before anything is
// written; the worker's lockstep lanes (points of three robots in each job
// of 8) and the one-point kernel give the same results, to the CSV's last
// digit.
TEST_F(ServiceTest, RunGivesTheSameResultsWithLockstepOnAndOff) {
  const std::string spec = (dir_ / "lanes.json").string();
  std::ofstream(spec) << R"({"name": "lanes", "robots": [2, 3, 4], "r": [0.5, 0.9, 1.3],
      "rho": 0.1, "cycles": 10, "transient": "fixed", "transient_cycles": 2})";
  CliRun run =
      Clpsweep({"run", spec, "--lockstep", "fast", "--out", (dir_ / "bad").string()}, {}, dir_);
  EXPECT_NE(run.code, 0);
  EXPECT_NE(run.err.find("--lockstep must be auto, off, baseline, avx2 or avx512, got 'fast'"),
            std::string::npos)
      << run.err;
  EXPECT_FALSE(std::filesystem::exists(dir_ / "bad"));

  std::string csv[2];
  for (int off = 0; off < 2; ++off) {
    const std::filesystem::path out = dir_ / (off ? "off" : "on");
    std::vector<std::string> args = {"run", spec, "--no-plots", "--out", out.string()};
    if (off) args.insert(args.end(), {"--lockstep", "off"});
    run = Clpsweep(args, {}, dir_);
    ASSERT_EQ(run.code, 0) << run.err;
    EXPECT_NE(run.out.find("9 points done (9 OK"), std::string::npos) << run.out;
    csv[off] = ReadFile(out / "results.csv");
  }
  EXPECT_FALSE(csv[0].empty());
  EXPECT_EQ(csv[0], csv[1]);
}

}  // namespace
}  // namespace clpsweep
