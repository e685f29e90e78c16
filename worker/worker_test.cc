// The worker's logic against a fake coordinator (worker/connection.h): what
// it leases, runs, uploads, renews and hands back, and how it stops.
#include "worker/worker.h"

#include <google/protobuf/util/message_differencer.h>

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "engine/point.h"
#include "engine/sweep.h"
#include "engine/version.h"
#include "gtest/gtest.h"
#include "proto/convert.h"
#include "worker/connection.h"

namespace clpsweep::worker {
namespace {

using google::protobuf::util::MessageDifferencer;

// Every call the worker made, in order.
struct Calls {
  std::vector<v1::LeaseJobsRequest> leases;
  std::vector<v1::HeartbeatRequest> heartbeats;
  std::vector<v1::CompleteJobRequest> uploads;    // every attempt
  std::vector<v1::CompleteJobRequest> completed;  // those answered OK
  std::vector<v1::FailJobRequest> fails;
};

// A coordinator that hands out the jobs offered to it, records every call,
// and answers uploads as the test says.
class FakeCoordinator : public CoordinatorConnection {
 public:
  // The jobs to hand out, in order, up to max_jobs a lease.
  void Offer(const std::vector<v1::Job>& jobs) {
    std::lock_guard<std::mutex> lock(mutex_);
    offered_.insert(offered_.end(), jobs.begin(), jobs.end());
  }
  void set_lease_ttl_s(double ttl) { lease_ttl_s_ = ttl; }
  // The answer to each lease, in turn (OK, or an error that hands out
  // nothing); OK once they run out.
  void set_lease_answers(std::deque<absl::Status> answers) { lease_answers_ = std::move(answers); }
  // Called after each lease is answered, outside the fake's lock.
  void set_after_lease(std::function<void()> f) { after_lease_ = std::move(f); }
  // Decides each upload's answer, under the fake's lock, from the calls so
  // far (the upload not yet among them); OK by default.
  void set_upload_answer(std::function<absl::Status(const Calls&)> f) {
    upload_answer_ = std::move(f);
  }

  // Waits (up to a minute) until `done` holds of the calls.
  bool WaitFor(const std::function<bool(const Calls&)>& done) {
    std::unique_lock<std::mutex> lock(mutex_);
    return changed_.wait_for(lock, std::chrono::seconds(60), [&] { return done(calls_); });
  }
  Calls calls() {
    std::lock_guard<std::mutex> lock(mutex_);
    return calls_;
  }

  absl::Status LeaseJobs(const v1::LeaseJobsRequest& request,
                         v1::LeaseJobsResponse* response) override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      calls_.leases.push_back(request);
      changed_.notify_all();
      absl::Status answer;
      if (!lease_answers_.empty()) {
        answer = lease_answers_.front();
        lease_answers_.pop_front();
      }
      if (!answer.ok()) return answer;
      response->set_lease_ttl_s(lease_ttl_s_);
      for (int i = 0; i < request.max_jobs() && !offered_.empty(); ++i) {
        *response->add_jobs() = offered_.front();
        offered_.pop_front();
      }
    }
    if (after_lease_) after_lease_();
    return absl::OkStatus();
  }

  absl::Status Heartbeat(const v1::HeartbeatRequest& request, v1::HeartbeatResponse*) override {
    std::lock_guard<std::mutex> lock(mutex_);
    calls_.heartbeats.push_back(request);
    changed_.notify_all();
    return absl::OkStatus();
  }

  absl::Status CompleteJob(const v1::CompleteJobRequest& request) override {
    std::lock_guard<std::mutex> lock(mutex_);
    const absl::Status answer = upload_answer_ ? upload_answer_(calls_) : absl::OkStatus();
    calls_.uploads.push_back(request);
    if (answer.ok()) calls_.completed.push_back(request);
    changed_.notify_all();
    return answer;
  }

  absl::Status FailJob(const v1::FailJobRequest& request) override {
    std::lock_guard<std::mutex> lock(mutex_);
    calls_.fails.push_back(request);
    changed_.notify_all();
    return absl::OkStatus();
  }

  bool Connected() override { return true; }
  bool WaitForConnected(std::chrono::system_clock::time_point) override { return true; }

 private:
  std::mutex mutex_;
  std::condition_variable changed_;
  Calls calls_;
  std::deque<v1::Job> offered_;
  double lease_ttl_s_ = 30;
  std::deque<absl::Status> lease_answers_;
  std::function<void()> after_lease_;
  std::function<absl::Status(const Calls&)> upload_answer_;
};

// A 3R CLP arm at rho = 0.1 over a short window (a point runs in
// milliseconds).
v1::SweepSpec TinySpec() {
  v1::SweepSpec spec;
  spec.set_name("tiny");
  spec.add_robots()->set_joints(3);
  spec.add_resolvers()->set_kind(v1::RESOLVER_CLP);
  spec.mutable_rho()->add_values(0.1);
  spec.mutable_r()->add_values(0.5);
  spec.set_cycles(5);
  spec.set_transient_cycles(1);
  return spec;
}

// A job of the tiny sweep's points at these r values (r = 2.95 is out of
// the 3R arm's reach), each under the key the engine gives it.
v1::Job MakeJob(int64_t job_id, const std::vector<double>& r) {
  v1::Job job;
  job.set_job_id(job_id);
  job.set_lease_token(100 + job_id);
  job.set_sweep_id(1);
  *job.mutable_spec() = TinySpec();
  for (size_t i = 0; i < r.size(); ++i) {
    v1::PointJob* point = job.add_points();
    v1::PointCoordinates* at = point->mutable_coordinates();
    at->set_index(static_cast<int64_t>(i));
    at->set_r(r[i]);
    at->set_rho(0.1);
    at->set_w0(1);
    absl::StatusOr<engine::PointSpec> spec = wire::PointSpecFromProto(job.spec(), *at);
    EXPECT_TRUE(spec.ok()) << spec.status();
    if (spec.ok()) point->set_key(engine::PointKey(*spec));
  }
  return job;
}

// What an honest worker uploads for the job's point i.
v1::PointResult Expected(const v1::Job& job, int i) {
  absl::StatusOr<engine::PointSpec> spec =
      wire::PointSpecFromProto(job.spec(), job.points(i).coordinates());
  EXPECT_TRUE(spec.ok()) << spec.status();
  v1::PointResult result;
  if (!spec.ok()) return result;
  wire::PointResultToProto(engine::RunPoint(*spec), &result);
  result.set_key(job.points(i).key());
  result.set_engine_version(std::string(engine::EngineVersion()));
  return result;
}

WorkerOptions TestOptions() {
  WorkerOptions options;
  options.worker_id = "w-test";
  options.threads = 2;
  options.jobs_per_thread = 2;
  options.grace_s = 60;
  options.max_backoff_s = 0.05;
  options.idle_poll_s = 0.01;
  return options;
}

// The worker over the fake, run on its own thread from Start(); Stop() and
// Join() end it.
class RunningWorker {
 public:
  RunningWorker(WorkerOptions options, FakeCoordinator* fake)
      : worker_(std::move(options), std::make_unique<Forward>(fake)) {}
  void Start() {
    thread_ = std::thread([this] { status_ = worker_.Run(); });
  }
  ~RunningWorker() {
    if (thread_.joinable()) {
      worker_.Stop();
      thread_.join();
    }
  }

  Worker& worker() { return worker_; }
  absl::Status StopAndJoin() {
    worker_.Stop();
    return Join();
  }
  absl::Status Join() {
    thread_.join();
    return status_;
  }

 private:
  // The worker owns its connection; the test keeps the fake.
  class Forward : public CoordinatorConnection {
   public:
    explicit Forward(FakeCoordinator* fake) : fake_(fake) {}
    absl::Status LeaseJobs(const v1::LeaseJobsRequest& q, v1::LeaseJobsResponse* a) override {
      return fake_->LeaseJobs(q, a);
    }
    absl::Status Heartbeat(const v1::HeartbeatRequest& q, v1::HeartbeatResponse* a) override {
      return fake_->Heartbeat(q, a);
    }
    absl::Status CompleteJob(const v1::CompleteJobRequest& q) override {
      return fake_->CompleteJob(q);
    }
    absl::Status FailJob(const v1::FailJobRequest& q) override { return fake_->FailJob(q); }
    bool Connected() override { return fake_->Connected(); }
    bool WaitForConnected(std::chrono::system_clock::time_point d) override {
      return fake_->WaitForConnected(d);
    }

   private:
    FakeCoordinator* const fake_;
  };

  Worker worker_;
  absl::Status status_;
  std::thread thread_;
};

int CountJob(const std::vector<v1::CompleteJobRequest>& uploads, int64_t job_id) {
  int n = 0;
  for (const v1::CompleteJobRequest& u : uploads) n += u.job_id() == job_id;
  return n;
}

TEST(WorkerTest, RunsALeasedJobAndCompletesItOnce) {
  FakeCoordinator fake;
  const v1::Job job = MakeJob(7, {0.5, 1.0});
  fake.Offer({job});
  RunningWorker running(TestOptions(), &fake);
  running.Start();
  ASSERT_TRUE(fake.WaitFor([](const Calls& c) { return !c.completed.empty(); }));
  // Idle leases go on until the stop.
  ASSERT_TRUE(fake.WaitFor([](const Calls& c) { return c.leases.size() >= 3; }));
  EXPECT_TRUE(running.StopAndJoin().ok());

  const Calls calls = fake.calls();
  const v1::LeaseJobsRequest& lease = calls.leases[0];
  EXPECT_EQ(lease.worker_id(), "w-test");
  EXPECT_EQ(lease.engine_version(), engine::EngineVersion());
  EXPECT_EQ(lease.max_jobs(), 4);  // threads x jobs_per_thread
  ASSERT_EQ(calls.uploads.size(), 1u);
  ASSERT_EQ(calls.completed.size(), 1u);
  const v1::CompleteJobRequest& done = calls.completed[0];
  EXPECT_EQ(done.worker_id(), "w-test");
  EXPECT_EQ(done.job_id(), 7);
  EXPECT_EQ(done.lease_token(), 107);
  EXPECT_EQ(done.engine_version(), engine::EngineVersion());
  // Each point's result is the engine's, bit for bit, in the job's order.
  ASSERT_EQ(done.results_size(), 2);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(done.results(i).status(), v1::POINT_STATUS_OK) << done.results(i).error();
    EXPECT_TRUE(MessageDifferencer::Equals(done.results(i), Expected(job, i))) << "point " << i;
  }
  EXPECT_TRUE(calls.fails.empty());
  EXPECT_EQ(running.worker().stats().jobs_done.load(), 1);
  EXPECT_EQ(running.worker().stats().points_done.load(), 2);
}

// While an upload is retried (the coordinator is away for it), the job stays
// in hand and its lease is renewed, every ttl/4; the upload lands once.
TEST(WorkerTest, HeartbeatsKeepTheLeaseWhileAnUploadIsRetried) {
  FakeCoordinator fake;
  fake.set_lease_ttl_s(0.2);  // a heartbeat every 50 ms
  const v1::Job job = MakeJob(3, {0.5});
  fake.Offer({job});
  auto renewals = [](const Calls& c) {
    int n = 0;
    for (const v1::HeartbeatRequest& beat : c.heartbeats) {
      for (const v1::JobLease& lease : beat.leases()) n += lease.job_id() == 3;
    }
    return n;
  };
  // The first upload is refused, and every retry until three more renewals
  // have come (the point itself may take several heartbeats to run).
  int renewals_at_first_upload = -1;
  fake.set_upload_answer([&](const Calls& c) {
    if (c.uploads.empty()) renewals_at_first_upload = renewals(c);
    return renewals(c) < renewals_at_first_upload + 3
               ? absl::UnavailableError("coordinator restarting")
               : absl::OkStatus();
  });
  RunningWorker running(TestOptions(), &fake);
  running.Start();
  ASSERT_TRUE(fake.WaitFor([](const Calls& c) { return !c.completed.empty(); }));
  EXPECT_TRUE(running.StopAndJoin().ok());

  const Calls calls = fake.calls();
  EXPECT_GE(renewals(calls), renewals_at_first_upload + 3);
  for (const v1::HeartbeatRequest& beat : calls.heartbeats) {
    EXPECT_EQ(beat.worker_id(), "w-test");
    for (const v1::JobLease& lease : beat.leases()) EXPECT_EQ(lease.lease_token(), 103);
  }
  EXPECT_GE(calls.uploads.size(), 2u);  // refused at least once, then accepted
  for (const v1::CompleteJobRequest& upload : calls.uploads) {
    EXPECT_TRUE(MessageDifferencer::Equals(upload, calls.completed[0]));
  }
  EXPECT_EQ(calls.completed.size(), 1u);
  EXPECT_EQ(running.worker().stats().jobs_done.load(), 1);
  EXPECT_EQ(running.worker().stats().jobs_refused.load(), 0);
}

// A result the coordinator refuses as stale is dropped, not sent again.
TEST(WorkerTest, DropsAResultRefusedAsStale) {
  FakeCoordinator fake;
  fake.Offer({MakeJob(4, {0.5})});
  fake.set_upload_answer([](const Calls&) {
    return absl::FailedPreconditionError("job 4: lease 104 is not current");
  });
  RunningWorker running(TestOptions(), &fake);
  running.Start();
  ASSERT_TRUE(fake.WaitFor([](const Calls& c) { return !c.uploads.empty(); }));
  while (running.worker().stats().jobs_refused.load() == 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_TRUE(running.StopAndJoin().ok());
  EXPECT_EQ(fake.calls().uploads.size(), 1u);
  EXPECT_EQ(running.worker().stats().jobs_done.load(), 0);
}

// A point the engine cannot run is uploaded FAILED with its reason, beside
// its job's other results; a job whose points the worker cannot build as
// the coordinator meant them (another key, a robot the sweep lacks) is
// failed at once, an attempt used, and none of it is run.
TEST(WorkerTest, ReportsFailedPointsAndFailsJobsItCannotBuild) {
  FakeCoordinator fake;
  const v1::Job mixed = MakeJob(1, {0.5, 2.95});
  v1::Job wrong_key = MakeJob(2, {0.5});
  wrong_key.mutable_points(0)->set_key(std::string(64, '0'));
  v1::Job no_robot = MakeJob(3, {0.5});
  no_robot.mutable_points(0)->mutable_coordinates()->set_robot_index(1);
  fake.Offer({mixed, wrong_key, no_robot});
  RunningWorker running(TestOptions(), &fake);
  running.Start();
  ASSERT_TRUE(
      fake.WaitFor([](const Calls& c) { return !c.completed.empty() && c.fails.size() == 2; }));
  EXPECT_TRUE(running.StopAndJoin().ok());

  const Calls calls = fake.calls();
  ASSERT_EQ(calls.completed.size(), 1u);
  const v1::CompleteJobRequest& done = calls.completed[0];
  EXPECT_EQ(done.job_id(), 1);
  ASSERT_EQ(done.results_size(), 2);
  EXPECT_EQ(done.results(0).status(), v1::POINT_STATUS_OK);
  EXPECT_EQ(done.results(1).status(), v1::POINT_STATUS_FAILED);
  EXPECT_FALSE(done.results(1).error().empty());
  EXPECT_TRUE(MessageDifferencer::Equals(done.results(1), Expected(mixed, 1)));

  ASSERT_EQ(calls.fails.size(), 2u);
  EXPECT_EQ(calls.fails[0].job_id(), 2);
  EXPECT_EQ(calls.fails[0].lease_token(), 102);
  EXPECT_FALSE(calls.fails[0].release());
  EXPECT_NE(calls.fails[0].error().find("key mismatch"), std::string::npos)
      << calls.fails[0].error();
  EXPECT_EQ(calls.fails[1].job_id(), 3);
  EXPECT_FALSE(calls.fails[1].release());
  EXPECT_NE(calls.fails[1].error().find("outside the sweep's robots"), std::string::npos)
      << calls.fails[1].error();
  EXPECT_EQ(CountJob(calls.uploads, 2) + CountJob(calls.uploads, 3), 0);
}

// Asked to stop with jobs in hand, the worker leases nothing more and runs
// and uploads each of them within the grace period.
TEST(WorkerTest, AStopFinishesTheJobsInHand) {
  FakeCoordinator fake;
  fake.Offer({MakeJob(1, {0.5, 1.0}), MakeJob(2, {0.75}), MakeJob(3, {1.25, 1.5})});
  RunningWorker running(TestOptions(), &fake);
  fake.set_after_lease([&running] { running.worker().Stop(); });  // as the jobs arrive
  running.Start();
  EXPECT_TRUE(running.Join().ok());

  const Calls calls = fake.calls();
  EXPECT_EQ(calls.leases.size(), 1u);
  ASSERT_EQ(calls.completed.size(), 3u);
  for (int64_t id : {1, 2, 3}) EXPECT_EQ(CountJob(calls.completed, id), 1) << "job " << id;
  EXPECT_TRUE(calls.fails.empty());
  EXPECT_EQ(running.worker().stats().points_done.load(), 5);
}

// With no grace left, the jobs not finished go back unrun (released: no
// attempt used), and each job is either uploaded or handed back, never both.
TEST(WorkerTest, AStopPastTheGracePeriodHandsBackTheUnfinishedJobs) {
  FakeCoordinator fake;
  fake.Offer({MakeJob(1, {0.5, 1.0}), MakeJob(2, {0.75, 1.25}), MakeJob(3, {1.5, 1.75})});
  WorkerOptions options = TestOptions();
  options.threads = 1;
  options.jobs_per_thread = 3;  // the three jobs in one lease
  options.grace_s = 0;
  RunningWorker running(options, &fake);
  fake.set_after_lease([&running] { running.worker().Stop(); });
  running.Start();
  EXPECT_TRUE(running.Join().ok());

  const Calls calls = fake.calls();
  EXPECT_EQ(calls.leases.size(), 1u);
  int released = 0;
  for (const v1::FailJobRequest& fail : calls.fails) {
    EXPECT_TRUE(fail.release());
    EXPECT_EQ(fail.error(), "worker shutting down");
    EXPECT_EQ(CountJob(calls.uploads, fail.job_id()), 0) << "job " << fail.job_id();
    ++released;
  }
  EXPECT_EQ(released + static_cast<int>(calls.completed.size()), 3);
  EXPECT_EQ(running.worker().stats().jobs_released.load(), released);
  // The one compute thread had at most begun the first job's points when
  // the stop came: the last job was not reached.
  EXPECT_EQ(CountJob(calls.completed, 3), 0);
  ASSERT_FALSE(calls.fails.empty());
  EXPECT_EQ(calls.fails.back().job_id(), 3);
}

// A coordinator away at first: the worker retries, reports it unreachable,
// then reachable once a lease succeeds; one that refuses this engine ends
// Run() with its error.
TEST(WorkerTest, RetriesAnAbsentCoordinatorAndStopsOnARefusal) {
  FakeCoordinator fake;
  fake.set_lease_answers({absl::UnavailableError("connection refused"),
                          absl::UnavailableError("connection refused"), absl::OkStatus(),
                          absl::FailedPreconditionError("engine version mismatch")});
  std::vector<bool> reachability;  // only Run()'s thread writes it
  WorkerOptions options = TestOptions();
  options.on_reachability = [&reachability](bool up) { reachability.push_back(up); };
  RunningWorker running(options, &fake);
  running.Start();
  const absl::Status status = running.Join();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;
  EXPECT_EQ(fake.calls().leases.size(), 4u);
  EXPECT_EQ(reachability, std::vector<bool>({false, true, false}));
}

}  // namespace
}  // namespace clpsweep::worker
