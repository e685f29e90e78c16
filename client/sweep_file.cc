#include "client/sweep_file.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_replace.h"
#include "absl/types/span.h"
#include "client/closest.h"
#include "common/file.h"
#include "proto/convert.h"

namespace clpsweep::client {
namespace {

// ordered_json keeps the keys in file order, so problems are reported in
// the order a user reads the file.
using Json = nlohmann::ordered_json;

// A hand-written file with hundreds of bad values needs the first few
// reasons, not a message of megabytes.
constexpr size_t kMaxListedProblems = 20;

// Every float up to this magnitude that is an integer is exactly the integer
// the user wrote; beyond it "1e17" may not be.
constexpr double kMaxExactInteger = 9007199254740992.0;  // 2^53

constexpr absl::string_view kTopLevel = "top level";

// The spec's axis under a top-level key, or null when the key names none.
v1::Axis* AxisField(absl::string_view key, v1::SweepSpec* spec) {
  if (key == "r") return spec->mutable_r();
  if (key == "rho") return spec->mutable_rho();
  if (key == "w0") return spec->mutable_w0();
  if (key == "dls_lambda") return spec->mutable_dls_lambda();
  if (key == "gp_gain") return spec->mutable_gp_gain();
  if (key == "link_scale") return spec->mutable_link_scale();
  return nullptr;
}

constexpr absl::string_view kTopKeys[] = {"name",
                                          "robots",
                                          "resolver",
                                          "resolvers",
                                          "r",
                                          "rho",
                                          "w0",
                                          "dls_lambda",
                                          "gp_gain",
                                          "link_scale",
                                          "dt",
                                          "cycles",
                                          "transient",
                                          "transient_cycles",
                                          "settle_tol",
                                          "settle_cycles",
                                          "max_transient_cycles",
                                          "stall_cycles",
                                          "analyses",
                                          "options",
                                          "q0",
                                          "points_per_job",
                                          "unreachable"};
constexpr absl::string_view kOptionKeys[] = {
    "j_min",          "j_max",     "f_max",     "decimation", "phase_plane_points",
    "channel",        "amplitude", "sigma",     "seed",       "bands",
    "w_max",          "w_min",     "estimator", "dc_scale",   "dim_l_blocks",
    "response_cycles", "lyapunov_every", "lyapunov_blocks", "lyapunov_points"};
constexpr absl::string_view kRobotKeys[] = {"joints", "links", "masses"};
constexpr absl::string_view kResolverKeys[] = {"kind", "dls_lambda", "gp_gain"};
constexpr absl::string_view kAxisKeys[] = {"values", "start", "stop", "step", "count"};

// Spellings of the paper's symbols that a user may reach for.
struct Alias {
  absl::string_view alias, key;
};
constexpr Alias kTopAliases[] = {{"nc", "cycles"}, {"nt", "transient_cycles"}, {"omega0", "w0"}};

struct EnumName {
  absl::string_view name;  // as written in files and shown in messages
  int value;
};
constexpr EnumName kResolverNames[] = {{"CLP", v1::RESOLVER_CLP},
                                       {"OLP", v1::RESOLVER_OLP},
                                       {"DLS", v1::RESOLVER_DLS},
                                       {"GP", v1::RESOLVER_GP}};
constexpr EnumName kAnalysisNames[] = {{"DIMENSIONS", v1::ANALYSIS_DIMENSIONS},
                                       {"SPECTRUM", v1::ANALYSIS_SPECTRUM},
                                       {"PHASE_PLANE", v1::ANALYSIS_PHASE_PLANE},
                                       {"DOUBLET", v1::ANALYSIS_DOUBLET},
                                       {"NOISE", v1::ANALYSIS_NOISE},
                                       {"LYAPUNOV", v1::ANALYSIS_LYAPUNOV}};
constexpr EnumName kChannelNames[] = {{"x", v1::CHANNEL_X}, {"y", v1::CHANNEL_Y}};
constexpr EnumName kTransientNames[] = {{"settle", v1::TRANSIENT_MODE_SETTLE},
                                        {"fixed", v1::TRANSIENT_MODE_FIXED}};
constexpr EnumName kUnreachableNames[] = {{"refuse", v1::UNREACHABLE_POINTS_REFUSE},
                                          {"skip", v1::UNREACHABLE_POINTS_SKIP}};
constexpr EnumName kEstimatorNames[] = {{"H1", v1::RESPONSE_ESTIMATOR_H1},
                                        {"POWER_RATIO", v1::RESPONSE_ESTIMATOR_POWER_RATIO}};
constexpr EnumName kDcScaleNames[] = {{"MEAN", v1::DC_SCALE_MEAN},
                                      {"INTEGRAL", v1::DC_SCALE_INTEGRAL}};

// ------------------------------------------------------------- messages

bool IsIdentifier(absl::string_view key) {
  return !key.empty() && std::all_of(key.begin(), key.end(), [](char c) {
    return absl::ascii_isalnum(static_cast<unsigned char>(c)) || c == '_';
  });
}

// A string as a JSON literal, cut to `max_bytes` at a UTF-8 boundary.
std::string Quote(absl::string_view s, size_t max_bytes = 40) {
  std::string cut(s);
  if (cut.size() > max_bytes) {
    size_t n = max_bytes;
    while (n > 0 && (static_cast<unsigned char>(cut[n]) & 0xC0) == 0x80) --n;
    cut = absl::StrCat(cut.substr(0, n), "...");
  }
  return Json(cut).dump(-1, ' ', false, Json::error_handler_t::replace);
}

std::string Field(absl::string_view path, absl::string_view key) {
  const std::string name = IsIdentifier(key) ? std::string(key) : Quote(key);
  return path.empty() ? name : absl::StrCat(path, ".", name);
}

std::string Index(absl::string_view path, size_t i) { return absl::StrCat(path, "[", i, "]"); }

// What a value is, for "expected X, got ...".
std::string Describe(const Json& v) {
  switch (v.type()) {
    case Json::value_t::null:
      return "null";
    case Json::value_t::boolean:
      return v.get<bool>() ? "boolean true" : "boolean false";
    case Json::value_t::number_integer:
    case Json::value_t::number_unsigned:
    case Json::value_t::number_float:
      return absl::StrCat("number ", v.dump());
    case Json::value_t::string:
      return absl::StrCat("string ", Quote(v.get_ref<const std::string&>(), 24));
    case Json::value_t::array:
      return "array";
    case Json::value_t::object:
      return "object";
    default:
      return v.type_name();
  }
}

std::string QuotedList(absl::Span<const absl::string_view> names) {
  return absl::StrJoin(names, ", ", [](std::string* out, absl::string_view n) {
    absl::StrAppend(out, "\"", n, "\"");
  });
}

std::string EnumToName(int value, absl::Span<const EnumName> names, const std::string& fallback) {
  for (const EnumName& n : names) {
    if (n.value == value) return std::string(n.name);
  }
  return fallback;
}

// ------------------------------------------------------------- problems

class Problems {
 public:
  void Add(absl::string_view path, absl::string_view reason) {
    list_.push_back(absl::StrCat(path.empty() ? kTopLevel : path, ": ", reason));
  }
  // A problem that is located by other means than a path.
  void AddMessage(std::string message) { list_.push_back(std::move(message)); }
  bool empty() const { return list_.empty(); }

  absl::Status ToStatus() const {
    if (list_.size() <= kMaxListedProblems) {
      return absl::InvalidArgumentError(absl::StrJoin(list_, "; "));
    }
    const absl::Span<const std::string> listed(list_.data(), kMaxListedProblems);
    return absl::InvalidArgumentError(absl::StrCat(absl::StrJoin(listed, "; "), "; and ",
                                                   list_.size() - kMaxListedProblems,
                                                   " more problems"));
  }

 private:
  std::vector<std::string> list_;
};

// ------------------------------------------------------------- syntax

// A first pass over the text, through nlohmann's SAX interface so that no
// exception is thrown: it finds a syntax error with its line and column,
// and keys given twice in one object, which the DOM parser would silently
// resolve to the last value.
class SyntaxChecker final : public nlohmann::json_sax<Json> {
 public:
  SyntaxChecker(absl::string_view text, Problems* problems) : text_(text), problems_(problems) {}

  bool null() override { return Value(); }
  bool boolean(bool) override { return Value(); }
  bool number_integer(number_integer_t) override { return Value(); }
  bool number_unsigned(number_unsigned_t) override { return Value(); }
  bool number_float(number_float_t, const string_t&) override { return Value(); }
  bool string(string_t&) override { return Value(); }
  bool binary(binary_t&) override { return Value(); }
  bool start_object(std::size_t) override {
    Value();
    frames_.emplace_back().is_object = true;
    return true;
  }
  bool key(string_t& key) override {
    Frame& frame = frames_.back();
    frame.key = key;
    if (!frame.keys.insert(key).second) {
      problems_->Add(Path(), "duplicate key: each key may be given once");
    }
    return true;
  }
  bool end_object() override {
    frames_.pop_back();
    return true;
  }
  bool start_array(std::size_t) override {
    Value();
    frames_.emplace_back();
    return true;
  }
  bool end_array() override {
    frames_.pop_back();
    return true;
  }
  bool parse_error(std::size_t position, const std::string& last_token,
                   const nlohmann::detail::exception& error) override {
    problems_->AddMessage(SyntaxMessage(position, last_token, error.what()));
    return false;
  }

 private:
  struct Frame {
    bool is_object = false;
    size_t values = 0;  // arrays: elements begun so far
    std::string key;    // objects: the current key
    std::set<std::string> keys;
  };

  bool Value() {
    if (!frames_.empty() && !frames_.back().is_object) ++frames_.back().values;
    return true;
  }

  // The path of the value being read. With `pending`, the innermost array
  // is between elements, so the path names the next one.
  std::string Path(bool pending = false) const {
    std::string path;
    for (size_t i = 0; i < frames_.size(); ++i) {
      const Frame& f = frames_[i];
      const bool next = pending && i + 1 == frames_.size();
      path = f.is_object ? Field(path, f.key)
                         : Index(path, next || f.values == 0 ? f.values : f.values - 1);
    }
    return path;
  }

  // "invalid JSON at line L, column C (near PATH): REASON". nlohmann's own
  // text gives the position only for some errors, so it is recomputed here
  // from the offset of the last character read (1-based).
  std::string SyntaxMessage(size_t position, absl::string_view last_token,
                            absl::string_view what) const {
    const size_t consumed = std::min(position == 0 ? 0 : position - 1, text_.size());
    const absl::string_view before = text_.substr(0, consumed);
    const size_t line = 1 + std::count(before.begin(), before.end(), '\n');
    const size_t last_newline = before.rfind('\n');
    const size_t column =
        1 + (last_newline == absl::string_view::npos ? consumed : consumed - last_newline - 1);

    // "[json.exception.parse_error.101] parse error at line 1, column 7: R"
    absl::string_view reason = what;
    if (size_t end = reason.find("] "); end != absl::string_view::npos) {
      reason.remove_prefix(end + 2);
    }
    if (absl::StartsWith(reason, "parse error")) {
      if (size_t colon = reason.find(": "); colon != absl::string_view::npos) {
        reason.remove_prefix(colon + 2);
      }
    }
    std::string message = absl::StrCat("invalid JSON at line ", line, ", column ", column);
    const std::string path = Path(absl::StrContains(reason, "while parsing value"));
    if (!path.empty()) absl::StrAppend(&message, " (near ", path, ")");
    // "; " separates the problems of a report, so none may contain it.
    absl::StrAppend(&message, ": ", absl::StrReplaceAll(reason, {{"; ", ", "}}));

    // The word being read when the lexer gave up, e.g. "N" of NaN.
    size_t start = last_token.size();
    while (start > 0 && (absl::ascii_isalpha(static_cast<unsigned char>(last_token[start - 1])) ||
                         last_token[start - 1] == '-' || last_token[start - 1] == '+')) {
      --start;
    }
    absl::string_view raw = last_token.substr(start);
    raw.remove_prefix(std::min(raw.find_first_not_of("+-"), raw.size()));
    const std::string word = absl::AsciiStrToLower(raw);
    // A lone lowercase "n" (the input ended there) is as likely a broken "null".
    if (!word.empty() && raw != "n" &&
        (absl::StartsWith("nan", word) || absl::StartsWith("infinity", word) ||
         absl::StartsWith(word, "inf"))) {
      absl::StrAppend(&message,
                      " (NaN and Infinity are not numbers in JSON, which has none: write a "
                      "finite number)");
    } else if (absl::StrContains(reason, "number overflow")) {
      absl::StrAppend(&message, " (too large for a double)");
    } else if (absl::StrContains(reason, "unexpected '}'") ||
               absl::StrContains(reason, "unexpected ']'")) {
      const size_t prev = before.find_last_not_of(" \t\r\n");
      if (prev != absl::string_view::npos && before[prev] == ',') {
        absl::StrAppend(&message, " (JSON allows no comma before a closing '}' or ']')");
      }
    }
    return message;
  }

  const absl::string_view text_;
  Problems* const problems_;
  std::vector<Frame> frames_;
};

// ------------------------------------------------------------- the sweep

// Reads the JSON tree into the proto. Every method records what is wrong in
// `problems_` and carries on, so that one pass finds every problem; the
// partial proto is thrown away by the caller when there is any.
class SweepParser {
 public:
  explicit SweepParser(Problems* problems) : problems_(problems) {}

  v1::SweepSpec Parse(const Json& top) {
    v1::SweepSpec spec;
    bool has_resolver = false, has_resolvers = false;
    for (auto it = top.begin(); it != top.end(); ++it) {
      const std::string& key = it.key();
      const Json& v = it.value();
      const std::string path = Field("", key);
      if (key == "name") {
        if (auto s = String(v, path)) spec.set_name(*s);
      } else if (key == "robots") {
        Robots(v, path, &spec);
      } else if (key == "resolver") {
        has_resolver = true;
        if (v.is_array()) {
          problems_->Add(path,
                         "expected one resolver (a name or an object), got array "
                         "(use \"resolvers\" for a list)");
        } else {
          Resolver(v, path, spec.add_resolvers());
        }
      } else if (key == "resolvers") {
        has_resolvers = true;
        if (!v.is_array()) {
          problems_->Add(path, absl::StrCat("expected an array of resolvers, got ", Describe(v),
                                            " (use \"resolver\" for one)"));
        } else if (v.empty()) {
          problems_->Add(path, "expected at least one resolver (leave the key out for CLP)");
        } else {
          for (size_t i = 0; i < v.size(); ++i) {
            Resolver(v[i], Index(path, i), spec.add_resolvers());
          }
        }
      } else if (v1::Axis* axis = AxisField(key, &spec)) {
        Axis(v, path, axis);
      } else if (key == "dt") {
        if (auto x = Double(v, path)) spec.set_dt(*x);
      } else if (key == "cycles") {
        if (auto n = Int32(v, path)) spec.set_cycles(*n);
      } else if (key == "transient") {
        if (v.is_number()) {
          Expected(path, "a transient mode name (settle, fixed)", v,
                   " (a count of cycles goes in \"transient_cycles\")");
        } else if (auto m = Enum(v, path, "transient mode", "TRANSIENT_MODE_", kTransientNames)) {
          spec.set_transient(static_cast<v1::TransientMode>(*m));
        }
      } else if (key == "transient_cycles") {
        if (auto n = Int32(v, path)) spec.set_transient_cycles(*n);
      } else if (key == "settle_tol") {
        if (auto x = Double(v, path)) spec.set_settle_tol(*x);
      } else if (key == "settle_cycles") {
        if (auto n = Int32(v, path)) spec.set_settle_cycles(*n);
      } else if (key == "max_transient_cycles") {
        if (auto n = Int32(v, path)) spec.set_max_transient_cycles(*n);
      } else if (key == "stall_cycles") {
        if (auto n = Int32(v, path)) spec.set_stall_cycles(*n);
      } else if (key == "analyses") {
        Analyses(v, path, &spec);
      } else if (key == "options") {
        v1::AnalysisOptions options;
        Options(v, path, &options);
        if (options.ByteSizeLong() > 0) *spec.mutable_options() = std::move(options);
      } else if (key == "q0") {
        Doubles(v, path, /*allow_empty=*/true, spec.mutable_q0());
      } else if (key == "points_per_job") {
        if (auto n = Int32(v, path)) spec.set_points_per_job(*n);
      } else if (key == "unreachable") {
        if (auto m = Enum(v, path, "policy", "UNREACHABLE_POINTS_",
                          kUnreachableNames)) {
          spec.set_unreachable(static_cast<v1::UnreachablePoints>(*m));
        }
      } else {
        UnknownTopKey(key, path);
      }
    }
    if (has_resolver && has_resolvers) {
      problems_->Add("resolver", "give either \"resolver\" or \"resolvers\", not both");
    }
    if (!top.contains("robots")) {
      problems_->Add("robots", "missing: the arms to simulate, e.g. [3, 4] (required)");
    }
    if (!top.contains("r")) {
      problems_->Add("r", "missing: the distance of the circle's centre, m (required)");
    }
    if (!top.contains("rho")) {
      problems_->Add("rho", "missing: the radius of the circle, m (required)");
    }
    return spec;
  }

 private:
  // ---- scalars

  std::optional<std::string> String(const Json& v, const std::string& path) {
    if (v.is_string()) return v.get<std::string>();
    Expected(path, "a string", v);
    return std::nullopt;
  }

  std::optional<double> Double(const Json& v, const std::string& path) {
    if (!v.is_number()) {
      Expected(path, "a number", v);
      return std::nullopt;
    }
    const double x = v.get<double>();
    if (!std::isfinite(x)) {  // nlohmann refuses overflow; this is a guard
      problems_->Add(path, absl::StrCat("expected a finite number, got ", v.dump()));
      return std::nullopt;
    }
    return x;
  }

  // An integer in [min, max]. A float is taken when it is an exact integer
  // (3.0, 1e3), as JSON Schema's "integer" does.
  std::optional<int64_t> Integer(const Json& v, const std::string& path, int64_t min, int64_t max) {
    const auto out_of_range = [&] {
      problems_->Add(
          path, absl::StrCat("number ", v.dump(), " is out of range (", min, " to ", max, ")"));
      return std::nullopt;
    };
    if (v.is_number_unsigned()) {
      const uint64_t u = v.get<uint64_t>();
      if (u > static_cast<uint64_t>(max)) return out_of_range();
      return static_cast<int64_t>(u);
    }
    if (v.is_number_integer()) {
      const int64_t i = v.get<int64_t>();
      if (i < min || i > max) return out_of_range();
      return i;
    }
    if (v.is_number_float()) {
      const double x = v.get<double>();
      if (!std::isfinite(x) || x != std::floor(x)) {
        Expected(path, "an integer", v);
        return std::nullopt;
      }
      if (x < static_cast<double>(min) || x > static_cast<double>(max)) return out_of_range();
      if (std::fabs(x) > kMaxExactInteger) {
        problems_->Add(path, absl::StrCat("number ", v.dump(),
                                          " is too large to be exact as a float (write the "
                                          "integer in digits)"));
        return std::nullopt;
      }
      return static_cast<int64_t>(x);
    }
    Expected(path, "an integer", v);
    return std::nullopt;
  }

  std::optional<int32_t> Int32(const Json& v, const std::string& path) {
    const auto n =
        Integer(v, path, std::numeric_limits<int32_t>::min(), std::numeric_limits<int32_t>::max());
    if (!n) return std::nullopt;
    return static_cast<int32_t>(*n);
  }

  std::optional<int64_t> Int64(const Json& v, const std::string& path) {
    return Integer(v, path, std::numeric_limits<int64_t>::min(),
                   std::numeric_limits<int64_t>::max());
  }

  // As Integer, for the full range of uint64 (a negative value is refused).
  std::optional<uint64_t> Uint64(const Json& v, const std::string& path) {
    if (v.is_number_unsigned()) return v.get<uint64_t>();
    if (v.is_number_integer() && v.get<int64_t>() >= 0) {  // "-0"
      return static_cast<uint64_t>(v.get<int64_t>());
    }
    if (v.is_number_float()) {
      const double x = v.get<double>();
      if (std::isfinite(x) && x == std::floor(x) && x >= 0) {
        if (x >= 18446744073709551616.0) {  // 2^64
          problems_->Add(path, absl::StrCat("number ", v.dump(), " is out of range (0 to ",
                                            std::numeric_limits<uint64_t>::max(), ")"));
          return std::nullopt;
        }
        if (x > kMaxExactInteger) {
          problems_->Add(path, absl::StrCat("number ", v.dump(),
                                            " is too large to be exact as a float (write the "
                                            "integer in digits)"));
          return std::nullopt;
        }
        return static_cast<uint64_t>(x);
      }
    }
    Expected(path, "a non-negative integer", v);
    return std::nullopt;
  }

  template <typename Repeated>
  void Doubles(const Json& v, const std::string& path, bool allow_empty, Repeated* out) {
    if (!v.is_array()) {
      Expected(path, "an array of numbers", v);
      return;
    }
    if (v.empty() && !allow_empty) problems_->Add(path, "expected at least one number");
    for (size_t i = 0; i < v.size(); ++i) {
      if (auto x = Double(v[i], Index(path, i))) out->Add(*x);
    }
  }

  // The enum value named by `v` (any case, with or without the proto's
  // `prefix`), or nullopt after recording why not.
  std::optional<int> Enum(const Json& v, const std::string& path, absl::string_view what,
                          absl::string_view prefix, absl::Span<const EnumName> names) {
    std::vector<absl::string_view> spellings;
    for (const EnumName& n : names) spellings.push_back(n.name);
    const std::string choices = absl::StrJoin(spellings, ", ");
    if (!v.is_string()) {
      Expected(path, absl::StrCat("a ", what, " name (", choices, ")"), v);
      return std::nullopt;
    }
    absl::string_view name = v.get_ref<const std::string&>();
    if (absl::StartsWithIgnoreCase(name, prefix)) name.remove_prefix(prefix.size());
    for (const EnumName& n : names) {
      if (absl::EqualsIgnoreCase(name, n.name)) return n.value;
    }
    std::string reason = absl::StrCat("unknown ", what, " ", Quote(v.get<std::string>()), " (");
    if (std::string near = Closest(name, spellings); !near.empty()) {
      absl::StrAppend(&reason, "did you mean \"", near, "\"? ");
    }
    absl::StrAppend(&reason, "one of ", choices, ")");
    problems_->Add(path, reason);
    return std::nullopt;
  }

  void Expected(const std::string& path, absl::string_view what, const Json& got,
                absl::string_view hint = "") {
    problems_->Add(path, absl::StrCat("expected ", what, ", got ", Describe(got), hint));
  }

  bool ExpectObject(const Json& v, const std::string& path, absl::string_view what) {
    if (v.is_object()) return true;
    Expected(path, what, v);
    return false;
  }

  void UnknownKey(const std::string& path, absl::string_view key,
                  absl::Span<const absl::string_view> known, absl::string_view hint = "") {
    std::string reason = "unknown key (";
    if (!hint.empty()) {
      absl::StrAppend(&reason, hint, ")");
    } else if (std::string near = Closest(key, known); !near.empty()) {
      absl::StrAppend(&reason, "did you mean \"", near, "\"?)");
    } else {
      absl::StrAppend(&reason, "known keys: ", QuotedList(known), ")");
    }
    problems_->Add(path, reason);
  }

  void UnknownTopKey(const std::string& key, const std::string& path) {
    const std::string lower = absl::AsciiStrToLower(key);
    for (const Alias& a : kTopAliases) {
      if (lower == a.alias) {
        return UnknownKey(path, key, kTopKeys, absl::StrCat("did you mean \"", a.key, "\"?"));
      }
    }
    for (absl::string_view option : kOptionKeys) {
      if (key == option) {
        return UnknownKey(path, key, kTopKeys, "it belongs in \"options\"");
      }
    }
    UnknownKey(path, key, kTopKeys);
  }

  // ---- parts of the sweep

  void Robots(const Json& v, const std::string& path, v1::SweepSpec* spec) {
    if (!v.is_array()) {
      Expected(path, "an array of robots (e.g. [3, 4])", v);
      return;
    }
    if (v.empty()) problems_->Add(path, "expected at least one robot");
    for (size_t i = 0; i < v.size(); ++i) Robot(v[i], Index(path, i), spec->add_robots());
  }

  void Robot(const Json& v, const std::string& path, v1::Robot* robot) {
    if (v.is_number()) {
      if (auto k = Int32(v, path)) robot->set_joints(*k);
      return;
    }
    if (!ExpectObject(v, path,
                      "a robot: a number of joints, {\"joints\": k} or {\"links\": [...]}")) {
      return;
    }
    // A key that is missing because it was misspelt is reported once, as
    // the unknown key.
    bool unknown_key = false;
    for (auto it = v.begin(); it != v.end(); ++it) {
      const std::string field = Field(path, it.key());
      if (it.key() == "joints") {
        if (auto k = Int32(it.value(), field)) robot->set_joints(*k);
      } else if (it.key() == "links") {
        Doubles(it.value(), field, /*allow_empty=*/false, robot->mutable_links());
      } else if (it.key() == "masses") {
        Doubles(it.value(), field, /*allow_empty=*/true, robot->mutable_masses());
      } else {
        UnknownKey(field, it.key(), kRobotKeys);
        unknown_key = true;
      }
    }
    if (!unknown_key && !v.contains("joints") && !v.contains("links")) {
      problems_->Add(path, "a robot needs \"joints\" or \"links\"");
    }
  }

  void Resolver(const Json& v, const std::string& path, v1::ResolverSpec* resolver) {
    constexpr absl::string_view kWhat = "resolver";
    if (v.is_string()) {
      if (auto kind = Enum(v, path, kWhat, "RESOLVER_", kResolverNames)) {
        resolver->set_kind(static_cast<v1::Resolver>(*kind));
      }
      return;
    }
    if (!ExpectObject(v, path, "a resolver: a name (CLP, OLP, DLS, GP) or {\"kind\": ...}")) {
      return;
    }
    std::optional<int> kind;
    bool unknown_key = false;
    for (auto it = v.begin(); it != v.end(); ++it) {
      const std::string field = Field(path, it.key());
      if (it.key() == "kind") {
        kind = Enum(it.value(), field, kWhat, "RESOLVER_", kResolverNames);
        if (kind) resolver->set_kind(static_cast<v1::Resolver>(*kind));
      } else if (it.key() == "dls_lambda") {
        if (auto x = Double(it.value(), field)) resolver->set_dls_lambda(*x);
      } else if (it.key() == "gp_gain") {
        if (auto x = Double(it.value(), field)) resolver->set_gp_gain(*x);
      } else {
        UnknownKey(field, it.key(), kResolverKeys);
        unknown_key = true;
      }
    }
    if (!unknown_key && !v.contains("kind")) {
      problems_->Add(path, "a resolver object needs \"kind\" (CLP, OLP, DLS or GP)");
    }
    // A parameter another resolver would ignore is a mistake, not a no-op:
    // the coordinator's own rule (the field is set even when its value was
    // bad, so that it is judged here all the same).
    if (kind) {
      v1::ResolverSpec judged = *resolver;
      if (v.contains("dls_lambda")) judged.set_dls_lambda(judged.dls_lambda());
      if (v.contains("gp_gain")) judged.set_gp_gain(judged.gp_gain());
      for (const wire::FieldProblem& p : wire::ResolverSpecProblems(judged)) {
        problems_->Add(Field(path, p.field), p.reason);
      }
    }
  }

  void Axis(const Json& v, const std::string& path, v1::Axis* axis) {
    if (v.is_number()) {
      if (auto x = Double(v, path)) axis->add_values(*x);
      return;
    }
    if (v.is_array()) {
      if (v.empty()) problems_->Add(path, "expected at least one value");
      for (size_t i = 0; i < v.size(); ++i) {
        if (auto x = Double(v[i], Index(path, i))) axis->add_values(*x);
      }
      return;
    }
    if (!ExpectObject(v, path,
                      "an axis: a number, an array of numbers, {\"values\": [...]} or "
                      "{\"start\", \"stop\", \"step\" or \"count\"}")) {
      return;
    }
    bool unknown_key = false;
    for (auto it = v.begin(); it != v.end(); ++it) {
      const std::string field = Field(path, it.key());
      const Json& x = it.value();
      if (it.key() == "values") {
        Doubles(x, field, /*allow_empty=*/false, axis->mutable_values());
      } else if (it.key() == "start") {
        if (auto d = Double(x, field)) axis->set_start(*d);
      } else if (it.key() == "stop") {
        if (auto d = Double(x, field)) axis->set_stop(*d);
      } else if (it.key() == "step") {
        if (auto d = Double(x, field)) axis->set_step(*d);
      } else if (it.key() == "count") {
        if (auto n = Int64(x, field)) axis->set_count(*n);
      } else {
        UnknownKey(field, it.key(), kAxisKeys);
        unknown_key = true;
      }
    }
    // The form is judged by the keys present, whatever their values, so a
    // bad value is reported once and not again as a missing key; so is a
    // misspelt key.
    const bool values = v.contains("values"), start = v.contains("start"),
               stop = v.contains("stop"), step = v.contains("step"), count = v.contains("count");
    if (values) {
      if (start || stop || step || count) {
        problems_->Add(path,
                       "give either \"values\" or \"start\"/\"stop\" with \"step\" or \"count\", "
                       "not both");
      }
      return;
    }
    if (unknown_key) return;
    if (!start && !stop && !step && !count) {
      problems_->Add(path,
                     "expected \"values\", or \"start\" and \"stop\" with \"step\" or \"count\"");
      return;
    }
    if (!start || !stop) problems_->Add(path, "a range needs both \"start\" and \"stop\"");
    if (step && count) {
      problems_->Add(path, "give either \"step\" or \"count\", not both");
    } else if (!step && !count) {
      problems_->Add(path, "a range needs \"step\" or \"count\"");
    }
  }

  void Analyses(const Json& v, const std::string& path, v1::SweepSpec* spec) {
    if (!v.is_array()) {
      Expected(path, "an array of analyses (e.g. [\"DIMENSIONS\"])", v);
      return;
    }
    if (v.empty()) {
      problems_->Add(path,
                     "expected at least one analysis (leave the key out for DIMENSIONS, "
                     "SPECTRUM)");
    }
    for (size_t i = 0; i < v.size(); ++i) {
      const std::string field = Index(path, i);
      const auto a = Enum(v[i], field, "analysis", "ANALYSIS_", kAnalysisNames);
      if (!a) continue;
      if (std::find(spec->analyses().begin(), spec->analyses().end(), *a) !=
          spec->analyses().end()) {
        problems_->Add(field, absl::StrCat(EnumToName(*a, kAnalysisNames, ""), " is listed twice"));
        continue;
      }
      spec->add_analyses(static_cast<v1::Analysis>(*a));
    }
  }

  void Options(const Json& v, const std::string& path, v1::AnalysisOptions* options) {
    if (!ExpectObject(v, path, "an object of analysis options")) return;
    for (auto it = v.begin(); it != v.end(); ++it) {
      const std::string& key = it.key();
      const std::string field = Field(path, key);
      const Json& x = it.value();
      if (key == "j_min") {
        if (auto n = Int32(x, field)) options->set_j_min(*n);
      } else if (key == "j_max") {
        if (auto n = Int32(x, field)) options->set_j_max(*n);
      } else if (key == "f_max") {
        if (auto d = Double(x, field)) options->set_f_max(*d);
      } else if (key == "decimation") {
        if (auto n = Int32(x, field)) options->set_decimation(*n);
      } else if (key == "phase_plane_points") {
        if (auto n = Int64(x, field)) options->set_phase_plane_points(*n);
      } else if (key == "channel") {
        if (auto c = Enum(x, field, "channel", "CHANNEL_", kChannelNames)) {
          options->set_channel(static_cast<v1::Channel>(*c));
        }
      } else if (key == "amplitude") {
        if (auto d = Double(x, field)) options->set_amplitude(*d);
      } else if (key == "sigma") {
        if (auto d = Double(x, field)) options->set_sigma(*d);
      } else if (key == "seed") {
        if (auto n = Uint64(x, field)) options->set_seed(*n);
      } else if (key == "bands") {
        if (auto n = Int32(x, field)) options->set_bands(*n);
      } else if (key == "w_max") {
        if (auto d = Double(x, field)) options->set_w_max(*d);
      } else if (key == "w_min") {
        if (auto d = Double(x, field)) options->set_w_min(*d);
      } else if (key == "estimator") {
        if (auto e = Enum(x, field, "estimator", "RESPONSE_ESTIMATOR_", kEstimatorNames)) {
          options->set_estimator(static_cast<v1::ResponseEstimator>(*e));
        }
      } else if (key == "dc_scale") {
        if (auto e = Enum(x, field, "DC scale", "DC_SCALE_", kDcScaleNames)) {
          options->set_dc_scale(static_cast<v1::DcScale>(*e));
        }
      } else if (key == "dim_l_blocks") {
        if (auto n = Int32(x, field)) options->set_dim_l_blocks(*n);
      } else if (key == "response_cycles") {
        if (auto n = Int32(x, field)) options->set_response_cycles(*n);
      } else if (key == "lyapunov_every") {
        if (auto n = Int32(x, field)) options->set_lyapunov_every(*n);
      } else if (key == "lyapunov_blocks") {
        if (auto n = Int32(x, field)) options->set_lyapunov_blocks(*n);
      } else if (key == "lyapunov_points") {
        if (auto n = Int32(x, field)) options->set_lyapunov_points(*n);
      } else if (std::find(std::begin(kTopKeys), std::end(kTopKeys), key) != std::end(kTopKeys)) {
        UnknownKey(field, key, kOptionKeys, "it belongs at the top level, not in \"options\"");
      } else {
        UnknownKey(field, key, kOptionKeys);
      }
    }
  }

  Problems* const problems_;
};

bool IsBlank(absl::string_view text) {
  return std::all_of(text.begin(), text.end(),
                     [](char c) { return absl::ascii_isspace(static_cast<unsigned char>(c)); });
}

// ------------------------------------------------------------- writing

Json AxisToJson(const v1::Axis& axis) {
  Json out = Json::object();
  if (axis.values_size() > 0) out["values"] = axis.values();
  if (axis.has_start()) out["start"] = axis.start();
  if (axis.has_stop()) out["stop"] = axis.stop();
  if (axis.has_step()) out["step"] = axis.step();
  if (axis.has_count()) out["count"] = axis.count();
  return out;
}

Json OptionsToJson(const v1::AnalysisOptions& o) {
  Json out = Json::object();
  if (o.has_j_min()) out["j_min"] = o.j_min();
  if (o.has_j_max()) out["j_max"] = o.j_max();
  if (o.has_f_max()) out["f_max"] = o.f_max();
  if (o.has_decimation()) out["decimation"] = o.decimation();
  if (o.has_phase_plane_points()) out["phase_plane_points"] = o.phase_plane_points();
  if (o.channel() != v1::CHANNEL_UNSPECIFIED) {
    out["channel"] = EnumToName(o.channel(), kChannelNames, v1::Channel_Name(o.channel()));
  }
  if (o.has_amplitude()) out["amplitude"] = o.amplitude();
  if (o.has_sigma()) out["sigma"] = o.sigma();
  if (o.has_seed()) out["seed"] = o.seed();
  if (o.has_bands()) out["bands"] = o.bands();
  if (o.has_w_max()) out["w_max"] = o.w_max();
  if (o.has_w_min()) out["w_min"] = o.w_min();
  if (o.estimator() != v1::RESPONSE_ESTIMATOR_UNSPECIFIED) {
    out["estimator"] =
        EnumToName(o.estimator(), kEstimatorNames, v1::ResponseEstimator_Name(o.estimator()));
  }
  if (o.dc_scale() != v1::DC_SCALE_UNSPECIFIED) {
    out["dc_scale"] = EnumToName(o.dc_scale(), kDcScaleNames, v1::DcScale_Name(o.dc_scale()));
  }
  if (o.has_dim_l_blocks()) out["dim_l_blocks"] = o.dim_l_blocks();
  if (o.has_response_cycles()) out["response_cycles"] = o.response_cycles();
  if (o.has_lyapunov_every()) out["lyapunov_every"] = o.lyapunov_every();
  if (o.has_lyapunov_blocks()) out["lyapunov_blocks"] = o.lyapunov_blocks();
  if (o.has_lyapunov_points()) out["lyapunov_points"] = o.lyapunov_points();
  return out;
}

}  // namespace

absl::StatusOr<v1::SweepSpec> ParseSweepJson(absl::string_view text_view) {
  const std::string text(text_view);
  if (IsBlank(text)) {
    return absl::InvalidArgumentError(
        "the sweep is empty: expected a JSON object such as "
        "{\"robots\": [3], \"r\": 1, \"rho\": 0.1}");
  }
  Problems problems;
  SyntaxChecker checker(text, &problems);
  const bool syntax_ok = Json::sax_parse(text, &checker, Json::input_format_t::json,
                                         /*strict=*/true, /*ignore_comments=*/true);
  if (!syntax_ok) return problems.ToStatus();
  const Json top = Json::parse(text, /*cb=*/nullptr, /*allow_exceptions=*/false,
                               /*ignore_comments=*/true);
  if (top.is_discarded()) {  // the SAX pass accepted it, so this is not expected
    return absl::InvalidArgumentError("top level: invalid JSON");
  }
  if (!top.is_object()) {
    return absl::InvalidArgumentError(
        absl::StrCat(kTopLevel, ": expected an object of sweep keys, got ", Describe(top)));
  }
  v1::SweepSpec spec = SweepParser(&problems).Parse(top);
  if (!problems.empty()) return problems.ToStatus();
  return spec;
}

absl::StatusOr<v1::SweepSpec> ReadSweepFile(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFile(path);
  if (!text.ok()) return text.status();
  absl::StatusOr<v1::SweepSpec> spec = ParseSweepJson(*text);
  if (!spec.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", spec.status().message()));
  }
  return spec;
}

nlohmann::ordered_json SweepSpecToJson(const v1::SweepSpec& spec) {
  Json out = Json::object();
  if (!spec.name().empty()) out["name"] = spec.name();
  Json robots = Json::array();
  for (const v1::Robot& robot : spec.robots()) {
    Json r = Json::object();
    if (robot.joints() != 0 || robot.links_size() == 0) r["joints"] = robot.joints();
    if (robot.links_size() > 0) r["links"] = robot.links();
    if (robot.masses_size() > 0) r["masses"] = robot.masses();
    robots.push_back(std::move(r));
  }
  out["robots"] = std::move(robots);
  Json resolvers = Json::array();
  for (const v1::ResolverSpec& resolver : spec.resolvers()) {
    const std::string kind =
        EnumToName(resolver.kind(), kResolverNames, v1::Resolver_Name(resolver.kind()));
    if (!resolver.has_dls_lambda() && !resolver.has_gp_gain()) {
      resolvers.push_back(kind);
      continue;
    }
    Json r = {{"kind", kind}};
    if (resolver.has_dls_lambda()) r["dls_lambda"] = resolver.dls_lambda();
    if (resolver.has_gp_gain()) r["gp_gain"] = resolver.gp_gain();
    resolvers.push_back(std::move(r));
  }
  if (!resolvers.empty()) out["resolvers"] = std::move(resolvers);
  out["r"] = AxisToJson(spec.r());
  out["rho"] = AxisToJson(spec.rho());
  if (spec.has_w0()) {
    Json w0 = AxisToJson(spec.w0());
    if (!w0.empty()) out["w0"] = std::move(w0);
  }
  if (spec.has_dls_lambda()) out["dls_lambda"] = AxisToJson(spec.dls_lambda());
  if (spec.has_gp_gain()) out["gp_gain"] = AxisToJson(spec.gp_gain());
  if (spec.has_link_scale()) out["link_scale"] = AxisToJson(spec.link_scale());
  if (spec.has_dt()) out["dt"] = spec.dt();
  if (spec.has_cycles()) out["cycles"] = spec.cycles();
  if (spec.transient() != v1::TRANSIENT_MODE_UNSPECIFIED) {
    out["transient"] =
        EnumToName(spec.transient(), kTransientNames, v1::TransientMode_Name(spec.transient()));
  }
  if (spec.has_transient_cycles()) out["transient_cycles"] = spec.transient_cycles();
  if (spec.has_settle_tol()) out["settle_tol"] = spec.settle_tol();
  if (spec.has_settle_cycles()) out["settle_cycles"] = spec.settle_cycles();
  if (spec.has_max_transient_cycles()) out["max_transient_cycles"] = spec.max_transient_cycles();
  if (spec.has_stall_cycles()) out["stall_cycles"] = spec.stall_cycles();
  if (spec.analyses_size() > 0) {
    Json analyses = Json::array();
    for (int a : spec.analyses()) {
      analyses.push_back(EnumToName(a, kAnalysisNames, v1::Analysis_Name(a)));
    }
    out["analyses"] = std::move(analyses);
  }
  if (Json options = OptionsToJson(spec.options()); !options.empty()) {
    out["options"] = std::move(options);
  }
  if (spec.q0_size() > 0) out["q0"] = spec.q0();
  if (spec.has_points_per_job()) out["points_per_job"] = spec.points_per_job();
  if (spec.unreachable() != v1::UNREACHABLE_POINTS_UNSPECIFIED) {
    out["unreachable"] = EnumToName(spec.unreachable(), kUnreachableNames,
                                    v1::UnreachablePoints_Name(spec.unreachable()));
  }
  return out;
}

}  // namespace clpsweep::client
