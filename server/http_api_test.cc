// The dashboard's JSON API over an in-memory store and a fake clock: every
// route, its auth, its errors, its headers, and its agreement with the gRPC
// reads of the same coordinator (served in-process on a loopback port).
#include "server/http_api.h"

#include <google/protobuf/util/json_util.h>
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/map.h"
#include "client/map_plane.h"
#include "client/refine.h"
#include "clpsweep/v1/clpsweep.grpc.pb.h"
#include "engine/point.h"
#include "engine/version.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "proto/convert.h"
#include "server/clock.h"
#include "server/honest_completion_test_util.h"
#include "server/service.h"
#include "server/store.h"

namespace clpsweep::server {
namespace {

using nlohmann::json;

constexpr char kClient[] = "client-token-0123456789abcdef";
constexpr char kWorker[] = "worker-token-0123456789abcdef";
// A sweep name a page must show as text.
constexpr char kHostileName[] = "<script>window.pwned=1</script><img src=x onerror=alert(1)>";

// 3R and 4R arms at five r (4 points each for the boundary's split), one
// point a job, so that the tests choose which points have results.
v1::SweepSpec Spec() {
  v1::SweepSpec spec;
  spec.set_name(kHostileName);
  spec.add_robots()->set_joints(3);
  spec.add_robots()->set_joints(4);
  spec.add_resolvers()->set_kind(v1::RESOLVER_CLP);
  for (double r : {0.5, 0.75, 1.0, 1.25, 1.5}) spec.mutable_r()->add_values(r);
  spec.mutable_rho()->add_values(0.1);
  spec.set_cycles(5);
  spec.set_transient_cycles(1);
  spec.set_points_per_job(1);
  spec.add_analyses(v1::ANALYSIS_DIMENSIONS);
  spec.add_analyses(v1::ANALYSIS_SPECTRUM);
  spec.add_analyses(v1::ANALYSIS_PHASE_PLANE);
  return spec;
}

json ProtoJson(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string text;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(m, &text, options).ok());
  return json::parse(text);
}

std::string HeaderOf(const HttpResponse& r, const std::string& name) {
  for (const auto& [k, v] : r.headers) {
    if (k == name) return v;
  }
  return "";
}

class HttpApiTest : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<std::unique_ptr<Store>> store = OpenSqliteStore(":memory:", {});
    ASSERT_TRUE(store.ok()) << store.status();
    store_ = *std::move(store);
    coordinator_ = std::make_unique<Coordinator>(store_.get(), &clock_, CoordinatorOptions{});
    dashboard_ = std::make_unique<Dashboard>(
        coordinator_.get(), &clock_,
        DashboardOptions{.client_token = kClient, .worker_token = kWorker});
    ServerOptions options;
    options.listen = "127.0.0.1:0";
    options.client_token = kClient;
    options.worker_token = kWorker;
    absl::StatusOr<std::unique_ptr<RunningServer>> server =
        StartServer(coordinator_.get(), options);
    ASSERT_TRUE(server.ok()) << server.status();
    grpc_ = *std::move(server);
    stub_ = v1::SweepService::NewStub(grpc::CreateChannel(absl::StrCat("127.0.0.1:", grpc_->port()),
                                                          grpc::InsecureChannelCredentials()));
    absl::StatusOr<SweepInfo> info = coordinator_->Submit(Spec());
    ASSERT_TRUE(info.ok()) << info.status();
    sweep_ = info->id;
  }

  // Leases `jobs` jobs for worker w1 and completes them with the engine's
  // results (index order: the 3R points first).
  void Compute(int jobs) {
    absl::StatusOr<Leases> leased =
        coordinator_->Lease({"w1", std::string(engine::EngineVersion()), jobs});
    ASSERT_TRUE(leased.ok()) << leased.status();
    for (const LeasedJob& job : leased->jobs) {
      ASSERT_TRUE(coordinator_->Complete(HonestCompletion(job, "w1")).ok());
    }
    clock_.Advance(1);
  }

  static HttpRequest Request(const std::string& method, const std::string& target,
                             const std::string& bearer) {
    HttpRequest request;
    request.method = method;
    const size_t q = target.find('?');
    request.path = target.substr(0, q);
    if (q != std::string::npos) {
      for (absl::string_view pair : absl::StrSplit(target.substr(q + 1), '&')) {
        std::vector<std::string> kv = absl::StrSplit(pair, absl::MaxSplits('=', 1));
        request.query.emplace(kv[0], kv.size() > 1 ? kv[1] : "");
      }
    }
    if (!bearer.empty()) request.headers["authorization"] = "Bearer " + bearer;
    return request;
  }

  HttpResponse Get(const std::string& target, const std::string& bearer = kClient) {
    return dashboard_->Handle(Request("GET", target, bearer));
  }

  json GetJson(const std::string& target) {
    HttpResponse r = Get(target);
    EXPECT_EQ(r.status, 200) << target << ": " << r.body;
    EXPECT_EQ(r.content_type, "application/json; charset=utf-8");
    return json::parse(r.body, nullptr, false);
  }

  std::unique_ptr<grpc::ClientContext> Context() {
    auto context = std::make_unique<grpc::ClientContext>();
    context->AddMetadata("authorization", absl::StrCat("Bearer ", kClient));
    return context;
  }

  std::string Base() const { return absl::StrCat("/api/v1/sweeps/", sweep_); }

  FakeClock clock_;
  std::unique_ptr<Store> store_;
  std::unique_ptr<Coordinator> coordinator_;
  std::unique_ptr<Dashboard> dashboard_;
  std::unique_ptr<RunningServer> grpc_;
  std::unique_ptr<v1::SweepService::Stub> stub_;
  int64_t sweep_ = 0;
};

std::vector<std::string> Routes(int64_t sweep) {
  const std::string base = absl::StrCat("/api/v1/sweeps/", sweep);
  return {"/api/v1/sweeps",   base,
          base + "/status",   base + "/surface?metric=dim_l&x=r",
          base + "/fits",     base + "/boundaries",
          base + "/points/0", "/api/v1/stats",
          "/api/v1/workers"};
}

TEST_F(HttpApiTest, EveryRouteNeedsTheClientToken) {
  for (const std::string& route : Routes(sweep_)) {
    SCOPED_TRACE(route);
    EXPECT_EQ(Get(route).status, 200) << Get(route).body;
    for (const std::string& wrong : {std::string(), std::string("not-the-token-0123456789")}) {
      HttpResponse r = Get(route, wrong);
      EXPECT_EQ(r.status, 401);
      json body = json::parse(r.body);
      EXPECT_EQ(body["error"]["code"], "UNAUTHENTICATED");
      EXPECT_FALSE(body["error"]["message"].get<std::string>().empty());
    }
    // The worker role is refused as the gRPC SweepService refuses it.
    HttpResponse worker = Get(route, kWorker);
    EXPECT_EQ(worker.status, 403);
    EXPECT_EQ(json::parse(worker.body)["error"]["code"], "PERMISSION_DENIED");
    HttpRequest basic = Request("GET", route, "");
    basic.headers["authorization"] = std::string("Basic ") + kClient;
    EXPECT_EQ(dashboard_->Handle(basic).status, 401);
  }
  // The pages answer the login page without a token, the page with one.
  for (const std::string page : {"/", "/sweep", "/point", "/workers"}) {
    HttpResponse anonymous = Get(page, "");
    EXPECT_EQ(anonymous.status, 401) << page;
    EXPECT_NE(anonymous.body.find("id=\"login-page\""), std::string::npos) << page;
    HttpResponse signed_in = Get(page);
    EXPECT_EQ(signed_in.status, 200) << page;
    EXPECT_EQ(signed_in.body.find("id=\"login-page\""), std::string::npos) << page;
    EXPECT_EQ(signed_in.content_type, "text/html; charset=utf-8");
  }
  // Scripts, styles and the login page hold no data: served to anyone.
  for (const std::string file :
       {"/static/common.js", "/static/uplot.iife.min.js", "/static/uplot.min.css", "/login"}) {
    EXPECT_EQ(Get(file, "").status, 200) << file;
  }
  EXPECT_EQ(Get("/static/index.html", "").status, 404);  // pages only through their routes
  EXPECT_EQ(Get("/static/../server/http_api.cc", "").status, 404);
}

TEST_F(HttpApiTest, LoginSetsAnHttpOnlyStrictCookieThatSignsInUntilLogout) {
  auto login = [&](const std::string& body, const std::string& origin = "") {
    HttpRequest r = Request("POST", "/api/v1/login", "");
    r.headers["content-type"] = "application/json";
    r.headers["host"] = "127.0.0.1:8080";
    if (!origin.empty()) r.headers["origin"] = origin;
    r.body = body;
    return dashboard_->Handle(r);
  };
  EXPECT_EQ(login(R"({"token": "wrong-token-0123456789abcdef"})").status, 401);
  EXPECT_EQ(login(R"({"token": ")" + std::string(kWorker) + R"("})").status, 403);
  EXPECT_EQ(login("token=" + std::string(kClient)).status, 400);
  EXPECT_EQ(login(R"({"token": 7})").status, 400);
  // Another origin cannot sign a browser in.
  EXPECT_EQ(login(R"({"token": ")" + std::string(kClient) + R"("})", "http://evil.example").status,
            403);
  HttpRequest form = Request("POST", "/api/v1/login", "");
  form.headers["content-type"] = "application/x-www-form-urlencoded";
  form.body = R"({"token": ")" + std::string(kClient) + R"("})";
  EXPECT_EQ(dashboard_->Handle(form).status, 400);

  HttpResponse ok =
      login(R"({"token": ")" + std::string(kClient) + R"("})", "http://127.0.0.1:8080");
  ASSERT_EQ(ok.status, 200) << ok.body;
  const std::string cookie = HeaderOf(ok, "Set-Cookie");
  EXPECT_TRUE(absl::StrContains(cookie, "HttpOnly")) << cookie;
  EXPECT_TRUE(absl::StrContains(cookie, "SameSite=Strict")) << cookie;
  EXPECT_FALSE(absl::StrContains(cookie, "Secure")) << cookie;  // plain HTTP here
  EXPECT_FALSE(absl::StrContains(cookie, kClient)) << "the token itself is not the cookie";
  const std::string session = cookie.substr(0, cookie.find(';'));

  HttpRequest with_cookie = Request("GET", "/api/v1/sweeps", "");
  with_cookie.headers["cookie"] = "other=1; " + session;
  EXPECT_EQ(dashboard_->Handle(with_cookie).status, 200);
  HttpRequest page = Request("GET", "/", "");
  page.headers["cookie"] = session;
  EXPECT_EQ(dashboard_->Handle(page).status, 200);
  HttpRequest forged = with_cookie;
  forged.headers["cookie"] = "clpsweep_session=" + std::string(64, 'a');
  EXPECT_EQ(dashboard_->Handle(forged).status, 401);

  HttpRequest logout = Request("POST", "/api/v1/logout", "");
  logout.headers["cookie"] = session;
  HttpResponse out = dashboard_->Handle(logout);
  EXPECT_EQ(out.status, 200);
  EXPECT_TRUE(absl::StrContains(HeaderOf(out, "Set-Cookie"), "Max-Age=0"));
  EXPECT_EQ(dashboard_->Handle(with_cookie).status, 401);

  // A session ends after its TTL.
  HttpResponse again = login(R"({"token": ")" + std::string(kClient) + R"("})");
  with_cookie.headers["cookie"] =
      HeaderOf(again, "Set-Cookie").substr(0, HeaderOf(again, "Set-Cookie").find(';'));
  EXPECT_EQ(dashboard_->Handle(with_cookie).status, 200);
  clock_.Advance(DashboardOptions{}.session_ttl_s + 1);
  EXPECT_EQ(dashboard_->Handle(with_cookie).status, 401);
}

TEST_F(HttpApiTest, TheOneTimeSecretSignsInOnceAndExpires) {
  const std::string secret = dashboard_->IssueLoginSecret(60);
  HttpResponse first = Get("/login?once=" + secret, "");
  EXPECT_EQ(first.status, 303);
  EXPECT_EQ(HeaderOf(first, "Location"), "/");
  const std::string cookie = HeaderOf(first, "Set-Cookie");
  EXPECT_TRUE(absl::StrContains(cookie, "HttpOnly; SameSite=Strict")) << cookie;
  HttpRequest page = Request("GET", "/", "");
  page.headers["cookie"] = cookie.substr(0, cookie.find(';'));
  EXPECT_EQ(dashboard_->Handle(page).status, 200);
  // Used once: the second visit gets the login page.
  HttpResponse second = Get("/login?once=" + secret, "");
  EXPECT_EQ(second.status, 401);
  EXPECT_NE(second.body.find("id=\"login-page\""), std::string::npos);
  const std::string late = dashboard_->IssueLoginSecret(60);
  clock_.Advance(61);
  EXPECT_EQ(Get("/login?once=" + late, "").status, 401);
  EXPECT_EQ(Get("/login?once=guess", "").status, 401);
}

TEST_F(HttpApiTest, SweepsStatusSpecAndStatsAgreeWithTheGrpcReads) {
  Compute(3);
  v1::ListSweepsRequest list_request;
  v1::ListSweepsResponse list;
  ASSERT_TRUE(stub_->ListSweeps(Context().get(), list_request, &list).ok());
  json sweeps = GetJson("/api/v1/sweeps");
  ASSERT_EQ(sweeps["sweeps"].size(), 1u);
  json status = sweeps["sweeps"][0];
  // Rate and ETA: 3 computed results in the 1 s since the sweep began, 7
  // points left at 3 a second.
  EXPECT_DOUBLE_EQ(status["rate_per_s"].get<double>(), 3.0);
  EXPECT_DOUBLE_EQ(status["eta_s"].get<double>(), 7.0 / 3.0);
  status.erase("rate_per_s");
  status.erase("eta_s");
  EXPECT_EQ(status, ProtoJson(list)["sweeps"][0]);
  EXPECT_EQ(status["name"], kHostileName);  // the name as given; pages escape it

  v1::GetSweepRequest get_request;
  get_request.set_sweep_id(sweep_);
  v1::GetSweepResponse get;
  ASSERT_TRUE(stub_->GetSweep(Context().get(), get_request, &get).ok());
  json detail = GetJson(Base());
  json detail_status = detail["status"];
  detail_status.erase("rate_per_s");
  detail_status.erase("eta_s");
  EXPECT_EQ(detail_status, ProtoJson(get)["status"]);
  EXPECT_EQ(detail["spec"], ProtoJson(get)["spec"]);
  EXPECT_EQ(detail["axes"]["r"], json({0.5, 0.75, 1.0, 1.25, 1.5}));
  EXPECT_EQ(detail["axes"]["robot"],
            json::parse(R"([{"index":0,"joints":3},{"index":1,"joints":4}])"));
  EXPECT_EQ(detail["axes"]["resolver"], json::parse(R"([{"index":0,"name":"clp"}])"));
  json short_status = GetJson(Base() + "/status");
  EXPECT_EQ(short_status, detail["status"]);

  v1::GetStatsResponse stats;
  ASSERT_TRUE(stub_->GetStats(Context().get(), v1::GetStatsRequest(), &stats).ok());
  EXPECT_EQ(GetJson("/api/v1/stats"), ProtoJson(stats));
  EXPECT_EQ(GetJson("/api/v1/stats")["results_stored"], "3");  // int64 as a string
}

TEST_F(HttpApiTest, SurfacesAgreeWithGetSurfaceWithHolesAsNullAndErrorBars) {
  Compute(3);  // 3R at r = 0.5, 0.75, 1.0; the rest are holes
  for (const std::string metric : {"dim_c", "dim_l", "lambda1"}) {
    SCOPED_TRACE(metric);
    v1::GetSurfaceRequest request;
    request.set_sweep_id(sweep_);
    request.set_metric(metric);
    request.set_x_axis("r");
    request.set_joint(2);
    v1::GetSurfaceResponse grpc_surface;
    ASSERT_TRUE(stub_->GetSurface(Context().get(), request, &grpc_surface).ok());
    json api = GetJson(Base() + "/surface?metric=" + metric + "&x=r&joint=2");
    ASSERT_EQ(api["series"].size(), 2u);  // one curve per robot
    ASSERT_EQ(grpc_surface.surface().series_size(), 2);
    int holes = 0, values = 0;
    for (int s = 0; s < 2; ++s) {
      const v1::Series& want = grpc_surface.surface().series(s);
      const json& got = api["series"][s];
      EXPECT_EQ(got["labels"]["robot"], want.labels().at("robot"));
      ASSERT_EQ(got["values"].size(), static_cast<size_t>(want.values_size()));
      for (int i = 0; i < want.values_size(); ++i) {
        EXPECT_EQ(got["x"][i].get<double>(), want.x(i));
        EXPECT_EQ(got["done"][i].get<bool>(), want.done(i));
        if (want.done(i)) {
          EXPECT_EQ(got["values"][i].get<double>(), want.values(i));  // the same bits
          ++values;
        } else {
          EXPECT_TRUE(got["values"][i].is_null()) << "a hole is null, never 0";
          ++holes;
        }
        // Each cell names its point: robot s, r index i (w0 fastest, one of each).
        EXPECT_EQ(got["points"][i].get<int64_t>(), s * 5 + i);
      }
    }
    EXPECT_EQ(values, 3);
    EXPECT_EQ(holes, 7);
    if (metric == "lambda1") {
      EXPECT_TRUE(api["uncertainty"].is_null());
      EXPECT_FALSE(api["series"][0].contains("lo"));
      continue;
    }
    // The bars: dim_c +- its standard error; dim_L's range over the blocks.
    EXPECT_EQ(api["uncertainty"], metric == "dim_c" ? "stderr" : "block_range");
    v1::GetSurfaceRequest bar = request;
    bar.set_metric(metric == "dim_c" ? "dim_c_stderr" : "dim_l_min");
    v1::GetSurfaceResponse lo;
    ASSERT_TRUE(stub_->GetSurface(Context().get(), bar, &lo).ok());
    const v1::Series& e = lo.surface().series(0);
    const v1::Series& v = grpc_surface.surface().series(0);
    for (int i = 0; i < v.values_size(); ++i) {
      const json& got_lo = api["series"][0]["lo"][i];
      if (!v.done(i) || !e.done(i)) {
        EXPECT_TRUE(got_lo.is_null());
        continue;
      }
      const double want_lo = metric == "dim_c" ? v.values(i) - e.values(i) : e.values(i);
      EXPECT_EQ(got_lo.get<double>(), want_lo);
    }
  }
  // Two axes: the map's cells, with filters; the spectrum over w/w0.
  json map = GetJson(Base() + "/surface?metric=dim_l&x=r&y=rho&robot=#0");
  ASSERT_EQ(map["series"].size(), 1u);
  EXPECT_EQ(map["series"][0]["values"].size(), 5u);
  json spectrum = GetJson(Base() + "/surface?metric=spectrum&x=r&y=w_over_w0&robot=#0");
  ASSERT_EQ(spectrum["series"].size(), 1u);
  const json& cells = spectrum["series"][0];
  EXPECT_GT(cells["y"].size(), 1u);
  EXPECT_EQ(cells["values"].size(), cells["x"].size() * cells["y"].size());
}

TEST_F(HttpApiTest, FitsPointsAndBoundariesAgreeWithTheGrpcReads) {
  Compute(5);  // every 3R point
  v1::GetFitTableRequest fit_request;
  fit_request.set_sweep_id(sweep_);
  v1::GetFitTableResponse fits;
  ASSERT_TRUE(stub_->GetFitTable(Context().get(), fit_request, &fits).ok());
  EXPECT_EQ(GetJson(Base() + "/fits"), ProtoJson(fits));

  for (int64_t index : {0, 7}) {  // one computed, one pending
    v1::GetPointRequest point_request;
    point_request.set_sweep_id(sweep_);
    point_request.set_index(index);
    v1::GetPointResponse point;
    ASSERT_TRUE(stub_->GetPoint(Context().get(), point_request, &point).ok());
    EXPECT_EQ(GetJson(absl::StrCat(Base(), "/points/", index)), ProtoJson(point));
  }
  json full = GetJson(Base() + "/points/0");
  EXPECT_EQ(full["result"]["status"], "POINT_STATUS_OK");
  EXPECT_FALSE(full["result"]["joints"][0]["phase_q"].empty());
  json light = GetJson(Base() + "/points/0?arrays=0");
  EXPECT_TRUE(light["result"]["joints"][0]["phase_q"].empty());
  EXPECT_EQ(light["result"]["joints"][0]["dim_c"], full["result"]["joints"][0]["dim_c"]);
  EXPECT_EQ(GetJson(Base() + "/points/7")["result"]["status"], "POINT_STATUS_PENDING");

  // r_s as `clpsweep refine` locates it: LocateBoundary over the metric
  // along r of each robot, from the gRPC surface.
  json boundaries = GetJson(Base() + "/boundaries?metric=lambda1");
  ASSERT_EQ(boundaries["boundaries"].size(), 2u);
  for (int robot = 0; robot < 2; ++robot) {
    v1::GetSurfaceRequest request;
    request.set_sweep_id(sweep_);
    request.set_metric("lambda1");
    request.set_x_axis("r");
    (*request.mutable_where())["robot"] = absl::StrCat("#", robot);
    v1::GetSurfaceResponse surface;
    ASSERT_TRUE(stub_->GetSurface(Context().get(), request, &surface).ok());
    std::vector<client::Sample> samples;
    const v1::Series& s = surface.surface().series(0);
    for (int i = 0; i < s.x_size(); ++i) {
      samples.push_back({s.x(i), s.done(i) ? std::optional<double>(s.values(i)) : std::nullopt});
    }
    absl::StatusOr<client::Bracket> want = client::LocateBoundary(samples);
    const json& got = boundaries["boundaries"][robot];
    EXPECT_EQ(got["robot_index"], robot);
    if (want.ok()) {
      EXPECT_EQ(got["r_s"].get<double>(), want->r_s);
      EXPECT_EQ(got["lo"].get<double>(), want->lo);
      EXPECT_EQ(got["hi"].get<double>(), want->hi);
    } else {
      EXPECT_EQ(got["reason"], std::string(want.status().message()));
    }
  }
  // The 4R robot has no result yet: fewer than 4 samples, a reason.
  EXPECT_TRUE(boundaries["boundaries"][1].contains("reason"));
}

// A 3R arm over a 4 x 3 grid of (r, rho), for the map.
v1::SweepSpec PlaneSpec() {
  v1::SweepSpec spec;
  spec.set_name("plane");
  spec.add_robots()->set_joints(3);
  spec.add_resolvers()->set_kind(v1::RESOLVER_CLP);
  for (double r : {0.5, 1.0, 1.5, 2.0}) spec.mutable_r()->add_values(r);
  for (double rho : {0.05, 0.2, 0.35}) spec.mutable_rho()->add_values(rho);
  spec.set_cycles(5);
  spec.set_transient_cycles(1);
  spec.set_points_per_job(4);
  spec.add_analyses(v1::ANALYSIS_DIMENSIONS);
  return spec;
}

TEST_F(HttpApiTest, TheMapIsTheOnePlotRebuildsWithItsBoundaryOnTheTriangles) {
  absl::StatusOr<SweepInfo> plane = coordinator_->Submit(PlaneSpec());
  ASSERT_TRUE(plane.ok()) << plane.status();
  const std::string base = absl::StrCat("/api/v1/sweeps/", plane->id);
  // Every job: the fixture's sweep's 10 and the plane's 3.
  for (int i = 0; i < 4; ++i) Compute(5);
  // Two places, as `clpsweep map` adds them: the cell (0.5..1.0,
  // 0.05..0.2) split at its diagonal's midpoint (its two triangles split
  // into four), then one of those at its longest edge's midpoint, on the
  // grid's side r = 0.5 (no neighbour there: it alone splits).
  Extension extension;
  extension.sweep_id = plane->id;
  extension.at = {{.r = 0.75, .rho = 0.125}, {.r = 0.5, .rho = 0.125}};
  int64_t added = 0;
  ASSERT_TRUE(coordinator_->Extend(extension, &added).ok());
  ASSERT_EQ(added, 2);
  Compute(1);
  // The sweep's axes (kept by the store beside its points) grew with them.
  EXPECT_EQ(GetJson(base)["axes"]["rho"], json({0.05, 0.125, 0.2, 0.35}));

  // The drift's median as the level: both classes are present, so the
  // map has a boundary.
  json rebuilt_regime = GetJson(base + "/map?x=r&y=rho&metric=regime");
  ASSERT_EQ(rebuilt_regime["maps"].size(), 1u);
  v1::GetSurfaceRequest drift_request;
  drift_request.set_sweep_id(plane->id);
  drift_request.set_metric("drift_norm");
  drift_request.set_x_axis("r");
  drift_request.set_y_axis("rho");
  v1::GetSurfaceResponse drift;
  ASSERT_TRUE(stub_->GetSurface(Context().get(), drift_request, &drift).ok());
  std::vector<double> values;
  for (int i = 0; i < drift.surface().series(0).values_size(); ++i) {
    if (drift.surface().series(0).done(i)) values.push_back(drift.surface().series(0).values(i));
  }
  ASSERT_GE(values.size(), 4u);
  std::sort(values.begin(), values.end());
  const double level = 0.5 * (values[values.size() / 2 - 1] + values[values.size() / 2]);
  ASSERT_LT(values.front(), level);

  for (const std::string metric : {"regime", "drift_norm"}) {
    SCOPED_TRACE(metric);
    client::SweepMapQuery query;
    query.metric = metric;
    std::string target = base + "/map?x=r&y=rho&metric=" + metric;
    if (metric == "regime") {
      query.chaotic = true;
      target += "&chaotic=1";
    } else {
      query.level = level;
      target += absl::StrFormat("&level=%.17g", level);
    }
    json reply = GetJson(target);
    ASSERT_EQ(reply["maps"].size(), 1u) << reply.dump();
    const json& map = reply["maps"][0];

    // The same map as plot --kind map rebuilds from the gRPC surface.
    v1::GetSurfaceResponse surface;
    ASSERT_TRUE(
        stub_->GetSurface(Context().get(), client::PlaneRequest(plane->id, query, 0), &surface)
            .ok());
    absl::StatusOr<std::vector<client::MapPoint>> points =
        client::PlanePoints(surface.surface(), query);
    ASSERT_TRUE(points.ok()) << points.status();
    absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(PlaneSpec());
    ASSERT_TRUE(sweep.ok());
    query.budget = 1000;
    absl::StatusOr<client::MapOptions> options = client::MapOptionsFor(*sweep, query);
    ASSERT_TRUE(options.ok()) << options.status();
    absl::StatusOr<client::MapResult> want = client::RebuildMap(*options, *points);
    ASSERT_TRUE(want.ok()) << want.status();
    // Each point names its point in the sweep, the one at its place: the
    // rest is the map rebuilt.
    json without_index = map;
    for (json& p : without_index["points"]) {
      ASSERT_TRUE(p.contains("index") && p["index"].is_number_integer()) << p.dump();
      json point = GetJson(absl::StrCat(base, "/points/", p["index"].get<int64_t>(), "?arrays=0"));
      EXPECT_EQ(point["coordinates"]["r"], p["x"]) << point.dump();
      EXPECT_EQ(point["coordinates"]["rho"], p["y"]) << point.dump();
      p.erase("index");
    }
    EXPECT_EQ(without_index, client::MapJson({0, 3, *options, *want}, query, /*learned=*/false));

    // What it holds, from its own points: the 12 of the grid and the 2
    // places; the grid's 12 triangles, 2 more from the first place and 1
    // from the second: 15.
    EXPECT_EQ(map["joints"], 3);
    EXPECT_EQ(map["x_values"], json({0.5, 1.0, 1.5, 2.0}));
    EXPECT_EQ(map["y_values"], json({0.05, 0.2, 0.35}));
    ASSERT_EQ(map["points"].size(), 14u);
    EXPECT_EQ(map["triangles"].size(), 15u);
    EXPECT_FALSE(map.contains("budget"));  // a rebuild: nothing was learned
    const json& pts = map["points"];
    auto cls = [&](int i) -> double {
      const json& v = pts[i]["value"];
      if (v.is_null()) return std::nan("");
      return metric == "regime" ? v.get<double>() : (v.get<double>() >= level ? 1.0 : 0.0);
    };
    // Every boundary vertex lies on an edge of the triangulation whose ends
    // are of different classes: at its midpoint (the regime) or where the
    // drift interpolates to the level, with half the edge's extents as its
    // uncertainty.
    std::set<std::pair<int, int>> edges;
    for (const json& t : map["triangles"]) {
      for (int k = 0; k < 3; ++k) {
        const int p = t[k], q = t[(k + 1) % 3];
        edges.insert({std::min(p, q), std::max(p, q)});
      }
    }
    if (metric == "drift_norm") {
      ASSERT_FALSE(map["boundary"].empty());
    }
    int vertices = 0;
    for (const json& line : map["boundary"]) {
      for (const json& v : line["vertices"]) {
        bool on_an_edge = false;
        for (const auto& [p, q] : edges) {
          const double a = cls(p), b = cls(q);
          if ((std::isnan(a) && std::isnan(b)) || a == b) continue;
          const double px = pts[p]["x"], py = pts[p]["y"], qx = pts[q]["x"], qy = pts[q]["y"];
          double s = 0.5;
          if (metric == "drift_norm") {
            const double vp = pts[p]["value"], vq = pts[q]["value"];
            s = (level - vp) / (vq - vp);
          }
          // Tolerance: the vertex and this check compute the same
          // interpolation in a different order of operations.
          const double tol = 1e-12;
          if (std::abs(v["x"].get<double>() - (px + s * (qx - px))) < tol &&
              std::abs(v["y"].get<double>() - (py + s * (qy - py))) < tol &&
              std::abs(v["dx"].get<double>() - 0.5 * std::abs(qx - px)) < tol &&
              std::abs(v["dy"].get<double>() - 0.5 * std::abs(qy - py)) < tol) {
            on_an_edge = true;
          }
        }
        EXPECT_TRUE(on_an_edge) << v.dump();
        ++vertices;
      }
    }
    if (metric == "drift_norm") {
      EXPECT_GE(vertices, 2);
      EXPECT_EQ(map["classes"], json::parse(R"([{"value": 0.0, "name": "below the level"},
                                {"value": 1.0, "name": "at or above the level"}])"));
    }
  }
  // A robot chosen by index, and the token as for every route.
  EXPECT_EQ(GetJson(base + "/map?metric=regime&robot=0")["maps"].size(), 1u);
  EXPECT_EQ(Get(base + "/map?metric=regime", "").status, 401);
  EXPECT_EQ(Get(base + "/map?metric=regime", kWorker).status, 403);
}

TEST_F(HttpApiTest, TheMapRefusesBadInputWithTheReason) {
  absl::StatusOr<SweepInfo> plane = coordinator_->Submit(PlaneSpec());
  ASSERT_TRUE(plane.ok()) << plane.status();
  const std::string base = absl::StrCat("/api/v1/sweeps/", plane->id);
  const std::pair<std::string, std::string> cases[] = {
      {base + "/map?x=q", "unknown map axis 'q'"},
      {base + "/map?y=r", "the map's two axes are both r"},
      {base + "/map?metric=nope", "unknown metric"},
      {base + "/map?metric=spectrum", "spectrum is not a map metric"},
      {base + "/map?y=w0", "axis w0 has 1 value"},
      {base + "/map?y=dls_lambda", "the sweep has no dls_lambda axis"},
      {base + "/map?chaotic=1&metric=drift_norm", "chaotic splits the regime"},
      {base + "/map?chaotic=2", "parameter chaotic='2'"},
      {base + "/map?level=0.5", "a level is for a numeric metric"},
      {base + "/map?metric=drift_norm&level=nan", "parameter level='nan'"},
      {base + "/map?metric=drift_norm&level=x", "parameter level='x'"},
      {base + "/map?rho=0.05", "may not fix rho (a map axis)"},
      {base + "/map?robot=1", "robot 1 is not in the sweep"},
      {base + "/map?robot=-1", "parameter robot='-1'"},
      {base + "/map?joint=0", "parameter joint='0'"},
      {base + "/map?budget=10", "unknown parameter 'budget'"},
      {Base() + "/map", "axis rho has 1 value"},  // the fixture's sweep: one rho
  };
  for (const auto& [target, reason] : cases) {
    SCOPED_TRACE(target);
    HttpResponse r = Get(target);
    EXPECT_EQ(r.status, 400) << r.body;
    json body = json::parse(r.body, nullptr, false);
    ASSERT_TRUE(body.is_object()) << r.body;
    EXPECT_EQ(body["error"]["code"], "INVALID_ARGUMENT");
    EXPECT_TRUE(absl::StrContains(body["error"]["message"].get<std::string>(), reason))
        << body["error"]["message"];
  }
  EXPECT_EQ(Get("/api/v1/sweeps/999/map").status, 404);
  // The map writes nothing: the sweep has the points it was submitted with.
  absl::StatusOr<SweepInfo> after = coordinator_->Get(plane->id);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->points_total, 12);
}

TEST_F(HttpApiTest, TheSweepNamesTheOptionalAxesOnlyWhenItHasThem) {
  json plain = GetJson(Base());
  for (const char* axis : {"link_scale", "dls_lambda", "gp_gain"}) {
    EXPECT_FALSE(plain["axes"].contains(axis)) << axis;
  }
  v1::SweepSpec spec = PlaneSpec();
  spec.mutable_resolvers(0)->set_kind(v1::RESOLVER_DLS);
  spec.mutable_dls_lambda()->add_values(0.01);
  spec.mutable_dls_lambda()->add_values(0.1);
  spec.mutable_link_scale()->add_values(1.0);
  spec.mutable_link_scale()->add_values(0.8);
  absl::StatusOr<SweepInfo> dls = coordinator_->Submit(spec);
  ASSERT_TRUE(dls.ok()) << dls.status();
  json with = GetJson(absl::StrCat("/api/v1/sweeps/", dls->id));
  EXPECT_EQ(with["axes"]["dls_lambda"], json({0.01, 0.1}));
  EXPECT_EQ(with["axes"]["link_scale"], json({0.8, 1.0}));
  EXPECT_FALSE(with["axes"].contains("gp_gain"));
}

TEST_F(HttpApiTest, ErrorsAreJsonWithTheGrpcCodeName) {
  struct Case {
    std::string target;
    int status;
    std::string code;
  };
  const std::string base = Base();
  const std::vector<Case> cases = {
      {"/api/v1/sweeps/999", 404, "NOT_FOUND"},
      {"/api/v1/sweeps/999/surface?metric=dim_l&x=r", 404, "NOT_FOUND"},
      {"/api/v1/sweeps/abc", 400, "INVALID_ARGUMENT"},
      {"/api/v1/sweeps/0", 400, "INVALID_ARGUMENT"},
      {"/api/v1/sweeps/99999999999999999999999", 400, "INVALID_ARGUMENT"},
      {"/api/v1/sweeps?limit=0", 400, "INVALID_ARGUMENT"},
      {"/api/v1/sweeps?limit=100000", 400, "INVALID_ARGUMENT"},
      {"/api/v1/sweeps?color=red", 400, "INVALID_ARGUMENT"},
      {base + "/surface?x=r", 400, "INVALID_ARGUMENT"},
      {base + "/surface?metric=nope&x=r", 400, "INVALID_ARGUMENT"},
      {base + "/surface?metric=dim_l&x=r&x=rho", 400, "INVALID_ARGUMENT"},
      {base + "/surface?metric=dim_l&x=r&rho=0.7", 404, "NOT_FOUND"},
      {base + "/surface?metric=dim_c&x=r&joint=9", 400, "INVALID_ARGUMENT"},
      {base + "/surface?metric=dim_c&x=r&joint=-1", 400, "INVALID_ARGUMENT"},
      {base + "/points/99", 404, "NOT_FOUND"},
      {base + "/points/-1", 400, "INVALID_ARGUMENT"},
      {base + "/points/0?arrays=2", 400, "INVALID_ARGUMENT"},
      {base + "/boundaries?metric=spectrum", 400, "INVALID_ARGUMENT"},
      {base + "/nothing", 404, "NOT_FOUND"},
      {"/api/v1/nothing", 404, "NOT_FOUND"},
      {"/api/v2/sweeps", 404, "NOT_FOUND"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.target);
    HttpResponse r = Get(c.target);
    EXPECT_EQ(r.status, c.status) << r.body;
    EXPECT_EQ(r.content_type, "application/json; charset=utf-8");
    json body = json::parse(r.body, nullptr, false);
    ASSERT_TRUE(body.is_object()) << r.body;
    EXPECT_EQ(body["error"]["code"], c.code);
    EXPECT_FALSE(body["error"]["message"].get<std::string>().empty());
  }
  // The same code and message as the gRPC call.
  v1::GetSurfaceRequest request;
  request.set_sweep_id(sweep_);
  request.set_metric("nope");
  request.set_x_axis("r");
  v1::GetSurfaceResponse response;
  grpc::Status status = stub_->GetSurface(Context().get(), request, &response);
  json body = json::parse(Get(base + "/surface?metric=nope&x=r").body);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(body["error"]["message"], status.error_message());

  // The API writes nothing: other methods are refused.
  for (const std::string method : {"POST", "PUT", "DELETE"}) {
    HttpResponse r = dashboard_->Handle(Request(method, base, kClient));
    EXPECT_EQ(r.status, 405);
    EXPECT_EQ(json::parse(r.body)["error"]["code"], "UNIMPLEMENTED");
  }
  EXPECT_EQ(dashboard_->Handle(Request("GET", "/api/v1/login", "")).status, 405);

  // Bounded: a reply past the limit is refused, not sent.
  Dashboard small(coordinator_.get(), &clock_,
                  {.client_token = kClient, .max_response_bytes = 2000});
  Compute(1);
  HttpResponse big = small.Handle(Request("GET", base + "/points/0", kClient));
  EXPECT_EQ(big.status, 429);
  EXPECT_EQ(json::parse(big.body)["error"]["code"], "RESOURCE_EXHAUSTED");
  EXPECT_EQ(small.Handle(Request("GET", base + "/status", kClient)).status, 200);
}

TEST_F(HttpApiTest, HeadersForbidInlineScriptAndCorsAndEtagsAnswer304) {
  for (const std::string& target :
       {std::string("/"), std::string("/static/sweep.js"), Base(), std::string("/api/v1/nope")}) {
    HttpRequest request = Request("GET", target, kClient);
    request.headers["origin"] = "http://evil.example";
    HttpResponse r = dashboard_->Handle(request);
    const std::string policy = HeaderOf(r, "Content-Security-Policy");
    EXPECT_TRUE(absl::StrContains(policy, "script-src 'self'")) << target;
    EXPECT_TRUE(absl::StrContains(policy, "default-src 'none'")) << target;
    EXPECT_TRUE(absl::StrContains(policy, "frame-ancestors 'none'")) << target;
    EXPECT_FALSE(absl::StrContains(policy, "unsafe")) << target;
    EXPECT_EQ(HeaderOf(r, "X-Content-Type-Options"), "nosniff") << target;
    EXPECT_EQ(HeaderOf(r, "Access-Control-Allow-Origin"), "") << target;
    EXPECT_FALSE(HeaderOf(r, "Cache-Control").empty()) << target;
  }
  // The pages carry no inline script: every <script> has a src.
  for (const std::string page : {"/", "/sweep", "/point", "/workers", "/login"}) {
    const std::string body = Get(page).body;
    size_t at = 0;
    while ((at = body.find("<script", at)) != std::string::npos) {
      EXPECT_EQ(body.compare(at, 13, "<script src=\""), 0) << page;
      EXPECT_EQ(body.compare(body.find('>', at) + 1, 9, "</script>"), 0) << page;
      ++at;
    }
    EXPECT_FALSE(std::regex_search(body, std::regex(R"(\son[a-z]+\s*=)")))
        << page << ": an inline handler";
    EXPECT_EQ(body.find("style=\""), std::string::npos) << page;
  }

  HttpResponse first = Get(Base() + "/surface?metric=dim_l&x=r");
  const std::string etag = HeaderOf(first, "ETag");
  ASSERT_FALSE(etag.empty());
  HttpRequest again = Request("GET", Base() + "/surface?metric=dim_l&x=r", kClient);
  again.headers["if-none-match"] = etag;
  HttpResponse unchanged = dashboard_->Handle(again);
  EXPECT_EQ(unchanged.status, 304);
  EXPECT_TRUE(unchanged.body.empty());
  // A result lands: the cached reply is stale, the body and its ETag change.
  Compute(1);
  HttpResponse changed = dashboard_->Handle(again);
  EXPECT_EQ(changed.status, 200);
  EXPECT_NE(HeaderOf(changed, "ETag"), etag);
  EXPECT_NE(changed.body, first.body);
  EXPECT_EQ(json::parse(changed.body)["series"][0]["done"][0], true);
}

TEST_F(HttpApiTest, WorkersSayWhoLeasedWhatAndWhenTheyLastCalled) {
  EXPECT_TRUE(GetJson("/api/v1/workers")["workers"].empty());
  Compute(2);
  json workers = GetJson("/api/v1/workers");
  ASSERT_EQ(workers["workers"].size(), 1u);
  const json& w = workers["workers"][0];
  EXPECT_EQ(w["worker_id"], "w1");
  EXPECT_EQ(w["jobs_leased"], 2);
  EXPECT_EQ(w["results"], 2);
  EXPECT_DOUBLE_EQ(w["seconds_since_last_call"].get<double>(), 1.0);
  EXPECT_TRUE(w["leasing"].get<bool>());
  clock_.Advance(CoordinatorOptions{}.lease_ttl_s + 1);
  EXPECT_FALSE(GetJson("/api/v1/workers")["workers"][0]["leasing"].get<bool>());
}

TEST(DashboardOptionsTest, AShortTokenCannotGuardADashboard) {
  EXPECT_EQ(CheckDashboardOptions({.client_token = "short"}).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(CheckDashboardOptions({.client_token = kClient}).ok());
}

}  // namespace
}  // namespace clpsweep::server
