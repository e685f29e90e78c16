#include "server/http_api.h"

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <list>
#include <map>
#include <optional>
#include <set>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "client/map_plane.h"
#include "client/refine.h"
#include "common/secrets.h"
#include "nlohmann/json.hpp"
#include "proto/convert.h"
#include "server/reads.h"
#include "server/surface.h"
#include "web/assets.h"

namespace clpsweep::server {
namespace {

using nlohmann::json;

constexpr absl::string_view kCookie = "clpsweep_session";
constexpr absl::string_view kJson = "application/json; charset=utf-8";
// Scripts, styles, data and connections from this origin only: no inline
// script, no eval, no frame around the page, no plugin.
constexpr absl::string_view kPolicy =
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'";

// The HTTP status grpc-gateway gives each code (runtime/errors.go).
int HttpStatusOf(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kOk:
      return 200;
    case absl::StatusCode::kCancelled:
      return 499;
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kFailedPrecondition:
    case absl::StatusCode::kOutOfRange:
      return 400;
    case absl::StatusCode::kDeadlineExceeded:
      return 504;
    case absl::StatusCode::kNotFound:
      return 404;
    case absl::StatusCode::kAlreadyExists:
    case absl::StatusCode::kAborted:
      return 409;
    case absl::StatusCode::kPermissionDenied:
      return 403;
    case absl::StatusCode::kUnauthenticated:
      return 401;
    case absl::StatusCode::kResourceExhausted:
      return 429;
    case absl::StatusCode::kUnimplemented:
      return 501;
    case absl::StatusCode::kUnavailable:
      return 503;
    default:
      return 500;
  }
}

HttpResponse JsonResponse(int status, const json& body) {
  HttpResponse response;
  response.status = status;
  response.content_type = std::string(kJson);
  response.body = body.dump();
  return response;
}

HttpResponse ErrorResponse(const absl::Status& status) {
  return JsonResponse(HttpStatusOf(status.code()),
                      {{"error",
                        {{"code", absl::StatusCodeToString(status.code())},
                         {"message", std::string(status.message())}}}});
}

// FNV-1a over the body: an ETag need only change when the body does.
std::string ETagOf(absl::string_view body) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : body) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return absl::StrFormat("\"%016x\"", h);
}

// The proto3 JSON mapping, every field printed, names as in the proto.
absl::StatusOr<json> ProtoJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = true;
  std::string text;
  if (!google::protobuf::util::MessageToJsonString(message, &text, options).ok()) {
    return absl::InternalError(absl::StrCat("cannot print a ", message.GetTypeName(), " as JSON"));
  }
  json parsed = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (parsed.is_discarded()) return absl::InternalError("the protobuf JSON printer's output");
  return parsed;
}

json Number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

// A sweep's status with its rate (results a second since it was created,
// cached ones left out) and the time left at that rate: null while unknown.
absl::StatusOr<json> StatusJson(const SweepInfo& info, double now) {
  v1::SweepStatus status;
  InfoToProto(info, &status);
  absl::StatusOr<json> out = ProtoJson(status);
  if (!out.ok()) return out.status();
  const double end = IsFinal(info.state) ? info.updated_at : now;
  const double elapsed = end - info.created_at;
  const int64_t computed = info.points_done - info.points_cached;
  json rate = nullptr, eta = nullptr;
  if (elapsed > 0 && computed > 0) {
    const double per_s = static_cast<double>(computed) / elapsed;
    rate = per_s;
    eta = IsFinal(info.state) ? 0.0
                              : static_cast<double>(info.points_total - info.points_done) / per_s;
  } else if (IsFinal(info.state)) {
    eta = 0.0;
  }
  (*out)["rate_per_s"] = rate;
  (*out)["eta_s"] = eta;
  return out;
}

// The parameters of one route: each known name at most once.
class Params {
 public:
  static absl::StatusOr<Params> Parse(const HttpRequest& request,
                                      std::initializer_list<absl::string_view> known) {
    Params params;
    for (const auto& [name, value] : request.query) {
      if (std::find(known.begin(), known.end(), name) == known.end()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "unknown parameter '", name.substr(0, 64), "'",
            known.size() == 0 ? "; this route takes none"
                              : absl::StrCat("; it takes ", absl::StrJoin(known, ", "))));
      }
      if (!params.values_.emplace(name, value).second) {
        return absl::InvalidArgumentError(absl::StrCat("parameter '", name, "' given twice"));
      }
    }
    return params;
  }
  std::optional<std::string> Get(const std::string& name) const {
    auto it = values_.find(name);
    if (it == values_.end()) return std::nullopt;
    return it->second;
  }
  absl::StatusOr<int64_t> Int(const std::string& name, int64_t fallback, int64_t lo,
                              int64_t hi) const {
    std::optional<std::string> text = Get(name);
    if (!text) return fallback;
    int64_t value = 0;
    if (!absl::SimpleAtoi(*text, &value) || value < lo || value > hi) {
      return absl::InvalidArgumentError(absl::StrCat("parameter ", name, "='", text->substr(0, 64),
                                                     "' is not an integer from ", lo, " to ", hi));
    }
    return value;
  }

 private:
  std::map<std::string, std::string> values_;
};

absl::StatusOr<int64_t> PathId(absl::string_view text, absl::string_view what, int64_t min) {
  int64_t value = 0;
  if (!absl::SimpleAtoi(text, &value) || value < min) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " '", text.substr(0, 64), "' is not an integer >= ", min));
  }
  return value;
}

constexpr const char* kGridAxes[] = {"robot", "resolver",   "r",          "rho",
                                     "w0",    "link_scale", "dls_lambda", "gp_gain"};

// The filters of a surface or boundary request: grid axis -> value.
void AddFilters(const Params& params, v1::GetSurfaceRequest* request) {
  for (const char* axis : kGridAxes) {
    if (std::optional<std::string> value = params.Get(axis)) {
      (*request->mutable_where())[axis] = *value;
    }
  }
}

json SeriesValues(const v1::Series& series) {
  json values = json::array();
  for (int i = 0; i < series.values_size(); ++i) {
    values.push_back(series.done(i) ? Number(series.values(i)) : json(nullptr));
  }
  return values;
}

std::string SessionFromCookie(const HttpRequest& request) {
  auto it = request.headers.find("cookie");
  if (it == request.headers.end()) return "";
  for (absl::string_view part : absl::StrSplit(it->second, ';')) {
    part = absl::StripAsciiWhitespace(part);
    if (absl::ConsumePrefix(&part, kCookie) && absl::ConsumePrefix(&part, "=")) {
      return std::string(part);
    }
  }
  return "";
}

std::string Header(const HttpRequest& request, const std::string& name) {
  auto it = request.headers.find(name);
  return it == request.headers.end() ? "" : it->second;
}

}  // namespace

// Sessions, one-time secrets and the reply cache, each under its own lock.
struct Dashboard::State {
  std::mutex sessions_mutex;
  std::map<std::string, double> sessions;  // id -> expiry
  std::map<std::string, double> secrets;   // one-time login secret -> expiry

  struct Cached {
    std::string version;
    std::string body;
    std::list<std::string>::iterator use;
  };
  std::mutex cache_mutex;
  std::map<std::string, Cached> cache;
  std::list<std::string> uses;  // least recently used first
};

absl::Status CheckDashboardOptions(const DashboardOptions& options) {
  if (options.client_token.size() < 16) {
    return absl::InvalidArgumentError(
        "the dashboard needs a client token of 16 characters or more");
  }
  if (options.max_sessions < 1 || options.max_sweeps < 1 || options.max_response_bytes < 1024) {
    return absl::InvalidArgumentError("the dashboard's limits must be positive");
  }
  return absl::OkStatus();
}

Dashboard::Dashboard(Coordinator* coordinator, Clock* clock, DashboardOptions options)
    : coordinator_(coordinator),
      clock_(clock),
      options_(std::move(options)),
      state_(std::make_unique<State>()) {}

Dashboard::~Dashboard() = default;

std::string Dashboard::IssueLoginSecret(double ttl_s) {
  std::string secret = RandomToken();
  std::lock_guard<std::mutex> lock(state_->sessions_mutex);
  state_->secrets[secret] = clock_->Now() + ttl_s;
  return secret;
}

HttpResponse Dashboard::Handle(const HttpRequest& request) {
  const double now = clock_->Now();
  HttpResponse response;

  // --- auth
  enum class Auth { kNone, kOk, kWrongRole, kBadToken };
  auto authenticate = [&]() -> std::pair<Auth, std::string> {
    const std::string header = Header(request, "authorization");
    if (!header.empty()) {
      absl::string_view value = header;
      if (!absl::ConsumePrefix(&value, "Bearer ")) {
        return {Auth::kBadToken, "the Authorization header must be 'Bearer TOKEN'"};
      }
      const std::string token(value);
      if (TokensEqual(token, options_.client_token)) return {Auth::kOk, ""};
      if (!options_.worker_token.empty() && TokensEqual(token, options_.worker_token)) {
        return {Auth::kWrongRole, "a worker token cannot read the sweep service"};
      }
      return {Auth::kBadToken, "invalid bearer token"};
    }
    const std::string session = SessionFromCookie(request);
    if (!session.empty()) {
      std::lock_guard<std::mutex> lock(state_->sessions_mutex);
      auto it = state_->sessions.find(session);
      if (it != state_->sessions.end() && it->second > now) return {Auth::kOk, ""};
      if (it != state_->sessions.end()) state_->sessions.erase(it);
      return {Auth::kBadToken, "the session has expired or was signed out: sign in again"};
    }
    return {Auth::kNone, "missing bearer token (Authorization header) or session cookie"};
  };

  auto new_session = [&]() {
    const std::string id = RandomToken();
    std::lock_guard<std::mutex> lock(state_->sessions_mutex);
    std::erase_if(state_->sessions, [&](const auto& entry) { return entry.second <= now; });
    while (static_cast<int>(state_->sessions.size()) >= options_.max_sessions) {
      auto oldest =
          std::min_element(state_->sessions.begin(), state_->sessions.end(),
                           [](const auto& a, const auto& b) { return a.second < b.second; });
      state_->sessions.erase(oldest);
    }
    state_->sessions[id] = now + options_.session_ttl_s;
    return absl::StrCat(kCookie, "=", id, "; Path=/; HttpOnly; SameSite=Strict; Max-Age=",
                        static_cast<int64_t>(options_.session_ttl_s),
                        options_.secure_cookie ? "; Secure" : "");
  };

  auto finish = [&](HttpResponse out, bool cacheable_asset) {
    out.headers.emplace_back("Content-Security-Policy", std::string(kPolicy));
    out.headers.emplace_back("X-Content-Type-Options", "nosniff");
    out.headers.emplace_back("X-Frame-Options", "DENY");
    out.headers.emplace_back("Referrer-Policy", "no-referrer");
    out.headers.emplace_back("Cross-Origin-Resource-Policy", "same-origin");
    out.headers.emplace_back("Cache-Control", cacheable_asset ? "no-cache" : "no-store");
    if (out.status == 200) {
      const std::string etag = ETagOf(out.body);
      out.headers.emplace_back("ETag", etag);
      if (Header(request, "if-none-match") == etag) {
        out.status = 304;
        out.body.clear();
      }
    }
    return out;
  };

  auto page = [&](absl::string_view name, int status) {
    const web::Asset* asset = web::FindAsset(std::string_view(name.data(), name.size()));
    HttpResponse out;
    if (asset == nullptr) {
      out.status = 500;
      out.body = absl::StrCat("the dashboard was built without ", name, "\n");
      return out;
    }
    out.status = status;
    out.content_type = std::string(asset->content_type);
    out.body = std::string(asset->body);
    return out;
  };

  const std::string& path = request.path;
  const bool get = request.method == "GET" || request.method == "HEAD";

  // --- pages and their files
  if (!absl::StartsWith(path, "/api/")) {
    if (!get) {
      HttpResponse out;
      out.status = 405;
      out.body = "pages are read with GET\n";
      return finish(out, false);
    }
    absl::string_view file = path;
    if (absl::ConsumePrefix(&file, "/static/")) {
      const web::Asset* asset = web::FindAsset(std::string_view(file.data(), file.size()));
      if (asset == nullptr || absl::EndsWith(file, ".html")) {
        HttpResponse out;
        out.status = 404;
        out.body = "no such file\n";
        return finish(out, false);
      }
      return finish(page(file, 200), true);
    }
    if (path == "/login") {
      auto once = request.query.find("once");
      if (once == request.query.end()) return finish(page("login.html", 200), false);
      bool valid = false;
      {
        std::lock_guard<std::mutex> lock(state_->sessions_mutex);
        auto it = state_->secrets.find(once->second);
        if (it != state_->secrets.end()) {
          valid = it->second > now;
          state_->secrets.erase(it);  // once, valid or not
        }
      }
      if (!valid) return finish(page("login.html", 401), false);
      HttpResponse out;
      out.status = 303;
      out.body = "signed in\n";
      out.headers.emplace_back("Set-Cookie", new_session());
      // Off the address with the secret, so that it stays out of the
      // history and of what a reload would send.
      out.headers.emplace_back("Location", "/");
      return finish(out, false);
    }
    static const std::map<std::string, std::string> kPages = {{"/", "index.html"},
                                                              {"/sweep", "sweep.html"},
                                                              {"/point", "point.html"},
                                                              {"/workers", "workers.html"}};
    auto it = kPages.find(path);
    if (it == kPages.end()) {
      HttpResponse out;
      out.status = 404;
      out.body = "no such page\n";
      return finish(out, false);
    }
    if (authenticate().first != Auth::kOk) return finish(page("login.html", 401), false);
    return finish(page(it->second, 200), false);
  }

  // --- the API
  auto fail = [&](const absl::Status& status) { return finish(ErrorResponse(status), false); };
  // A reply's text, refused when past the bound.
  auto text_of = [&](const json& body) -> absl::StatusOr<std::string> {
    std::string text = body.dump();
    if (static_cast<int64_t>(text.size()) > options_.max_response_bytes) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "the reply would be ", text.size(), " bytes, over the limit of ",
          options_.max_response_bytes, "; filter the axes, or ask a point without arrays"));
    }
    return text;
  };
  auto json_reply = [&](std::string text) {
    HttpResponse out;
    out.content_type = std::string(kJson);
    out.body = std::move(text);
    return finish(std::move(out), false);
  };
  auto reply = [&](const json& body) {
    absl::StatusOr<std::string> text = text_of(body);
    if (!text.ok()) return fail(text.status());
    return json_reply(*std::move(text));
  };

  if (path == "/api/v1/login" || path == "/api/v1/logout") {
    if (request.method != "POST") {
      HttpResponse out = ErrorResponse(absl::UnimplementedError(absl::StrCat(path, " takes POST")));
      out.status = 405;
      out.headers.emplace_back("Allow", "POST");
      return finish(out, false);
    }
    // A page of another origin may post here (a form cannot send JSON, but
    // fetch can try): refused when the browser names another origin.
    const std::string origin = Header(request, "origin");
    const std::string host = Header(request, "host");
    if (!origin.empty() && origin != absl::StrCat("http://", host) &&
        origin != absl::StrCat("https://", host)) {
      return fail(absl::PermissionDeniedError("cross-origin sign-in refused"));
    }
    if (path == "/api/v1/logout") {
      const std::string session = SessionFromCookie(request);
      {
        std::lock_guard<std::mutex> lock(state_->sessions_mutex);
        state_->sessions.erase(session);
      }
      HttpResponse out = JsonResponse(200, {{"signed_out", true}});
      out.headers.emplace_back("Set-Cookie", absl::StrCat(kCookie,
                                                          "=; Path=/; HttpOnly; "
                                                          "SameSite=Strict; Max-Age=0"));
      return finish(out, false);
    }
    if (!absl::StartsWith(Header(request, "content-type"), "application/json")) {
      return fail(absl::InvalidArgumentError("sign in with a JSON body {\"token\": \"...\"}"));
    }
    json body = json::parse(request.body, nullptr, /*allow_exceptions=*/false);
    if (body.is_discarded() || !body.is_object() || !body.contains("token") ||
        !body["token"].is_string()) {
      return fail(absl::InvalidArgumentError("sign in with a JSON body {\"token\": \"...\"}"));
    }
    const std::string token = body["token"].get<std::string>();
    if (!options_.worker_token.empty() && TokensEqual(token, options_.worker_token)) {
      return fail(absl::PermissionDeniedError("a worker token cannot read the sweep service"));
    }
    if (!TokensEqual(token, options_.client_token)) {
      return fail(absl::UnauthenticatedError("invalid token"));
    }
    HttpResponse out = JsonResponse(200, {{"signed_in", true}});
    out.headers.emplace_back("Set-Cookie", new_session());
    return finish(out, false);
  }

  if (auto [auth, why] = authenticate(); auth != Auth::kOk) {
    return fail(auth == Auth::kWrongRole ? absl::PermissionDeniedError(why)
                                         : absl::UnauthenticatedError(why));
  }
  if (!get) {
    HttpResponse out = ErrorResponse(
        absl::UnimplementedError(absl::StrCat(path, " is read with GET; the API writes nothing")));
    out.status = 405;
    out.headers.emplace_back("Allow", "GET, HEAD");
    return finish(out, false);
  }

  // A body that depends on a sweep's points, kept while the sweep is
  // unchanged (same counts, state and last change).
  auto cached = [&](int64_t sweep_id, const std::string& key,
                    const std::function<absl::StatusOr<json>()>& compute) -> HttpResponse {
    absl::StatusOr<SweepInfo> info = coordinator_->Get(sweep_id);
    if (!info.ok()) return fail(info.status());
    const std::string version = absl::StrCat(
        info->points_total, "/", info->points_done, "/", info->jobs_cancelled, "/",
        static_cast<int>(info->state), "/", absl::StrFormat("%.17g", info->updated_at));
    const std::string full_key = absl::StrCat(sweep_id, " ", key);
    if (options_.cached_replies > 0) {
      std::lock_guard<std::mutex> lock(state_->cache_mutex);
      auto it = state_->cache.find(full_key);
      if (it != state_->cache.end() && it->second.version == version) {
        state_->uses.splice(state_->uses.end(), state_->uses, it->second.use);
        return json_reply(it->second.body);
      }
    }
    absl::StatusOr<json> body = compute();
    if (!body.ok()) return fail(body.status());
    absl::StatusOr<std::string> text = text_of(*body);
    if (!text.ok()) return fail(text.status());
    if (options_.cached_replies > 0) {
      std::lock_guard<std::mutex> lock(state_->cache_mutex);
      auto it = state_->cache.find(full_key);
      if (it != state_->cache.end()) {
        state_->uses.erase(it->second.use);
        state_->cache.erase(it);
      }
      while (static_cast<int>(state_->cache.size()) >= options_.cached_replies) {
        state_->cache.erase(state_->uses.front());
        state_->uses.pop_front();
      }
      state_->uses.push_back(full_key);
      state_->cache[full_key] = {version, *text, std::prev(state_->uses.end())};
    }
    return json_reply(*std::move(text));
  };

  absl::string_view route = path;
  if (!absl::ConsumePrefix(&route, "/api/v1/")) {
    return fail(absl::NotFoundError(absl::StrCat("no route ", path.substr(0, 128),
                                                 "; the API is /api/v1/ (docs/DASHBOARD.md)")));
  }
  std::vector<std::string> parts = absl::StrSplit(route, '/');
  if (!parts.empty() && parts.back().empty()) parts.pop_back();

  if (parts.size() == 1 && parts[0] == "stats") {
    absl::StatusOr<Params> params = Params::Parse(request, {});
    if (!params.ok()) return fail(params.status());
    absl::StatusOr<CoordinatorStats> stats = coordinator_->Stats();
    if (!stats.ok()) return fail(stats.status());
    v1::GetStatsResponse proto;
    StatsToProto(*stats, &proto);
    absl::StatusOr<json> body = ProtoJson(proto);
    if (!body.ok()) return fail(body.status());
    return reply(*body);
  }

  if (parts.size() == 1 && parts[0] == "workers") {
    absl::StatusOr<Params> params = Params::Parse(request, {});
    if (!params.ok()) return fail(params.status());
    json workers = json::array();
    for (const WorkerActivity& w : coordinator_->Workers()) {
      workers.push_back({{"worker_id", w.worker_id},
                         {"last_call_at", w.last_call_at},
                         {"seconds_since_last_call", std::max(0.0, now - w.last_call_at)},
                         // A worker holding a lease calls (heartbeats) within the TTL.
                         {"leasing", now - w.last_call_at <= coordinator_->lease_ttl_s()},
                         {"jobs_leased", w.jobs_leased},
                         {"results", w.results},
                         {"results_per_s", w.results_per_s}});
    }
    return reply(
        {{"workers", workers}, {"lease_ttl_s", coordinator_->lease_ttl_s()}, {"now", now}});
  }

  if (parts.empty() || parts[0] != "sweeps") {
    return fail(absl::NotFoundError(absl::StrCat("no route ", path.substr(0, 128),
                                                 "; the API is described in docs/DASHBOARD.md")));
  }

  if (parts.size() == 1) {
    absl::StatusOr<Params> params = Params::Parse(request, {"limit"});
    if (!params.ok()) return fail(params.status());
    absl::StatusOr<int64_t> limit = params->Int("limit", 100, 1, options_.max_sweeps);
    if (!limit.ok()) return fail(limit.status());
    absl::StatusOr<std::vector<SweepInfo>> sweeps = coordinator_->List(static_cast<int>(*limit));
    if (!sweeps.ok()) return fail(sweeps.status());
    json list = json::array();
    for (const SweepInfo& info : *sweeps) {
      absl::StatusOr<json> status = StatusJson(info, now);
      if (!status.ok()) return fail(status.status());
      list.push_back(*std::move(status));
    }
    return reply({{"sweeps", list}});
  }

  absl::StatusOr<int64_t> sweep_id = PathId(parts[1], "sweep id", 1);
  if (!sweep_id.ok()) return fail(sweep_id.status());

  if (parts.size() == 2 || (parts.size() == 3 && parts[2] == "status")) {
    absl::StatusOr<Params> params = Params::Parse(request, {});
    if (!params.ok()) return fail(params.status());
    absl::StatusOr<SweepInfo> info = coordinator_->Get(*sweep_id);
    if (!info.ok()) return fail(info.status());
    absl::StatusOr<json> status = StatusJson(*info, now);
    if (!status.ok()) return fail(status.status());
    if (parts.size() == 3) return reply(*status);
    // The sweep, its spec and the values each axis takes (for selectors).
    return cached(*sweep_id, "sweep", [&]() -> absl::StatusOr<json> {
      absl::StatusOr<v1::SweepSpec> spec = coordinator_->GetSpec(*sweep_id);
      if (!spec.ok()) return spec.status();
      absl::StatusOr<json> spec_json = ProtoJson(*spec);
      if (!spec_json.ok()) return spec_json.status();
      absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(*spec);
      if (!sweep.ok()) return sweep.status();
      // The grid's axes as the store keeps them beside the points; the
      // optional axes' values are in the points alone, which are read only
      // for a sweep that can have them (a link_scale axis, a DLS or GP
      // resolver), so a plain sweep's page costs nothing per point.
      absl::StatusOr<SweepAxes> grid = ReadSweepAxes(coordinator_->store(), *sweep_id);
      if (!grid.ok()) return grid.status();
      std::map<int, int> robots(grid->robots.begin(), grid->robots.end());  // index -> joints
      std::map<int, std::string> resolvers;                                 // index -> name
      for (const auto& [index, kind] : grid->resolvers) {
        resolvers[index] = std::string(engine::ResolverName(kind));
      }
      const std::vector<double>& r = grid->r;
      const std::vector<double>& rho = grid->rho;
      const std::vector<double>& w0 = grid->w0;
      std::set<double> link_scale, dls_lambda, gp_gain;
      const bool optional_axes = engine::AxisGiven(sweep->link_scale) ||
                                 std::any_of(sweep->resolvers.begin(), sweep->resolvers.end(),
                                             [](const engine::ResolverOptions& o) {
                                               return o.kind == engine::ResolverKind::kDls ||
                                                      o.kind == engine::ResolverKind::kGp;
                                             });
      if (optional_axes) {
        absl::StatusOr<std::vector<StoredPoint>> points =
            coordinator_->Points(*sweep_id, /*with_arrays=*/false);
        if (!points.ok()) return points.status();
        for (const StoredPoint& p : *points) {
          link_scale.insert(p.ref.link_scale);
          if (p.ref.dls_lambda) dls_lambda.insert(*p.ref.dls_lambda);
          if (p.ref.gp_gain) gp_gain.insert(*p.ref.gp_gain);
        }
      }
      json robot_axis = json::array(), resolver_axis = json::array();
      for (const auto& [index, joints] : robots) {
        robot_axis.push_back({{"index", index}, {"joints", joints}});
      }
      for (const auto& [index, name] : resolvers) {
        resolver_axis.push_back({{"index", index}, {"name", name}});
      }
      json metrics = json::array();
      for (const SurfaceMetric& m : SurfaceMetrics()) {
        metrics.push_back({{"name", m.name}, {"per_joint", m.per_joint}, {"spectrum", m.spectrum}});
      }
      // Re-read: the status may have moved on while the points were read;
      // this is the one the cache's version names.
      absl::StatusOr<SweepInfo> again = coordinator_->Get(*sweep_id);
      if (!again.ok()) return again.status();
      absl::StatusOr<json> status_now = StatusJson(*again, now);
      if (!status_now.ok()) return status_now.status();
      json axes = {{"robot", robot_axis},
                   {"resolver", resolver_axis},
                   {"r", json(r)},
                   {"rho", json(rho)},
                   {"w0", json(w0)}};
      // The optional axes, only where the sweep has them: submitted with
      // the sweep, or (a lambda, a gain) taken by some point.
      if (engine::AxisGiven(sweep->link_scale) || link_scale.size() > 1) {
        axes["link_scale"] = std::vector<double>(link_scale.begin(), link_scale.end());
      }
      if (engine::AxisGiven(sweep->dls_lambda) || !dls_lambda.empty()) {
        axes["dls_lambda"] = std::vector<double>(dls_lambda.begin(), dls_lambda.end());
      }
      if (engine::AxisGiven(sweep->gp_gain) || !gp_gain.empty()) {
        axes["gp_gain"] = std::vector<double>(gp_gain.begin(), gp_gain.end());
      }
      return json{{"status", *status_now},
                  {"spec", *spec_json},
                  {"axes", std::move(axes)},
                  {"metrics", metrics}};
    });
  }

  if (parts.size() == 3 && parts[2] == "surface") {
    absl::StatusOr<Params> params =
        Params::Parse(request, {"metric", "x", "y", "joint", "robot", "resolver", "r", "rho", "w0",
                                "link_scale", "dls_lambda", "gp_gain"});
    if (!params.ok()) return fail(params.status());
    v1::GetSurfaceRequest surface_request;
    surface_request.set_sweep_id(*sweep_id);
    surface_request.set_metric(params->Get("metric").value_or(""));
    surface_request.set_x_axis(params->Get("x").value_or(""));
    surface_request.set_y_axis(params->Get("y").value_or(""));
    absl::StatusOr<int64_t> joint = params->Int("joint", 0, 0, 1000);
    if (!joint.ok()) return fail(joint.status());
    surface_request.set_joint(static_cast<int>(*joint));
    AddFilters(*params, &surface_request);
    if (surface_request.metric().empty()) {
      return fail(absl::InvalidArgumentError("parameter metric is required"));
    }
    std::string key;
    surface_request.SerializeToString(&key);
    return cached(*sweep_id, "surface " + key, [&]() -> absl::StatusOr<json> {
      // As GetSurface reads it: the points at the places the filters name.
      absl::StatusOr<SurfaceRead> read = ReadSurfaceOver(coordinator_->store(), surface_request);
      if (!read.ok()) return read.status();
      const v1::Surface* surface = &read->surface;
      const std::vector<std::vector<int64_t>>& cell_points = read->cell_points;
      // The metric's uncertainty, on the same cells: dim_c's standard
      // error (value +- stderr), dim_L's range over the window's blocks.
      std::optional<v1::Surface> lo_hi[2];
      std::string uncertainty;
      auto other = [&](const std::string& metric) -> std::optional<v1::Surface> {
        v1::GetSurfaceRequest r = surface_request;
        r.set_metric(metric);
        absl::StatusOr<v1::Surface> s = SurfaceOverRead(*read, r);
        if (!s.ok() || s->series_size() != surface->series_size()) return std::nullopt;
        for (int i = 0; i < s->series_size(); ++i) {
          if (s->series(i).values_size() != surface->series(i).values_size()) return std::nullopt;
        }
        return *std::move(s);
      };
      if (surface_request.metric() == "dim_c") {
        lo_hi[0] = other("dim_c_stderr");
        if (lo_hi[0]) uncertainty = "stderr";
      } else if (surface_request.metric() == "dim_l") {
        lo_hi[0] = other("dim_l_min");
        lo_hi[1] = other("dim_l_max");
        if (lo_hi[0] && lo_hi[1]) uncertainty = "block_range";
      }
      json series = json::array();
      for (int i = 0; i < surface->series_size(); ++i) {
        const v1::Series& s = surface->series(i);
        json labels = json::object();
        for (const auto& [k, v] : s.labels()) labels[k] = v;
        json points_json = json::array();
        for (int64_t index : cell_points[i]) {
          points_json.push_back(index >= 0 ? json(index) : json(nullptr));
        }
        json one = {{"labels", labels},
                    {"x", json(std::vector<double>(s.x().begin(), s.x().end()))},
                    {"y", json(std::vector<double>(s.y().begin(), s.y().end()))},
                    {"values", SeriesValues(s)},
                    {"done", json(std::vector<bool>(s.done().begin(), s.done().end()))},
                    {"points", points_json}};
        if (uncertainty == "stderr") {
          json lo = json::array(), hi = json::array();
          const v1::Series& e = lo_hi[0]->series(i);
          for (int c = 0; c < s.values_size(); ++c) {
            if (s.done(c) && e.done(c)) {
              lo.push_back(Number(s.values(c) - e.values(c)));
              hi.push_back(Number(s.values(c) + e.values(c)));
            } else {
              lo.push_back(nullptr);
              hi.push_back(nullptr);
            }
          }
          one["lo"] = lo;
          one["hi"] = hi;
        } else if (uncertainty == "block_range") {
          one["lo"] = SeriesValues(lo_hi[0]->series(i));
          one["hi"] = SeriesValues(lo_hi[1]->series(i));
        }
        series.push_back(std::move(one));
      }
      return json{{"metric", surface->metric()},
                  {"x_axis", surface->x_axis()},
                  {"y_axis", surface->y_axis()},
                  {"joint", surface_request.joint() == 0 ? 1 : surface_request.joint()},
                  {"uncertainty", uncertainty.empty() ? json(nullptr) : json(uncertainty)},
                  {"series", series}};
    });
  }

  if (parts.size() == 3 && parts[2] == "fits") {
    absl::StatusOr<Params> params = Params::Parse(request, {});
    if (!params.ok()) return fail(params.status());
    return cached(*sweep_id, "fits", [&]() -> absl::StatusOr<json> {
      // As GetFitTable builds them.
      absl::StatusOr<v1::SweepSpec> spec = coordinator_->GetSpec(*sweep_id);
      if (!spec.ok()) return spec.status();
      absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(*spec);
      if (!sweep.ok()) return sweep.status();
      absl::StatusOr<std::vector<StoredPoint>> points =
          coordinator_->Points(*sweep_id, /*with_arrays=*/true);
      if (!points.ok()) return points.status();
      absl::StatusOr<std::vector<v1::FitRow>> rows =
          BuildFitTable(*points, {sweep->dc_scale, sweep->cycles, sweep->dt});
      if (!rows.ok()) return rows.status();
      v1::GetFitTableResponse proto;
      for (v1::FitRow& row : *rows) *proto.add_rows() = std::move(row);
      return ProtoJson(proto);
    });
  }

  if (parts.size() == 3 && parts[2] == "boundaries") {
    absl::StatusOr<Params> params =
        Params::Parse(request, {"metric", "joint", "resolver", "rho", "w0"});
    if (!params.ok()) return fail(params.status());
    absl::StatusOr<int64_t> joint = params->Int("joint", 1, 1, 1000);
    if (!joint.ok()) return fail(joint.status());
    v1::GetSurfaceRequest base;
    base.set_metric(params->Get("metric").value_or("regime"));
    base.set_x_axis("r");
    base.set_joint(static_cast<int>(*joint));
    AddFilters(*params, &base);
    const std::vector<SurfaceMetric> metrics = SurfaceMetrics();
    if (std::none_of(metrics.begin(), metrics.end(), [&](const SurfaceMetric& m) {
          return m.name == base.metric() && !m.spectrum;
        })) {
      return fail(absl::InvalidArgumentError(absl::StrCat(
          "unknown metric '", base.metric().substr(0, 64), "' for a boundary along r")));
    }
    std::string key;
    base.SerializeToString(&key);
    return cached(*sweep_id, "boundaries " + key, [&]() -> absl::StatusOr<json> {
      absl::StatusOr<std::vector<StoredPoint>> points =
          coordinator_->Points(*sweep_id, /*with_arrays=*/false);
      if (!points.ok()) return points.status();
      std::map<int, int> robots;
      for (const StoredPoint& p : *points) robots[p.ref.robot_index] = p.ref.joints;
      json out = json::array();
      // As `clpsweep refine` and the figures locate them
      // (client/boundaries.h): the metric along r, robot by robot.
      for (const auto& [robot, joints] : robots) {
        json b = {{"robot_index", robot}, {"joints", joints}};
        v1::GetSurfaceRequest r = base;
        (*r.mutable_where())["robot"] = absl::StrCat("#", robot);
        absl::StatusOr<v1::Surface> surface = BuildSurface(*points, r);
        if (!surface.ok()) {
          b["reason"] = std::string(surface.status().message());
          out.push_back(std::move(b));
          continue;
        }
        if (surface->series_size() != 1) {
          b["reason"] = absl::StrCat("the metric along r splits into ", surface->series_size(),
                                     " curves for this robot; fix rho, w0 or resolver");
          out.push_back(std::move(b));
          continue;
        }
        const v1::Series& s = surface->series(0);
        std::vector<client::Sample> samples;
        for (int i = 0; i < s.x_size(); ++i) {
          std::optional<double> value;
          if (s.done(i)) value = s.values(i);
          samples.push_back({s.x(i), value});
        }
        absl::StatusOr<client::Bracket> bracket = client::LocateBoundary(std::move(samples));
        if (!bracket.ok()) {
          b["reason"] = std::string(bracket.status().message());
        } else {
          b["r_s"] = bracket->r_s;
          b["lo"] = bracket->lo;
          b["hi"] = bracket->hi;
          b["left_mean"] = Number(bracket->left_mean);
          b["right_mean"] = Number(bracket->right_mean);
          b["significance"] = Number(bracket->significance);
          b["samples"] = bracket->samples;
        }
        out.push_back(std::move(b));
      }
      return json{{"metric", base.metric()}, {"boundaries", out}};
    });
  }

  if (parts.size() == 3 && parts[2] == "map") {
    absl::StatusOr<Params> params = Params::Parse(
        request, {"x", "y", "metric", "chaotic", "level", "joint", "robot", "resolver", "r", "rho",
                  "w0", "link_scale", "dls_lambda", "gp_gain"});
    if (!params.ok()) return fail(params.status());
    client::SweepMapQuery query;
    query.x_axis = params->Get("x").value_or("r");
    query.y_axis = params->Get("y").value_or("rho");
    query.metric = params->Get("metric").value_or("regime");
    absl::StatusOr<int64_t> chaotic = params->Int("chaotic", 0, 0, 1);
    if (!chaotic.ok()) return fail(chaotic.status());
    query.chaotic = *chaotic == 1;
    absl::StatusOr<int64_t> joint = params->Int("joint", 1, 1, 1000);
    if (!joint.ok()) return fail(joint.status());
    query.joint = static_cast<int>(*joint);
    if (std::optional<std::string> level = params->Get("level")) {
      double v = 0;
      if (!absl::SimpleAtod(*level, &v) || !std::isfinite(v)) {
        return fail(absl::InvalidArgumentError(
            absl::StrCat("parameter level='", level->substr(0, 64), "' is not a finite number")));
      }
      query.level = v;
    }
    if (params->Get("robot")) {
      absl::StatusOr<int64_t> robot = params->Int("robot", 0, 0, 1 << 20);
      if (!robot.ok()) return fail(robot.status());
      query.robots = {static_cast<int>(*robot)};
    }
    for (const char* axis : kGridAxes) {
      if (std::optional<std::string> value = params->Get(axis);
          value && axis != std::string("robot")) {
        query.where[axis] = *value;
      }
    }
    if (absl::Status s = client::CheckMapQuery(query); !s.ok()) return fail(s);
    std::string key =
        absl::StrCat(query.x_axis, " ", query.y_axis, " ", query.metric, " ", query.chaotic, " ",
                     query.joint, " ", query.level ? absl::StrFormat("%.17g", *query.level) : "-",
                     " ", query.robots.empty() ? -1 : query.robots[0]);
    for (const auto& [axis, value] : query.where) absl::StrAppend(&key, " ", axis, "=", value);
    return cached(*sweep_id, "map " + key, [&]() -> absl::StatusOr<json> {
      // The map `clpsweep plot --kind map` rebuilds from the same points
      // (client/map_plane.h, client/map.h): the sweep's grid as the coarse
      // grid, the plane's surface as GetSurface builds it.
      absl::StatusOr<v1::SweepSpec> spec = coordinator_->GetSpec(*sweep_id);
      if (!spec.ok()) return spec.status();
      absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(*spec);
      if (!sweep.ok()) return sweep.status();
      // A rebuild evaluates nothing: the budget only has to admit the
      // coarse grid, and the resolution is not used.
      query.budget = std::numeric_limits<int64_t>::max();
      absl::StatusOr<client::MapOptions> options = client::MapOptionsFor(*sweep, query);
      if (!options.ok()) return options.status();
      absl::StatusOr<std::vector<std::pair<int, int>>> robots = client::MapRobots(*spec, query);
      if (!robots.ok()) return robots.status();
      json maps = json::array();
      for (const auto& [robot, joints] : *robots) {
        // The plane's points alone, by their place, as GetSurface reads them.
        absl::StatusOr<SurfaceRead> read =
            ReadSurfaceOver(coordinator_->store(), client::PlaneRequest(*sweep_id, query, robot));
        if (!read.ok()) return read.status();
        absl::StatusOr<std::vector<client::MapPoint>> plane =
            client::PlanePoints(read->surface, query);
        if (!plane.ok()) {
          return absl::Status(plane.status().code(),
                              absl::StrCat(joints, "R: ", plane.status().message()));
        }
        absl::StatusOr<client::MapResult> map = client::RebuildMap(*options, *plane);
        if (!map.ok()) return map.status();
        json one = client::MapJson({robot, joints, *options, *std::move(map)}, query,
                                   /*learned=*/false);
        // Each point's index in the sweep, for the page to link it to its
        // point page: the surface's one series holds the plane (PlanePoints).
        const v1::Series& series = read->surface.series(0);
        std::map<std::pair<double, double>, int64_t> index_at;
        for (int iy = 0; iy < series.y_size(); ++iy) {
          for (int ix = 0; ix < series.x_size(); ++ix) {
            const int64_t index = read->cell_points[0][iy * series.x_size() + ix];
            if (index >= 0) index_at[{series.x(ix), series.y(iy)}] = index;
          }
        }
        for (json& point : one["points"]) {
          auto it = index_at.find({point["x"].get<double>(), point["y"].get<double>()});
          point["index"] = it != index_at.end() ? json(it->second) : json(nullptr);
        }
        maps.push_back(std::move(one));
      }
      return json{{"maps", std::move(maps)}};
    });
  }

  if (parts.size() == 4 && parts[2] == "points") {
    absl::StatusOr<Params> params = Params::Parse(request, {"arrays"});
    if (!params.ok()) return fail(params.status());
    absl::StatusOr<int64_t> arrays = params->Int("arrays", 1, 0, 1);
    if (!arrays.ok()) return fail(arrays.status());
    absl::StatusOr<int64_t> index = PathId(parts[3], "point index", 0);
    if (!index.ok()) return fail(index.status());
    absl::StatusOr<StoredPoint> point = coordinator_->Point(*sweep_id, *index);
    if (!point.ok()) return fail(point.status());
    // As GetPoint answers it.
    v1::GetPointResponse proto;
    PointToProto(*point, proto.mutable_coordinates(), proto.mutable_result());
    if (*arrays == 0) {
      for (v1::JointResult& j : *proto.mutable_result()->mutable_joints()) {
        j.clear_spectrum_ratio();
        j.clear_spectrum_magnitude();
        j.clear_phase_q();
        j.clear_phase_qd();
        j.clear_response_w();
        j.clear_response_re();
        j.clear_response_im();
        j.clear_response_bins();
      }
      proto.mutable_result()->clear_settle_steps();
    }
    absl::StatusOr<json> body = ProtoJson(proto);
    if (!body.ok()) return fail(body.status());
    return reply(*body);
  }

  return fail(absl::NotFoundError(absl::StrCat("no route ", path.substr(0, 128),
                                               "; the API is described in docs/DASHBOARD.md")));
}

}  // namespace clpsweep::server
