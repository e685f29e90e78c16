// The worker's logic against a fake coordinator (worker/connection.h): what
// it leases, runs, uploads, renews and hands back, and how it stops.
#include "worker/worker.h"

#include <google/protobuf/util/message_differencer.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "engine/lockstep.h"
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
  std::vector<v1::CompleteJobRequest> uploads;    // every attempt, a job each
  std::vector<v1::CompleteJobRequest> completed;  // those answered OK
  std::vector<int> batches;                       // jobs in each CompleteJobs call
  int single_uploads = 0;                         // CompleteJob calls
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
  // An older coordinator: CompleteJobs is UNIMPLEMENTED, jobs come one by
  // one.
  void set_without_complete_jobs() { without_complete_jobs_ = true; }
  // Decides each job's answer from the job and the calls so far, in place
  // of set_upload_answer's.
  void set_job_answer(std::function<absl::Status(const v1::CompleteJobRequest&, const Calls&)> f) {
    job_answer_ = std::move(f);
  }
  // Called at the start of each CompleteJobs call, outside the fake's lock,
  // with how many calls came before it.
  void set_before_upload(std::function<void(int)> f) { before_upload_ = std::move(f); }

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
      // As the store leases (server/store.h): whole jobs, up to max_jobs,
      // no more than max_points points unless the first job alone has more.
      int points = 0;
      for (int i = 0; i < request.max_jobs() && !offered_.empty(); ++i) {
        const int n = offered_.front().points_size();
        if (request.max_points() > 0 && i > 0 && points + n > request.max_points()) break;
        points += n;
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
    ++calls_.single_uploads;
    return UploadLocked(request);
  }

  // Each job answered as its own upload would be.
  absl::Status CompleteJobs(const v1::CompleteJobsRequest& request,
                            v1::CompleteJobsResponse* response) override {
    if (before_upload_) before_upload_(upload_calls_++);
    std::lock_guard<std::mutex> lock(mutex_);
    if (without_complete_jobs_) return absl::UnimplementedError("no CompleteJobs here");
    calls_.batches.push_back(request.jobs_size());
    for (const v1::CompleteJobRequest& job : request.jobs()) {
      const absl::Status answer = UploadLocked(job);
      v1::JobOutcome* outcome = response->add_outcomes();
      outcome->set_job_id(job.job_id());
      outcome->set_code(static_cast<int>(answer.code()));
      outcome->set_message(std::string(answer.message()));
    }
    return absl::OkStatus();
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
  bool without_complete_jobs_ = false;
  std::function<absl::Status(const v1::CompleteJobRequest&, const Calls&)> job_answer_;
  std::function<void(int)> before_upload_;
  std::atomic<int> upload_calls_{0};

  absl::Status UploadLocked(const v1::CompleteJobRequest& request) {
    const absl::Status answer = job_answer_      ? job_answer_(request, calls_)
                                : upload_answer_ ? upload_answer_(calls_)
                                                 : absl::OkStatus();
    calls_.uploads.push_back(request);
    if (answer.ok()) calls_.completed.push_back(request);
    changed_.notify_all();
    return answer;
  }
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

// A job of `spec`'s points at these coordinates, each under the key the
// engine gives it.
v1::Job JobOf(int64_t job_id, const v1::SweepSpec& spec,
              const std::vector<v1::PointCoordinates>& points) {
  v1::Job job;
  job.set_job_id(job_id);
  job.set_lease_token(100 + job_id);
  job.set_sweep_id(1);
  *job.mutable_spec() = spec;
  for (const v1::PointCoordinates& at : points) {
    v1::PointJob* point = job.add_points();
    *point->mutable_coordinates() = at;
    absl::StatusOr<engine::PointSpec> point_spec = wire::PointSpecFromProto(spec, at);
    EXPECT_TRUE(point_spec.ok()) << point_spec.status();
    if (point_spec.ok()) point->set_key(engine::PointKey(*point_spec));
  }
  return job;
}

v1::PointCoordinates At(int64_t index, double r, double rho, double w0, int robot_index = 0,
                        int resolver_index = 0) {
  v1::PointCoordinates at;
  at.set_index(index);
  at.set_r(r);
  at.set_rho(rho);
  at.set_w0(w0);
  at.set_robot_index(robot_index);
  at.set_resolver_index(resolver_index);
  return at;
}

// A job of the tiny sweep's points at these r values (r = 2.95 is out of
// the 3R arm's reach).
v1::Job MakeJob(int64_t job_id, const std::vector<double>& r) {
  std::vector<v1::PointCoordinates> points;
  for (size_t i = 0; i < r.size(); ++i) points.push_back(At(static_cast<int64_t>(i), r[i], 0.1, 1));
  return JobOf(job_id, TinySpec(), points);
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
    absl::Status CompleteJobs(const v1::CompleteJobsRequest& q,
                              v1::CompleteJobsResponse* r) override {
      return fake_->CompleteJobs(q, r);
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

// The jobs done while an upload is on the wire go out together in the next
// CompleteJobs call, each answered on its own: here one is refused as stale
// (dropped, never sent again), one fails to land once (sent again, alone),
// and the rest land at once.
TEST(WorkerTest, UploadsTheJobsDoneMeanwhileInOneCallEachAnsweredAlone) {
  FakeCoordinator fake;
  std::vector<v1::Job> jobs;
  for (int64_t id = 1; id <= 5; ++id) jobs.push_back(MakeJob(id, {0.5}));
  fake.Offer(jobs);
  // The first call is slow, so the other four jobs are done before it returns.
  fake.set_before_upload([](int before) {
    if (before == 0) std::this_thread::sleep_for(std::chrono::milliseconds(500));
  });
  fake.set_job_answer([](const v1::CompleteJobRequest& job, const Calls& c) -> absl::Status {
    if (job.job_id() == 2) return absl::FailedPreconditionError("lease 102 is not current");
    if (job.job_id() == 3 && CountJob(c.uploads, 3) == 0) {
      return absl::UnavailableError("the disk is full for now");
    }
    return absl::OkStatus();
  });
  RunningWorker running(TestOptions(), &fake);
  running.Start();
  ASSERT_TRUE(fake.WaitFor([](const Calls& c) { return c.completed.size() == 4; }));
  EXPECT_TRUE(running.StopAndJoin().ok());
  const Calls calls = fake.calls();
  EXPECT_EQ(calls.single_uploads, 0);
  int sent = 0;
  for (int n : calls.batches) sent += n;
  EXPECT_EQ(sent, 6);  // every job once, and job 3 again
  EXPECT_LT(calls.batches.size(), 6u) << "no call carried two jobs";
  for (int64_t id : {1, 4, 5}) {
    EXPECT_EQ(CountJob(calls.uploads, id), 1) << id;
    EXPECT_EQ(CountJob(calls.completed, id), 1) << id;
  }
  EXPECT_EQ(CountJob(calls.uploads, 2), 1);  // refused: not sent again
  EXPECT_EQ(CountJob(calls.completed, 2), 0);
  EXPECT_EQ(CountJob(calls.uploads, 3), 2);
  EXPECT_EQ(CountJob(calls.completed, 3), 1);
  EXPECT_EQ(running.worker().stats().jobs_done.load(), 4);
  EXPECT_EQ(running.worker().stats().jobs_refused.load(), 1);
}

// A coordinator without CompleteJobs (an older build) gets the jobs one
// CompleteJob at a time, from the first refusal on, and every job lands.
TEST(WorkerTest, UploadsOneJobACallToACoordinatorWithoutCompleteJobs) {
  FakeCoordinator fake;
  fake.set_without_complete_jobs();
  std::vector<v1::Job> jobs;
  for (int64_t id = 1; id <= 3; ++id) jobs.push_back(MakeJob(id, {0.5}));
  fake.Offer(jobs);
  RunningWorker running(TestOptions(), &fake);
  running.Start();
  ASSERT_TRUE(fake.WaitFor([](const Calls& c) { return c.completed.size() == 3; }));
  EXPECT_TRUE(running.StopAndJoin().ok());
  const Calls calls = fake.calls();
  EXPECT_TRUE(calls.batches.empty());
  EXPECT_EQ(calls.single_uploads, 3);
  for (int64_t id = 1; id <= 3; ++id) EXPECT_EQ(CountJob(calls.completed, id), 1) << id;
  EXPECT_EQ(running.worker().stats().jobs_done.load(), 3);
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

// The bits of a result as uploaded: its wire form, NaNs and all.
std::string Bits(const v1::PointResult& result) { return result.SerializeAsString(); }

// What an honest worker uploads for each of the jobs' points, by job id.
std::map<int64_t, std::vector<std::string>> ExpectedBits(const std::vector<v1::Job>& jobs) {
  std::map<int64_t, std::vector<std::string>> expected;
  for (const v1::Job& job : jobs) {
    for (int i = 0; i < job.points_size(); ++i) {
      expected[job.job_id()].push_back(Bits(Expected(job, i)));
    }
  }
  return expected;
}

// Every job uploaded once, each point's result the engine's bits (RunPoint),
// in the job's order; nothing handed back.
void ExpectEveryJobUploadedOnceWithRunPointsBits(
    const Calls& calls, const std::map<int64_t, std::vector<std::string>>& expected) {
  EXPECT_EQ(calls.uploads.size(), expected.size());
  ASSERT_EQ(calls.completed.size(), expected.size());
  EXPECT_TRUE(calls.fails.empty());
  for (const auto& [id, bits] : expected) {
    ASSERT_EQ(CountJob(calls.completed, id), 1) << "job " << id;
  }
  for (const v1::CompleteJobRequest& done : calls.completed) {
    const std::vector<std::string>& bits = expected.at(done.job_id());
    ASSERT_EQ(done.results_size(), static_cast<int>(bits.size())) << "job " << done.job_id();
    for (int i = 0; i < done.results_size(); ++i) {
      EXPECT_EQ(Bits(done.results(i)), bits[i])
          << "job " << done.job_id() << " point " << i << ": "
          << v1::PointStatus_Name(done.results(i).status()) << " " << done.results(i).error();
    }
  }
}

// The arms the lockstep kernel keeps apart (joint count, GP or not): 2R, 3R,
// 4R and 7R, links of 1 m, each under CLP and GP, with a loose settling
// rule (as engine/lockstep_test.cc's mixed points) so that the transients
// end at different cycles and lanes take new points mid-run.
v1::SweepSpec MixedSpec() {
  v1::SweepSpec spec;
  spec.set_name("mixed");
  for (int k : {2, 3, 4, 7}) spec.add_robots()->set_joints(k);
  spec.add_resolvers()->set_kind(v1::RESOLVER_CLP);
  v1::ResolverSpec* gp = spec.add_resolvers();
  gp->set_kind(v1::RESOLVER_GP);
  gp->set_gp_gain(0.05);
  spec.mutable_r()->add_values(0.5);
  spec.mutable_rho()->add_values(0.1);
  spec.set_cycles(6);
  spec.set_transient(v1::TRANSIENT_MODE_SETTLE);
  spec.set_settle_tol(1e-4);
  spec.set_settle_cycles(2);
  spec.set_max_transient_cycles(40);
  spec.set_stall_cycles(25);
  spec.mutable_options()->set_dim_l_blocks(3);
  return spec;
}

// Jobs of three points of MixedSpec, each job of several groups (robots
// and resolvers interleaved); a job of a 2R arm started stretched out,
// SINGULAR at its first sample, beside a point out of the tiny sweep's
// reach (FAILED) and one that runs.
std::vector<v1::Job> MixedJobs() {
  const v1::SweepSpec spec = MixedSpec();
  std::vector<v1::PointCoordinates> points;
  const int joints[] = {2, 3, 4, 7};
  for (int i = 0; i < 6; ++i) {
    for (int robot = 0; robot < 4; ++robot) {
      for (int resolver = 0; resolver < 2; ++resolver) {
        const double k = joints[robot];
        points.push_back(At(static_cast<int64_t>(points.size()), (0.3 + 0.09 * i) * k, 0.1 * k / 3,
                            6.0, robot, resolver));
      }
    }
  }
  std::vector<v1::Job> jobs;
  for (size_t at = 0; at < points.size(); at += 3) {
    jobs.push_back(JobOf(static_cast<int64_t>(jobs.size() + 1), spec,
                         {points.begin() + at, points.begin() + at + 3}));
  }
  v1::SweepSpec stretched = TinySpec();
  stretched.mutable_robots(0)->set_joints(2);
  stretched.add_q0(0);
  stretched.add_q0(0);
  jobs.push_back(JobOf(static_cast<int64_t>(jobs.size() + 1), stretched,
                       {At(0, 0.9, 0.1, 1), At(1, 1.2, 0.1, 1)}));
  jobs.push_back(MakeJob(static_cast<int64_t>(jobs.size() + 1), {2.95, 0.75}));
  return jobs;
}

// Jobs of robots of every group, some points ending early (SINGULAR at
// once, FAILED, settled at different cycles), through the lockstep lanes of
// one and of two threads and through the one-point kernel: every result is
// RunPoint's bits, every point uploaded once.
TEST(WorkerTest, MixedJobsGiveRunPointsBitsOnEveryFeed) {
  const std::vector<v1::Job> jobs = MixedJobs();
  const std::map<int64_t, std::vector<std::string>> expected = ExpectedBits(jobs);
  // The points do end at different times, for several reasons.
  std::set<int> statuses, transient_cycles;
  for (const v1::Job& job : jobs) {
    for (int i = 0; i < job.points_size(); ++i) {
      const v1::PointResult result = Expected(job, i);
      statuses.insert(result.status());
      if (result.status() == v1::POINT_STATUS_OK)
        transient_cycles.insert(result.transient_cycles());
    }
  }
  EXPECT_TRUE(statuses.count(v1::POINT_STATUS_SINGULAR));
  EXPECT_TRUE(statuses.count(v1::POINT_STATUS_FAILED));
  EXPECT_GE(transient_cycles.size(), 5u);

  struct Feed {
    int threads;
    bool lockstep;
  };
  for (const Feed feed : {Feed{1, true}, Feed{2, true}, Feed{2, false}}) {
    SCOPED_TRACE(absl::StrCat(feed.threads, " threads, lockstep ", feed.lockstep ? "on" : "off"));
    FakeCoordinator fake;
    fake.Offer(jobs);
    WorkerOptions options = TestOptions();
    options.threads = feed.threads;
    options.lockstep = feed.lockstep;
    RunningWorker running(options, &fake);
    running.Start();
    ASSERT_TRUE(fake.WaitFor([&](const Calls& c) { return c.completed.size() >= jobs.size(); }));
    EXPECT_TRUE(running.StopAndJoin().ok());
    ExpectEveryJobUploadedOnceWithRunPointsBits(fake.calls(), expected);
    int points = 0;
    for (const v1::Job& job : jobs) points += job.points_size();
    EXPECT_EQ(running.worker().stats().points_done.load(), points);
  }
}

// One thread, points of one robot: the thread's lanes are all in use at
// once (the lockstep kernel is fed from the queue, not a point at a time);
// with lockstep off, one point at a time. The same bits either way.
TEST(WorkerTest, OneThreadFillsItsLanesFromTheQueue) {
  std::vector<v1::Job> jobs;
  for (int j = 0; j < 8; ++j) jobs.push_back(MakeJob(j + 1, {0.5 + 0.1 * j, 0.55 + 0.1 * j}));
  const std::map<int64_t, std::vector<std::string>> expected = ExpectedBits(jobs);
  for (const bool lockstep : {true, false}) {
    SCOPED_TRACE(lockstep ? "lockstep" : "one point at a time");
    FakeCoordinator fake;
    fake.Offer(jobs);
    WorkerOptions options = TestOptions();
    options.threads = 1;
    options.jobs_per_thread = 8;  // every job in the first lease
    options.lockstep = lockstep;
    const int lanes = lockstep ? engine::LockstepLanes(options.lockstep_options) : 1;
    ASSERT_LE(lanes, 16);  // the 16 points fill the lanes
    RunningWorker running(options, &fake);
    running.Start();
    ASSERT_TRUE(fake.WaitFor([&](const Calls& c) { return c.completed.size() >= jobs.size(); }));
    EXPECT_TRUE(running.StopAndJoin().ok());
    ExpectEveryJobUploadedOnceWithRunPointsBits(fake.calls(), expected);
    EXPECT_EQ(running.worker().stats().max_points_in_lanes.load(), lanes);
  }
}

// With many jobs offered, the worker holds at most 2 x threads x lanes
// points not yet run, and more than its lanes (points wait for a lane that
// frees); each lease asks for no more than the room left. A job larger than
// that is leased alone.
TEST(WorkerTest, HoldsAtMostTwiceItsLanesOfPoints) {
  for (const int threads : {1, 2}) {
    WorkerOptions options = TestOptions();
    options.threads = threads;
    options.jobs_per_thread = 64;  // max_jobs is not what limits the lease
    const int cap = MaxPointsHeld(options);
    const int lanes = engine::LockstepLanes(options.lockstep_options);
    ASSERT_EQ(cap, 2 * threads * lanes);
    for (const int job_size : {3, cap + 4}) {
      SCOPED_TRACE(absl::StrCat(threads, " threads, jobs of ", job_size, " points"));
      std::vector<v1::Job> jobs;
      const int count = job_size == 3 ? 10 * cap / 3 : 3;
      for (int j = 0; j < count; ++j) {
        std::vector<double> r;
        for (int i = 0; i < job_size; ++i) r.push_back(0.4 + 0.01 * ((j * job_size + i) % 100));
        jobs.push_back(MakeJob(j + 1, r));
      }
      FakeCoordinator fake;
      fake.Offer(jobs);
      RunningWorker running(options, &fake);
      running.Start();
      ASSERT_TRUE(fake.WaitFor([&](const Calls& c) { return c.completed.size() >= jobs.size(); }));
      EXPECT_TRUE(running.StopAndJoin().ok());
      const Calls calls = fake.calls();
      ASSERT_EQ(calls.completed.size(), jobs.size());
      for (const v1::Job& job : jobs) EXPECT_EQ(CountJob(calls.completed, job.job_id()), 1);
      EXPECT_EQ(calls.leases[0].max_points(), cap);  // nothing held yet
      for (const v1::LeaseJobsRequest& lease : calls.leases) {
        EXPECT_GE(lease.max_points(), 1);
        EXPECT_LE(lease.max_points(), cap);
      }
      const int64_t held = running.worker().stats().max_points_held.load();
      if (job_size <= cap) {
        EXPECT_LE(held, cap);
        EXPECT_GT(held, threads * lanes);
      } else {
        EXPECT_EQ(held, job_size);  // one job at a time
      }
    }
  }
}

// --jobs-per-thread bounds the jobs in hand too: with one a thread, a
// thread's lanes hold one job's points at a time, and the other jobs stay
// with the coordinator (for another worker) until it is run.
TEST(WorkerTest, HoldsAtMostJobsPerThreadJobsNotYetRun) {
  std::vector<v1::Job> jobs;
  for (int j = 0; j < 6; ++j) jobs.push_back(MakeJob(j + 1, {0.5 + 0.1 * j, 0.55 + 0.1 * j}));
  FakeCoordinator fake;
  fake.Offer(jobs);
  WorkerOptions options = TestOptions();
  options.threads = 1;
  options.jobs_per_thread = 1;
  RunningWorker running(options, &fake);
  running.Start();
  ASSERT_TRUE(fake.WaitFor([&](const Calls& c) { return c.completed.size() >= jobs.size(); }));
  EXPECT_TRUE(running.StopAndJoin().ok());
  const Calls calls = fake.calls();
  for (const v1::LeaseJobsRequest& lease : calls.leases) EXPECT_EQ(lease.max_jobs(), 1);
  EXPECT_EQ(running.worker().stats().max_points_held.load(), 2);
  EXPECT_EQ(running.worker().stats().max_points_in_lanes.load(), 2);
  ASSERT_EQ(calls.completed.size(), jobs.size());
}

// A stop past the grace period while points are in lanes: the jobs not
// finished go back unrun (released), and no result is uploaded FAILED for
// the stop (the lockstep runner ends the points in its lanes "stopped
// before it finished", which the worker keeps to itself).
TEST(WorkerTest, AStopPastTheGracePeriodWithPointsInLanesHandsThemBack) {
  // 3R points whose transient runs at least 1,000 cycles of 6,283 samples.
  v1::SweepSpec spec = TinySpec();
  spec.clear_transient_cycles();
  spec.set_transient(v1::TRANSIENT_MODE_SETTLE);
  spec.set_settle_cycles(1000);
  spec.set_max_transient_cycles(1500);
  std::vector<v1::Job> jobs;
  for (int j = 0; j < 4; ++j) {
    std::vector<v1::PointCoordinates> points;
    for (int i = 0; i < 4; ++i) points.push_back(At(i, 0.5 + 0.05 * (4 * j + i), 0.1, 1));
    jobs.push_back(JobOf(j + 1, spec, points));
  }
  FakeCoordinator fake;
  fake.Offer(jobs);
  WorkerOptions options = TestOptions();
  options.threads = 1;
  options.grace_s = 0;
  RunningWorker running(options, &fake);
  running.Start();
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (running.worker().stats().max_points_in_lanes.load() < 2) {
    ASSERT_LT(std::chrono::steady_clock::now(), give_up) << "no two points in lanes";
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_TRUE(running.StopAndJoin().ok());

  const Calls calls = fake.calls();
  for (const v1::CompleteJobRequest& upload : calls.uploads) {
    for (const v1::PointResult& result : upload.results()) {
      EXPECT_NE(result.status(), v1::POINT_STATUS_FAILED) << result.error();
    }
  }
  int leased = 0;
  for (const v1::Job& job : jobs) {
    const int released =
        std::count_if(calls.fails.begin(), calls.fails.end(),
                      [&](const v1::FailJobRequest& f) { return f.job_id() == job.job_id(); });
    if (released + CountJob(calls.uploads, job.job_id()) == 0) continue;  // never leased
    ++leased;
    EXPECT_EQ(released + CountJob(calls.uploads, job.job_id()), 1) << "job " << job.job_id();
  }
  EXPECT_GE(leased, 2);  // the lanes' points were of two jobs at least
  ASSERT_FALSE(calls.fails.empty());
  for (const v1::FailJobRequest& fail : calls.fails) {
    EXPECT_TRUE(fail.release());
    EXPECT_EQ(fail.error(), "worker shutting down");
  }
  EXPECT_EQ(running.worker().stats().jobs_released.load(),
            static_cast<int64_t>(calls.fails.size()));
}

TEST(WorkerTest, ParsesTheLockstepFlag) {
  WorkerOptions options;
  ASSERT_TRUE(ParseLockstepFlag("off", &options).ok());
  EXPECT_FALSE(options.lockstep);
  ASSERT_TRUE(ParseLockstepFlag("baseline", &options).ok());
  EXPECT_TRUE(options.lockstep);
  EXPECT_EQ(options.lockstep_options.isa, engine::VectorIsa::kBaseline);
  ASSERT_TRUE(ParseLockstepFlag("AUTO", &options).ok());
  EXPECT_TRUE(options.lockstep);
  EXPECT_FALSE(options.lockstep_options.isa.has_value());

  absl::Status bad = ParseLockstepFlag("fast", &options);
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("auto, off, baseline, avx2 or avx512, got 'fast'"),
            std::string::npos)
      << bad;
  EXPECT_TRUE(options.lockstep);  // unchanged by the refusal
  for (const engine::VectorIsa isa : {engine::VectorIsa::kAvx2, engine::VectorIsa::kAvx512}) {
    const absl::Status s = ParseLockstepFlag(engine::VectorIsaName(isa), &options);
    if (engine::VectorIsaSupported(isa)) {
      EXPECT_TRUE(s.ok()) << s;
      EXPECT_EQ(options.lockstep_options.isa, isa);
    } else {
      EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
      EXPECT_NE(s.message().find("this CPU does not run"), std::string::npos) << s;
    }
  }
}

// Options Run() cannot work with end it before any call.
TEST(WorkerTest, RefusesBadOptionsBeforeLeasing) {
  WorkerOptions options = TestOptions();
  options.lockstep_options.groups = 3;
  EXPECT_EQ(ValidateWorkerOptions(options).code(), absl::StatusCode::kInvalidArgument);
  FakeCoordinator fake;
  fake.Offer({MakeJob(1, {0.5})});
  RunningWorker running(options, &fake);
  running.Start();
  const absl::Status status = running.Join();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_NE(status.message().find("lockstep: lockstep groups must be"), std::string::npos)
      << status;
  EXPECT_TRUE(fake.calls().leases.empty());

  options = TestOptions();
  options.jobs_per_thread = 0;
  EXPECT_EQ(ValidateWorkerOptions(options).code(), absl::StatusCode::kInvalidArgument);
  options = TestOptions();
  options.lockstep = false;
  options.lockstep_options.groups = 3;  // not used with lockstep off
  EXPECT_TRUE(ValidateWorkerOptions(options).ok());
}

}  // namespace
}  // namespace clpsweep::worker
