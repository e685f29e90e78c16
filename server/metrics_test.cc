#include "server/metrics.h"

#include <gtest/gtest.h>
#include <httplib.h>

#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "server/clock.h"
#include "server/metrics_http.h"

namespace clpsweep::server {
namespace {

TEST(ActivityTest, CountsSinceStartAndRatesOverTheWindow) {
  FakeClock clock(1000.0);
  Activity activity(&clock, /*window_s=*/10);
  activity.ResultsIngested(30);
  activity.JobsLeased(3);
  clock.Advance(5);  // uptime 5 s, shorter than the window: rate over the uptime
  ActivitySnapshot s = activity.Snapshot();
  EXPECT_EQ(s.results_ingested, 30);
  EXPECT_EQ(s.jobs_leased, 3);
  EXPECT_DOUBLE_EQ(s.uptime_s, 5);
  EXPECT_DOUBLE_EQ(s.results_per_s, 30.0 / 5);
  EXPECT_DOUBLE_EQ(s.jobs_per_s, 3.0 / 5);

  clock.Advance(10);  // t = 1015: the first batch left the window
  activity.ResultsIngested(20);
  s = activity.Snapshot();
  EXPECT_EQ(s.results_ingested, 50);       // the total keeps everything
  EXPECT_DOUBLE_EQ(s.results_per_s, 2.0);  // 20 over the 10 s window
  EXPECT_DOUBLE_EQ(s.jobs_per_s, 0.0);

  clock.Advance(11);
  EXPECT_DOUBLE_EQ(activity.Snapshot().results_per_s, 0.0);
}

TEST(ActivityTest, RefusedResultsAreNotIngested) {
  FakeClock clock;
  Activity activity(&clock, 60);
  activity.ResultsRefused(4);
  clock.Advance(2);
  const ActivitySnapshot s = activity.Snapshot();
  EXPECT_EQ(s.results_refused, 4);
  EXPECT_EQ(s.results_ingested, 0);
  EXPECT_DOUBLE_EQ(s.results_per_s, 0.0);
}

TEST(ActivityTest, WorkersActiveWithinTheWindowAndSeenSinceStart) {
  FakeClock clock;
  Activity activity(&clock, 30);
  activity.WorkerCall("a");
  activity.WorkerCall("b");
  clock.Advance(20);
  activity.WorkerCall("a");  // the same worker again counts once
  activity.WorkerCall("c");
  ActivitySnapshot s = activity.Snapshot();
  EXPECT_EQ(s.workers_seen, 3);
  EXPECT_EQ(s.workers_active, 3);
  clock.Advance(15);  // b's last call is 35 s old
  s = activity.Snapshot();
  EXPECT_EQ(s.workers_seen, 3);
  EXPECT_EQ(s.workers_active, 2);
  clock.Advance(60);
  EXPECT_EQ(activity.Snapshot().workers_active, 0);
}

TEST(ActivityTest, WorkersListEachWithItsLastCallWorkAndRate) {
  FakeClock clock;
  Activity activity(&clock, 30);
  activity.WorkerCall("a");
  activity.WorkerWork("a", 2, 0);
  clock.Advance(5);
  activity.WorkerCall("b");
  activity.WorkerWork("b", 1, 0);
  activity.WorkerCall("a");
  activity.WorkerWork("a", 0, 12);
  clock.Advance(10);
  activity.WorkerCall("b");
  activity.WorkerWork("b", 0, 3);
  std::vector<WorkerActivity> workers = activity.Workers();
  ASSERT_EQ(workers.size(), 2u);
  EXPECT_EQ(workers[0].worker_id, "b");  // the most recent call first
  EXPECT_DOUBLE_EQ(workers[0].last_call_at, clock.Now());
  EXPECT_EQ(workers[0].jobs_leased, 1);
  EXPECT_EQ(workers[0].results, 3);
  EXPECT_EQ(workers[1].worker_id, "a");
  EXPECT_EQ(workers[1].jobs_leased, 2);
  EXPECT_EQ(workers[1].results, 12);
  // 15 s of uptime, shorter than the window: 12 results over 15 s.
  EXPECT_DOUBLE_EQ(workers[1].results_per_s, 12.0 / 15.0);
  clock.Advance(40);  // a's results are now outside the 30 s window
  workers = activity.Workers();
  EXPECT_DOUBLE_EQ(workers[1].results_per_s, 0.0);
  EXPECT_EQ(workers[1].results, 12);
}

// Parses the text exposition format: sample name -> value, checking that
// every sample belongs to a family announced by # HELP and # TYPE first.
std::map<std::string, double> ParseExposition(const std::string& text) {
  std::map<std::string, double> samples;
  std::set<std::string> helped, typed;
  const std::regex sample(R"(^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{[^}]*\})? (\S+)$)");
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("# HELP ", 0) == 0) {
      helped.insert(line.substr(7, line.find(' ', 7) - 7));
      continue;
    }
    if (line.rfind("# TYPE ", 0) == 0) {
      const std::string rest = line.substr(7);
      const std::string name = rest.substr(0, rest.find(' '));
      const std::string type = rest.substr(rest.find(' ') + 1);
      EXPECT_TRUE(type == "gauge" || type == "counter") << line;
      if (type == "counter") {
        EXPECT_TRUE(name.ends_with("_total")) << line;
      }
      typed.insert(name);
      continue;
    }
    std::smatch m;
    EXPECT_TRUE(std::regex_match(line, m, sample)) << "not a sample line: " << line;
    if (m.empty()) continue;
    EXPECT_TRUE(helped.count(m[1]) && typed.count(m[1])) << "no HELP/TYPE before " << line;
    samples[m[1].str() + m[2].str()] = std::stod(m[3]);
  }
  return samples;
}

CoordinatorStats SomeStats() {
  CoordinatorStats stats;
  stats.store.jobs_queued = 7;
  stats.store.jobs_leased = 2;
  stats.store.jobs_done = 40;
  stats.store.jobs_failed = 1;
  stats.store.leases_expired = 3;
  stats.store.results = 95;
  stats.activity.results_ingested = 80;
  stats.activity.results_refused = 2;
  stats.activity.jobs_leased = 45;
  stats.activity.results_per_s = 12.5;
  stats.activity.workers_active = 2;
  stats.activity.workers_seen = 5;
  stats.activity.window_s = 60;
  stats.activity.started_at = 1.7e9;
  stats.engine_version = "clpsweep-engine/\"1\"";
  return stats;
}

TEST(PrometheusTest, EveryFigureIsAWellFormedSample) {
  const std::map<std::string, double> samples = ParseExposition(RenderPrometheus(SomeStats()));
  EXPECT_EQ(samples.at("clpsweep_jobs{state=\"queued\"}"), 7);
  EXPECT_EQ(samples.at("clpsweep_jobs{state=\"leased\"}"), 2);
  EXPECT_EQ(samples.at("clpsweep_jobs{state=\"done\"}"), 40);
  EXPECT_EQ(samples.at("clpsweep_jobs{state=\"failed\"}"), 1);
  EXPECT_EQ(samples.at("clpsweep_leases_expired_total"), 3);
  EXPECT_EQ(samples.at("clpsweep_results_stored"), 95);
  EXPECT_EQ(samples.at("clpsweep_results_ingested_total"), 80);
  EXPECT_EQ(samples.at("clpsweep_results_refused_total"), 2);
  EXPECT_EQ(samples.at("clpsweep_jobs_leased_total"), 45);
  EXPECT_EQ(samples.at("clpsweep_results_per_second"), 12.5);
  EXPECT_EQ(samples.at("clpsweep_workers_active"), 2);
  EXPECT_EQ(samples.at("clpsweep_workers_seen"), 5);
  EXPECT_EQ(samples.at("clpsweep_start_time_seconds"), 1.7e9);
  // The label value is escaped, so the quote inside does not end it.
  EXPECT_EQ(samples.at("clpsweep_build_info{engine_version=\"clpsweep-engine/\\\"1\\\"\"}"), 1);
}

TEST(MetricsHttpTest, ServesTheRenderedTextAndA503OnError) {
  bool fail = false;
  absl::StatusOr<std::unique_ptr<MetricsHttpServer>> server =
      StartMetricsHttp("127.0.0.1:0", [&]() -> absl::StatusOr<std::string> {
        if (fail) return absl::UnavailableError("database is locked");
        return RenderPrometheus(SomeStats());
      });
  ASSERT_TRUE(server.ok()) << server.status();
  httplib::Client client("127.0.0.1", (*server)->port());
  httplib::Result got = client.Get("/metrics");
  ASSERT_TRUE(got) << httplib::to_string(got.error());
  EXPECT_EQ(got->status, 200);
  EXPECT_EQ(got->get_header_value("Content-Type"), "text/plain; version=0.0.4; charset=utf-8");
  EXPECT_EQ(got->body, RenderPrometheus(SomeStats()));
  fail = true;
  got = client.Get("/metrics");
  ASSERT_TRUE(got);
  EXPECT_EQ(got->status, 503);
  EXPECT_EQ(got->body, "database is locked\n");
  got = client.Get("/nothing");
  ASSERT_TRUE(got);
  EXPECT_EQ(got->status, 404);
}

// With a handler: /metrics stays the exposition, everything else is the
// handler's (method, path, decoded query, lower-case headers, body), and a
// body past the bound is refused before the handler sees it.
TEST(MetricsHttpTest, HandsEverythingButMetricsToTheHandler) {
  HttpListenOptions options;
  options.listen = "127.0.0.1:0";
  options.render_metrics = []() -> absl::StatusOr<std::string> { return std::string("m 1\n"); };
  options.max_request_bytes = 1000;
  options.handler = [](const HttpRequest& request) {
    HttpResponse response;
    response.status = 201;
    response.content_type = "application/json";
    auto q = request.query.find("x");
    response.body = request.method + " " + request.path + " " +
                    (q == request.query.end() ? "" : q->second) + " " +
                    (request.headers.count("x-thing") ? request.headers.at("x-thing") : "") +
                    " " + request.body;
    response.headers.emplace_back("X-Seen", "yes");
    return response;
  };
  absl::StatusOr<std::unique_ptr<MetricsHttpServer>> server = StartHttp(options);
  ASSERT_TRUE(server.ok()) << server.status();
  httplib::Client client("127.0.0.1", (*server)->port());
  httplib::Result got = client.Get("/metrics");
  ASSERT_TRUE(got);
  EXPECT_EQ(got->body, "m 1\n");
  got = client.Get("/api/v1/a%20b?x=%23%201", {{"X-Thing", "T"}});
  ASSERT_TRUE(got);
  EXPECT_EQ(got->status, 201);
  EXPECT_EQ(got->body, "GET /api/v1/a b # 1 T ");
  EXPECT_EQ(got->get_header_value("X-Seen"), "yes");
  got = client.Post("/login", "hello", "text/plain");
  ASSERT_TRUE(got);
  EXPECT_EQ(got->body, "POST /login   hello");
  got = client.Post("/login", std::string(2000, 'a'), "text/plain");
  ASSERT_TRUE(got);
  EXPECT_EQ(got->status, 413);
  options.tls_cert_file = "/nonexistent.pem";
  EXPECT_EQ(StartHttp(options).status().code(), absl::StatusCode::kInvalidArgument);
  options.tls_key_file = "/nonexistent.key";
  EXPECT_EQ(StartHttp(options).status().code(), absl::StatusCode::kUnavailable);
}

// Where the dashboard is on by default.
TEST(MetricsHttpTest, LoopbackAddresses) {
  for (const char* yes : {"127.0.0.1:9461", "127.1.2.3:80", "[::1]:9461", "localhost:1",
                          "LOCALHOST:1"}) {
    EXPECT_TRUE(IsLoopbackAddress(yes)) << yes;
  }
  for (const char* no : {"0.0.0.0:9461", "10.0.0.1:80", "[::]:9461", "example.org:80",
                         "128.0.0.1:1", "localhost.evil.example:1", ":9461"}) {
    EXPECT_FALSE(IsLoopbackAddress(no)) << no;
  }
}

TEST(MetricsHttpTest, RefusesBadAndTakenAddresses) {
  auto render = []() -> absl::StatusOr<std::string> { return std::string(); };
  for (const char* bad : {"9461", ":9461", "localhost:", "localhost:x", "localhost:70000"}) {
    absl::StatusOr<std::unique_ptr<MetricsHttpServer>> server = StartMetricsHttp(bad, render);
    EXPECT_EQ(server.status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
  absl::StatusOr<std::unique_ptr<MetricsHttpServer>> first =
      StartMetricsHttp("127.0.0.1:0", render);
  ASSERT_TRUE(first.ok());
  absl::StatusOr<std::unique_ptr<MetricsHttpServer>> second =
      StartMetricsHttp("127.0.0.1:" + std::to_string((*first)->port()), render);
  EXPECT_EQ(second.status().code(), absl::StatusCode::kUnavailable);
}

}  // namespace
}  // namespace clpsweep::server
