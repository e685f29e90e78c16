#include "client/sweep_file.h"

#include <google/protobuf/text_format.h>
#include <google/protobuf/util/message_differencer.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "engine/sweep.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "proto/convert.h"

namespace clpsweep::client {
namespace {

using ::google::protobuf::util::MessageDifferencer;

::testing::AssertionResult Contains(const char* text_expr, const char* part_expr,
                                    absl::string_view text, absl::string_view part) {
  if (absl::StrContains(text, part)) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << text_expr << " does not contain " << part_expr
                                       << "\n  text: " << text << "\n  part: " << part;
}

::testing::AssertionResult Lacks(const char* text_expr, const char* part_expr,
                                 absl::string_view text, absl::string_view part) {
  if (!absl::StrContains(text, part)) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << text_expr << " contains " << part_expr << "\n  text: " << text << "\n  part: " << part;
}

#define EXPECT_HAS(text, part) EXPECT_PRED_FORMAT2(Contains, text, part)
#define EXPECT_LACKS(text, part) EXPECT_PRED_FORMAT2(Lacks, text, part)

template <typename T>
std::vector<T> Vec(const google::protobuf::RepeatedField<T>& field) {
  return std::vector<T>(field.begin(), field.end());
}

// examples/small-sweep.json, which must always be accepted as is.
constexpr char kSmallSweep[] = R"json({
  "name": "small",
  "robots": [{"joints": 3}, {"joints": 4}],
  "resolver": "CLP",
  "r": {"start": 0.5, "stop": 2.5, "step": 0.5},
  "rho": {"values": [0.1]},
  "w0": {"values": [3.0]},
  "dt": 0.001,
  "cycles": 20,
  "transient_cycles": 2,
  "analyses": ["DIMENSIONS", "SPECTRUM"]
}
)json";

// The source tree, from the build (not __FILE__, which a compiler cache may
// rewrite to a relative path).
std::filesystem::path RepoRoot() { return CLPSWEEP_SOURCE_DIR; }

v1::SweepSpec TextProto(const std::string& text) {
  v1::SweepSpec spec;
  EXPECT_TRUE(google::protobuf::TextFormat::ParseFromString(text, &spec)) << text;
  return spec;
}

// A minimal valid sweep (robots [3], r 1, rho 0.1) with the keys of `body`
// added.
std::string WithBase(const std::string& body) {
  return absl::StrCat(R"({"robots": [3], "r": 1, "rho": 0.1)", body.empty() ? "" : ", ", body, "}");
}

// The message of a refused parse (fails the test when it was accepted).
std::string ErrorOf(const std::string& text) {
  absl::StatusOr<v1::SweepSpec> spec = ParseSweepJson(text);
  EXPECT_FALSE(spec.ok()) << "accepted: " << text << "\n" << spec->DebugString();
  if (spec.ok()) return "";
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument) << spec.status();
  return std::string(spec.status().message());
}

v1::SweepSpec Parsed(const std::string& text) {
  absl::StatusOr<v1::SweepSpec> spec = ParseSweepJson(text);
  EXPECT_TRUE(spec.ok()) << spec.status() << "\nfor: " << text;
  return spec.ok() ? *spec : v1::SweepSpec();
}

void ExpectProtoEq(const v1::SweepSpec& actual, const v1::SweepSpec& expected) {
  std::string diff;
  MessageDifferencer differencer;
  differencer.ReportDifferencesToString(&diff);
  EXPECT_TRUE(differencer.Compare(expected, actual)) << diff;
}

// ------------------------------------------------------------- accepted

TEST(SweepFileTest, SmallSweepParsesToTheExpectedProto) {
  const v1::SweepSpec spec = Parsed(kSmallSweep);
  EXPECT_EQ(spec.name(), "small");
  ASSERT_EQ(spec.robots_size(), 2);
  EXPECT_EQ(spec.robots(0).joints(), 3);
  EXPECT_EQ(spec.robots(1).joints(), 4);
  EXPECT_EQ(spec.robots(0).links_size(), 0);
  EXPECT_EQ(spec.robots(0).masses_size(), 0);
  ASSERT_EQ(spec.resolvers_size(), 1);
  EXPECT_EQ(spec.resolvers(0).kind(), v1::RESOLVER_CLP);
  EXPECT_FALSE(spec.resolvers(0).has_dls_lambda());
  EXPECT_FALSE(spec.resolvers(0).has_gp_gain());
  EXPECT_EQ(spec.r().values_size(), 0);
  EXPECT_EQ(spec.r().start(), 0.5);
  EXPECT_EQ(spec.r().stop(), 2.5);
  EXPECT_EQ(spec.r().step(), 0.5);
  EXPECT_FALSE(spec.r().has_count());
  EXPECT_EQ(Vec(spec.rho().values()), (std::vector<double>{0.1}));
  EXPECT_FALSE(spec.rho().has_start());
  EXPECT_FALSE(spec.rho().has_stop());
  EXPECT_FALSE(spec.rho().has_step());
  EXPECT_FALSE(spec.rho().has_count());
  EXPECT_EQ(Vec(spec.w0().values()), (std::vector<double>{3.0}));
  ASSERT_TRUE(spec.has_dt());
  EXPECT_EQ(spec.dt(), 0.001);
  ASSERT_TRUE(spec.has_cycles());
  EXPECT_EQ(spec.cycles(), 20);
  ASSERT_TRUE(spec.has_transient_cycles());
  EXPECT_EQ(spec.transient_cycles(), 2);
  EXPECT_EQ(Vec(spec.analyses()),
            (std::vector<int>{v1::ANALYSIS_DIMENSIONS, v1::ANALYSIS_SPECTRUM}));
  EXPECT_FALSE(spec.has_options());
  EXPECT_EQ(spec.q0_size(), 0);
  EXPECT_FALSE(spec.has_points_per_job());

  ExpectProtoEq(spec, TextProto(R"pb(
                  name: "small"
                  robots { joints: 3 }
                  robots { joints: 4 }
                  resolvers { kind: RESOLVER_CLP }
                  r { start: 0.5 stop: 2.5 step: 0.5 }
                  rho { values: 0.1 }
                  w0 { values: 3 }
                  dt: 0.001
                  cycles: 20
                  transient_cycles: 2
                  analyses: [ ANALYSIS_DIMENSIONS, ANALYSIS_SPECTRUM ]
                )pb"));
}

TEST(SweepFileTest, OmittedKeysStayUnset) {
  const v1::SweepSpec spec = Parsed(WithBase(""));
  ExpectProtoEq(spec, TextProto(R"pb(
                  robots { joints: 3 }
                  r { values: 1 }
                  rho { values: 0.1 }
                )pb"));
  EXPECT_FALSE(spec.has_w0());
  EXPECT_FALSE(spec.has_dt());
  EXPECT_FALSE(spec.has_cycles());
  EXPECT_FALSE(spec.has_transient_cycles());
  EXPECT_FALSE(spec.has_points_per_job());
  EXPECT_EQ(spec.analyses_size(), 0);
  EXPECT_EQ(spec.resolvers_size(), 0);  // CLP, by the coordinator's default
}

TEST(SweepFileTest, RobotForms) {
  const v1::SweepSpec spec = Parsed(R"({
    "robots": [3, {"joints": 4}, {"links": [1.5, 1, 0.5], "masses": [1, 1, 1]},
               {"joints": 2, "links": [2, 1]}, 5.0, {"links": [1, 2]}],
    "r": 1, "rho": 0.1})");
  ExpectProtoEq(spec, TextProto(R"pb(
                  robots { joints: 3 }
                  robots { joints: 4 }
                  robots {
                    links: [ 1.5, 1, 0.5 ]
                    masses: [ 1, 1, 1 ]
                  }
                  robots {
                    joints: 2
                    links: [ 2, 1 ]
                  }
                  robots { joints: 5 }
                  robots { links: [ 1, 2 ] }
                  r { values: 1 }
                  rho { values: 0.1 }
                )pb"));
}

TEST(SweepFileTest, ResolverForms) {
  EXPECT_EQ(Parsed(WithBase(R"("resolver": "clp")")).resolvers(0).kind(), v1::RESOLVER_CLP);
  EXPECT_EQ(Parsed(WithBase(R"("resolver": "Olp")")).resolvers(0).kind(), v1::RESOLVER_OLP);
  EXPECT_EQ(Parsed(WithBase(R"("resolver": "RESOLVER_GP")")).resolvers(0).kind(), v1::RESOLVER_GP);

  v1::SweepSpec spec = Parsed(WithBase(R"("resolver": {"kind": "DLS", "dls_lambda": 0.02})"));
  ASSERT_EQ(spec.resolvers_size(), 1);
  EXPECT_EQ(spec.resolvers(0).kind(), v1::RESOLVER_DLS);
  ASSERT_TRUE(spec.resolvers(0).has_dls_lambda());
  EXPECT_EQ(spec.resolvers(0).dls_lambda(), 0.02);
  EXPECT_FALSE(spec.resolvers(0).has_gp_gain());

  spec = Parsed(
      WithBase(R"("resolvers": ["CLP", "olp", {"kind": "dls"}, {"kind": "GP", "gp_gain": 0.2}])"));
  const v1::SweepSpec expected = TextProto(R"pb(
    resolvers { kind: RESOLVER_CLP }
    resolvers { kind: RESOLVER_OLP }
    resolvers { kind: RESOLVER_DLS }
    resolvers { kind: RESOLVER_GP gp_gain: 0.2 }
  )pb");
  ASSERT_EQ(spec.resolvers_size(), 4);
  for (int i = 0; i < 4; ++i) {
    EXPECT_TRUE(MessageDifferencer::Equals(spec.resolvers(i), expected.resolvers(i))) << i;
  }
  EXPECT_FALSE(spec.resolvers(2).has_dls_lambda());  // the coordinator's default applies
}

TEST(SweepFileTest, AxisForms) {
  const v1::SweepSpec spec = Parsed(R"({
    "robots": [3],
    "r": {"start": 0.5, "stop": 2.5, "count": 5},
    "rho": [0.1, 0.2, 1],
    "w0": 3})");
  ExpectProtoEq(spec, TextProto(R"pb(
                  robots { joints: 3 }
                  r { start: 0.5 stop: 2.5 count: 5 }
                  rho { values: [ 0.1, 0.2, 1 ] }
                  w0 { values: 3 }
                )pb"));

  const v1::SweepSpec ranges = Parsed(R"({
    "robots": [3],
    "r": {"values": [1, 2]},
    "rho": {"start": 0, "stop": 1, "step": 0.25}})");
  EXPECT_EQ(Vec(ranges.r().values()), (std::vector<double>{1, 2}));
  EXPECT_FALSE(ranges.r().has_start());
  EXPECT_EQ(ranges.rho().start(), 0);
  EXPECT_EQ(ranges.rho().stop(), 1);
  EXPECT_EQ(ranges.rho().step(), 0.25);
}

TEST(SweepFileTest, AnalysesInAnyCase) {
  const v1::SweepSpec spec = Parsed(WithBase(
      R"("analyses": ["dimensions", "Spectrum", "phase_plane", "ANALYSIS_DOUBLET", "noise"])"));
  EXPECT_EQ(Vec(spec.analyses()),
            (std::vector<int>{v1::ANALYSIS_DIMENSIONS, v1::ANALYSIS_SPECTRUM,
                              v1::ANALYSIS_PHASE_PLANE, v1::ANALYSIS_DOUBLET, v1::ANALYSIS_NOISE}));
}

TEST(SweepFileTest, EveryOption) {
  const v1::SweepSpec spec = Parsed(WithBase(R"("options": {
    "j_min": 3, "j_max": 9, "f_max": 8.5, "decimation": 4, "phase_plane_points": 5000000000,
    "channel": "Y", "amplitude": 0.02, "sigma": 0.002, "seed": 18446744073709551615,
    "bands": 100, "w_max": 50})"));
  ExpectProtoEq(spec, TextProto(R"pb(
                  robots { joints: 3 }
                  r { values: 1 }
                  rho { values: 0.1 }
                  options {
                    j_min: 3
                    j_max: 9
                    f_max: 8.5
                    decimation: 4
                    phase_plane_points: 5000000000
                    channel: CHANNEL_Y
                    amplitude: 0.02
                    sigma: 0.002
                    seed: 18446744073709551615
                    bands: 100
                    w_max: 50
                  }
                )pb"));
  EXPECT_EQ(Parsed(WithBase(R"("options": {"channel": "x"})")).options().channel(), v1::CHANNEL_X);
  EXPECT_EQ(Parsed(WithBase(R"("options": {"channel": "CHANNEL_Y"})")).options().channel(),
            v1::CHANNEL_Y);
  // Unset options stay unset, so the coordinator's defaults apply.
  const v1::AnalysisOptions one = Parsed(WithBase(R"("options": {"seed": 7})")).options();
  EXPECT_TRUE(one.has_seed());
  EXPECT_FALSE(one.has_j_min());
  EXPECT_FALSE(one.has_sigma());
  EXPECT_EQ(one.channel(), v1::CHANNEL_UNSPECIFIED);
  EXPECT_FALSE(Parsed(WithBase(R"("options": {})")).has_options());
}

TEST(SweepFileTest, Q0PointsPerJobAndIntegralFloats) {
  const v1::SweepSpec spec =
      Parsed(WithBase(R"("q0": [0.1, -0.2, 0], "points_per_job": 8, "cycles": 1e3,
                 "transient_cycles": 0.0, "dt": 1)"));
  EXPECT_EQ(Vec(spec.q0()), (std::vector<double>{0.1, -0.2, 0}));
  EXPECT_EQ(spec.points_per_job(), 8);
  EXPECT_EQ(spec.cycles(), 1000);
  ASSERT_TRUE(spec.has_transient_cycles());
  EXPECT_EQ(spec.transient_cycles(), 0);
  EXPECT_EQ(spec.dt(), 1.0);
  EXPECT_EQ(Parsed(WithBase(R"("q0": [])")).q0_size(), 0);  // the arc posture
}

TEST(SweepFileTest, AcceptsCommentsAndAByteOrderMark) {
  const v1::SweepSpec spec = Parsed(
      "\xEF\xBB\xBF// Fig. 4, shortened\n"
      "{\"robots\": [3], /* the paper's 3R */ \"r\": 1, \"rho\": 0.1}\n");
  EXPECT_EQ(spec.robots(0).joints(), 3);
}

// ------------------------------------------------------------- shared cases

// tests/data/sweep_file_cases.json: the cases this reader and the Python one
// (client/python/tests/test_spec_cases.py) must both pass, word for word.
TEST(SweepFileTest, SharedCases) {
  std::ifstream in(RepoRoot() / "tests/data/sweep_file_cases.json");
  ASSERT_TRUE(in) << "tests/data/sweep_file_cases.json not found";
  const nlohmann::json cases = nlohmann::json::parse(in)["cases"];
  ASSERT_GE(cases.size(), 30u);
  for (const nlohmann::json& c : cases) {
    const std::string name = c["name"];
    const absl::StatusOr<v1::SweepSpec> got = ParseSweepJson(c["text"].get<std::string>());
    if (c.contains("message")) {
      ASSERT_TRUE(got.ok()) << name << ": " << got.status();
      EXPECT_TRUE(MessageDifferencer::Equals(*got, TextProto(c["message"])))
          << name << ": got " << got->ShortDebugString();
      if (c.contains("r_values")) {
        // The values the r axis denotes, as the coordinator expands them.
        const absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(*got);
        ASSERT_TRUE(sweep.ok()) << name << ": " << sweep.status();
        const absl::StatusOr<std::vector<double>> r = engine::ExpandAxis(sweep->r, "r", 1000);
        ASSERT_TRUE(r.ok()) << name << ": " << r.status();
        EXPECT_EQ(*r, c["r_values"].get<std::vector<double>>()) << name;
      }
      // And it writes back to a file that reads as the same message.
      const absl::StatusOr<v1::SweepSpec> again = ParseSweepJson(SweepSpecToJson(*got).dump());
      ASSERT_TRUE(again.ok()) << name << ": " << again.status();
      EXPECT_TRUE(MessageDifferencer::Equals(*again, *got)) << name;
    } else {
      ASSERT_FALSE(got.ok()) << name;
      EXPECT_EQ(got.status().code(), absl::StatusCode::kInvalidArgument) << name;
      EXPECT_TRUE(absl::StrContains(got.status().message(), c["error"].get<std::string>()))
          << name << ": " << got.status().message();
    }
  }
}

// ------------------------------------------------------------- refused

TEST(SweepFileTest, UnknownKeysAreRefusedWithTheClosestKnownOne) {
  EXPECT_HAS(ErrorOf(WithBase(R"("cylces": 20)")),
             R"(cylces: unknown key (did you mean "cycles"?))");
  EXPECT_HAS(ErrorOf(WithBase(R"("Cycles": 20)")), R"(did you mean "cycles"?)");
  EXPECT_HAS(ErrorOf(WithBase(R"("analysis": ["SPECTRUM"])")),
             R"(analysis: unknown key (did you mean "analyses"?))");
  EXPECT_HAS(ErrorOf(WithBase(R"("transient_cycle": 3)")),
             R"(transient_cycle: unknown key (did you mean "transient_cycles"?))");
  // A count where the mode goes is pointed to where counts go.
  EXPECT_HAS(ErrorOf(WithBase(R"("transient": 3)")),
             R"(transient: expected a transient mode name (settle, fixed), got number 3 (a )"
             R"(count of cycles goes in "transient_cycles"))");
  EXPECT_HAS(ErrorOf(WithBase(R"("transient": "setle")")),
             R"(transient: unknown transient mode "setle" (did you mean "settle"?)");
  EXPECT_HAS(ErrorOf(WithBase(R"("Nc": 3)")), R"(Nc: unknown key (did you mean "cycles"?))");
  // Nothing near: the known keys are listed.
  const std::string far = ErrorOf(WithBase(R"("colour": "red")"));
  EXPECT_HAS(far, "colour: unknown key (known keys: \"name\", \"robots\"");
  EXPECT_LACKS(far, "did you mean");
  // A key that does not look like an identifier is quoted in the path.
  EXPECT_HAS(ErrorOf(WithBase(R"("my key": 1)")), R"("my key": unknown key)");
}

TEST(SweepFileTest, KeysOnTheWrongLevelSayWhereTheyBelong) {
  EXPECT_HAS(ErrorOf(WithBase(R"("seed": 3)")), R"(seed: unknown key (it belongs in "options"))");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"cycles": 3})")),
             "options.cycles: unknown key (it belongs at the top level");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"sigmaa": 3})")),
             R"(options.sigmaa: unknown key (did you mean "sigma"?))");
}

TEST(SweepFileTest, WrongTypesNameThePath) {
  EXPECT_HAS(ErrorOf(R"({"robots": [3], "rho": 0.1,
                          "r": {"start": 0.5, "stop": 2.5, "step": "0.5"}})"),
             R"(r.step: expected a number, got string "0.5")");
  EXPECT_HAS(ErrorOf(WithBase(R"("name": 7)")), "name: expected a string, got number 7");
  EXPECT_HAS(ErrorOf(WithBase(R"("dt": true)")), "dt: expected a number, got boolean true");
  EXPECT_HAS(ErrorOf(WithBase(R"("dt": null)")), "dt: expected a number, got null");
  EXPECT_HAS(ErrorOf(WithBase(R"("dt": [0.001])")), "dt: expected a number, got array");
  EXPECT_HAS(ErrorOf(WithBase(R"("q0": [0.1, "x"])")),
             R"(q0[1]: expected a number, got string "x")");
  EXPECT_HAS(ErrorOf(WithBase(R"("q0": 0.1)")), "q0: expected an array of numbers, got number 0.1");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": [1])")),
             "options: expected an object of analysis options, got array");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"w_max": "100"})")),
             R"(options.w_max: expected a number, got string "100")");
  // A long string is cut in the message.
  EXPECT_HAS(ErrorOf(WithBase(R"("dt": "a very long string that goes on and on")")),
             R"(got string "a very long string that ...")");
}

TEST(SweepFileTest, IntegersMustBeIntegersInRange) {
  EXPECT_HAS(ErrorOf(WithBase(R"("cycles": 2.5)")), "cycles: expected an integer, got number 2.5");
  EXPECT_HAS(ErrorOf(WithBase(R"("cycles": "20")")),
             R"(cycles: expected an integer, got string "20")");
  EXPECT_HAS(ErrorOf(WithBase(R"("transient_cycles": 2147483648)")),
             "transient_cycles: number 2147483648 is out of range (-2147483648 to "
             "2147483647)");
  EXPECT_HAS(ErrorOf(WithBase(R"("points_per_job": -2147483649)")),
             "points_per_job: number -2147483649 is out of range");
  EXPECT_HAS(ErrorOf(WithBase(R"("cycles": 1e10)")),
             "cycles: number 10000000000.0 is out of range");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"bands": 2.5e9})")),
             "options.bands: number 2500000000.0 is out of range");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"j_min": 2.5})")),
             "options.j_min: expected an integer, got number 2.5");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"phase_plane_points": 9223372036854775808})")),
             "options.phase_plane_points: number 9223372036854775808 is out of range");
  EXPECT_HAS(ErrorOf(R"({"robots": [3], "rho": 0.1,
                          "r": {"start": 0, "stop": 1, "count": 1e17}})"),
             "r.count: number 1e+17 is too large to be exact as a float");
  EXPECT_HAS(ErrorOf(R"({"robots": [3.5], "r": 1, "rho": 0.1})"),
             "robots[0]: expected an integer, got number 3.5");
  EXPECT_HAS(ErrorOf(R"({"robots": [{"joints": 4000000000}], "r": 1, "rho": 0.1})"),
             "robots[0].joints: number 4000000000 is out of range");
}

TEST(SweepFileTest, SeedsAreNonNegative) {
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"seed": -1})")),
             "options.seed: expected a non-negative integer, got number -1");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"seed": -1.0})")),
             "options.seed: expected a non-negative integer");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"seed": 1.5})")),
             "options.seed: expected a non-negative integer, got number 1.5");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"seed": 18446744073709551616})")),
             "options.seed: number 1.8446744073709552e+19 is out of range");
  EXPECT_EQ(Parsed(WithBase(R"("options": {"seed": 12.0})")).options().seed(), 12u);
  EXPECT_EQ(Parsed(WithBase(R"("options": {"seed": 0})")).options().seed(), 0u);
}

TEST(SweepFileTest, EmptyInputAndANonObjectTopLevel) {
  EXPECT_HAS(ErrorOf(""), "the sweep is empty");
  EXPECT_HAS(ErrorOf(" \n\t\n"), "the sweep is empty");
  EXPECT_HAS(ErrorOf("[1, 2]"), "top level: expected an object of sweep keys, got array");
  EXPECT_HAS(ErrorOf("3"), "top level: expected an object of sweep keys, got number 3");
  EXPECT_HAS(ErrorOf(R"("small")"), "got string \"small\"");
  EXPECT_HAS(ErrorOf("null"), "got null");
  EXPECT_HAS(ErrorOf("{}"), "robots: missing");
}

TEST(SweepFileTest, InvalidJsonGivesLineAndColumn) {
  const std::string missing_colon = ErrorOf("{\n  \"robots\": [3],\n  \"rho\" 0.1\n}");
  EXPECT_HAS(missing_colon, "invalid JSON at line 3, column 11");
  EXPECT_HAS(missing_colon, "expected ':'");
  EXPECT_HAS(ErrorOf("{\"robots\": [3]"), "invalid JSON at line 1, column 15");
  EXPECT_HAS(ErrorOf("{\"robots\": [3]} {}"), "expected end of input");
  EXPECT_HAS(ErrorOf("{'robots': [3]}"), "invalid JSON at line 1, column 2");
  EXPECT_HAS(ErrorOf("{\n\"robots\": [3,\n]}"), "JSON allows no comma before a closing '}' or ']'");
  EXPECT_HAS(ErrorOf("{\"r\": 1,\n}"), "JSON allows no comma before a closing");
  // The path nearest to the error is named.
  EXPECT_HAS(ErrorOf("{\"robots\": [3], \"r\": {\"values\": [1, 2 3]}}"), "(near r.values[1])");
  // Only one report: nothing after a syntax error is trustworthy.
  EXPECT_LACKS(ErrorOf("{\"cylces\": 1, \"r\": }"), "cylces");
}

TEST(SweepFileTest, NanAndInfinityAreRefusedClearly) {
  for (const char* bad : {"NaN", "nan", "Infinity", "-Infinity", "inf", "-inf"}) {
    const std::string error = ErrorOf(WithBase(absl::StrCat("\"dt\": ", bad)));
    EXPECT_HAS(error, "NaN and Infinity are not numbers in JSON") << bad;
    EXPECT_HAS(error, "invalid JSON at line 1") << bad;
    EXPECT_HAS(error, "(near dt)") << bad;
  }
  EXPECT_HAS(ErrorOf(WithBase(R"("w0": [3, NaN])")), "(near w0[1])");
  EXPECT_HAS(ErrorOf(WithBase(R"("dt": 1e400)")), "too large for a double");
  EXPECT_LACKS(ErrorOf(WithBase(R"("dt": nul)")), "NaN");
  EXPECT_HAS(ErrorOf(WithBase(R"("dt": +1)")), "invalid JSON at line 1");
}

TEST(SweepFileTest, ResolverAndResolversAreExclusive) {
  EXPECT_HAS(ErrorOf(WithBase(R"("resolver": "CLP", "resolvers": ["OLP"])")),
             R"(resolver: give either "resolver" or "resolvers", not both)");
  EXPECT_HAS(
      ErrorOf(WithBase(R"("resolver": ["CLP", "OLP"])")),
      R"(resolver: expected one resolver (a name or an object), got array (use "resolvers" for a list))");
  EXPECT_HAS(
      ErrorOf(WithBase(R"("resolvers": "CLP")")),
      R"(resolvers: expected an array of resolvers, got string "CLP" (use "resolver" for one))");
  EXPECT_HAS(ErrorOf(WithBase(R"("resolvers": [])")), "resolvers: expected at least one resolver");
}

TEST(SweepFileTest, MalformedResolvers) {
  EXPECT_HAS(ErrorOf(WithBase(R"("resolver": "CPL")")),
             R"(resolver: unknown resolver "CPL" (did you mean "CLP"? one of CLP, OLP, DLS, GP))");
  EXPECT_HAS(ErrorOf(WithBase(R"("resolvers": ["CLP", 3])")),
             "resolvers[1]: expected a resolver: a name (CLP, OLP, DLS, GP) or "
             "{\"kind\": ...}, got number 3");
  EXPECT_HAS(ErrorOf(WithBase(R"("resolver": {"dls_lambda": 0.02})")),
             R"(resolver: a resolver object needs "kind")");
  EXPECT_LACKS(ErrorOf(WithBase(R"("resolver": {"knd": "DLS"})")), "needs");
  EXPECT_HAS(ErrorOf(WithBase(R"("resolver": {"kind": 3})")),
             "resolver.kind: expected a resolver name (CLP, OLP, DLS, GP), got number 3");
  EXPECT_HAS(ErrorOf(WithBase(R"("resolvers": [{"kind": "DLS", "lambda": 0.02}])")),
             R"(resolvers[0].lambda: unknown key (did you mean "dls_lambda"?))");
  EXPECT_HAS(ErrorOf(WithBase(R"("resolvers": [{"kind": "CLP", "dls_lambda": 0.02}])")),
             "resolvers[0].dls_lambda: only a DLS resolver takes dls_lambda");
  EXPECT_HAS(ErrorOf(WithBase(R"("resolver": {"kind": "DLS", "gp_gain": 0.1})")),
             "resolver.gp_gain: only a GP resolver takes gp_gain");
  EXPECT_HAS(ErrorOf(WithBase(R"("resolver": {"kind": "DLS", "dls_lambda": "0.01"})")),
             R"(resolver.dls_lambda: expected a number, got string "0.01")");
}

TEST(SweepFileTest, MalformedAxes) {
  const auto axis_error = [](const std::string& r) {
    return ErrorOf(absl::StrCat(R"({"robots": [3], "rho": 0.1, "r": )", r, "}"));
  };
  EXPECT_HAS(axis_error(R"({"values": [1], "stpe": 1})"),
             R"(r.stpe: unknown key (did you mean "step"?))");
  EXPECT_HAS(axis_error(R"({"value": [1]})"), R"(r.value: unknown key (did you mean "values"?))");
  EXPECT_LACKS(axis_error(R"({"value": [1]})"), "r: expected");
  EXPECT_LACKS(axis_error(R"({"start": 0, "stop": 1, "stpe": 0.1})"), "needs");
  EXPECT_HAS(axis_error(R"({"values": [1], "start": 0})"),
             R"(r: give either "values" or "start"/"stop" with "step" or "count", not both)");
  EXPECT_HAS(axis_error(R"({"start": 0, "step": 1})"),
             R"(r: a range needs both "start" and "stop")");
  EXPECT_HAS(axis_error(R"({"start": 0, "stop": 1, "step": 0.5, "count": 3})"),
             R"(r: give either "step" or "count", not both)");
  EXPECT_HAS(axis_error(R"({"start": 0, "stop": 1})"), R"(r: a range needs "step" or "count")");
  EXPECT_HAS(axis_error("{}"),
             R"(r: expected "values", or "start" and "stop" with "step" or "count")");
  EXPECT_HAS(axis_error("[]"), "r: expected at least one value");
  EXPECT_HAS(axis_error(R"({"values": []})"), "r.values: expected at least one number");
  EXPECT_HAS(axis_error(R"({"values": 1})"),
             "r.values: expected an array of numbers, got number 1");
  EXPECT_HAS(axis_error(R"("0.5")"), R"(r: expected an axis: a number, an array of numbers)");
  EXPECT_HAS(axis_error(R"([1, "2"])"), R"(r[1]: expected a number, got string "2")");
  EXPECT_HAS(axis_error(R"({"start": 0, "stop": 1, "count": 2.5})"),
             "r.count: expected an integer, got number 2.5");
  // A bad value is reported once, not again as a missing key.
  const std::string once = axis_error(R"({"start": "0", "stop": 1, "step": 0.5})");
  EXPECT_HAS(once, "r.start: expected a number");
  EXPECT_LACKS(once, "needs");
}

TEST(SweepFileTest, MalformedRobots) {
  const auto robot_error = [](const std::string& robots) {
    return ErrorOf(absl::StrCat(R"({"r": 1, "rho": 0.1, "robots": )", robots, "}"));
  };
  EXPECT_HAS(
      robot_error(R"(["3R"])"),
      R"(robots[0]: expected a robot: a number of joints, {"joints": k} or {"links": [...]}, got string "3R")");
  EXPECT_HAS(robot_error("[3, {}]"), R"(robots[1]: a robot needs "joints" or "links")");
  const std::string misspelt = robot_error(R"([{"joint": 3}])");
  EXPECT_HAS(misspelt, R"(robots[0].joint: unknown key (did you mean "joints"?))");
  EXPECT_LACKS(misspelt, "needs");  // reported once, as the unknown key
  EXPECT_HAS(robot_error(R"([{"links": []}])"), "robots[0].links: expected at least one number");
  EXPECT_HAS(robot_error(R"([{"links": [1, "1"]}])"),
             R"(robots[0].links[1]: expected a number, got string "1")");
  EXPECT_HAS(robot_error(R"([{"joints": 3, "masses": {"m": 1}}])"),
             "robots[0].masses: expected an array of numbers, got object");
  EXPECT_HAS(robot_error("[]"), "robots: expected at least one robot");
  EXPECT_HAS(robot_error("3"), "robots: expected an array of robots (e.g. [3, 4]), got number 3");
}

TEST(SweepFileTest, MalformedAnalysesAndChannel) {
  EXPECT_HAS(ErrorOf(WithBase(R"("analyses": ["DIMENSION"])")),
             R"(analyses[0]: unknown analysis "DIMENSION" (did you mean "DIMENSIONS"?)");
  EXPECT_HAS(ErrorOf(WithBase(R"("analyses": ["SPECTRUM", "spectrum"])")),
             "analyses[1]: SPECTRUM is listed twice");
  EXPECT_HAS(ErrorOf(WithBase(R"("analyses": [])")), "analyses: expected at least one analysis");
  EXPECT_HAS(
      ErrorOf(WithBase(R"("analyses": "SPECTRUM")")),
      R"(analyses: expected an array of analyses (e.g. ["DIMENSIONS"]), got string "SPECTRUM")");
  EXPECT_HAS(ErrorOf(WithBase(R"("analyses": ["FOURIER"])")),
             "one of DIMENSIONS, SPECTRUM, PHASE_PLANE, DOUBLET, NOISE, LYAPUNOV)");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"channel": "z"})")),
             R"(options.channel: unknown channel "z" (did you mean "x"? one of x, y))");
}

TEST(SweepFileTest, DuplicateKeysAreRefused) {
  EXPECT_HAS(ErrorOf(WithBase(R"("cycles": 20, "cycles": 30)")),
             "cycles: duplicate key: each key may be given once");
  EXPECT_HAS(ErrorOf(WithBase(R"("options": {"seed": 1, "seed": 2})")),
             "options.seed: duplicate key");
  EXPECT_HAS(ErrorOf(R"({"robots": [3, {"joints": 3, "joints": 4}], "r": 1, "rho": 0.1})"),
             "robots[1].joints: duplicate key");
}

TEST(SweepFileTest, RequiredKeys) {
  const std::string error = ErrorOf(R"({"name": "nothing"})");
  EXPECT_HAS(error, "robots: missing");
  EXPECT_HAS(error, "r: missing");
  EXPECT_HAS(error, "rho: missing");
}

TEST(SweepFileTest, EveryProblemIsReportedTogetherInFileOrder) {
  const std::string error = ErrorOf(R"({
    "name": "many problems",
    "robots": [3, "4"],
    "resolver": "CPL",
    "r": {"start": 0.5, "stop": 2.5, "step": "0.5"},
    "cylces": 20,
    "cycles": 2.5,
    "options": {"seed": -1}
  })");
  // "; " separates problems and appears in none of them.
  const std::vector<std::string> parts = absl::StrSplit(error, "; ");
  ASSERT_EQ(parts.size(), 7u) << error;
  EXPECT_HAS(parts[0], "robots[1]: expected a robot");
  EXPECT_HAS(parts[1], "resolver: unknown resolver \"CPL\" (did you mean \"CLP\"?");
  EXPECT_HAS(parts[2], "r.step: expected a number, got string");
  EXPECT_HAS(parts[3], "cylces: unknown key");
  EXPECT_HAS(parts[4], "cycles: expected an integer, got number 2.5");
  EXPECT_HAS(parts[5], "options.seed: expected a non-negative integer");
  EXPECT_HAS(parts[6], "rho: missing");
}

TEST(SweepFileTest, ALongListOfProblemsIsCut) {
  std::string values;
  for (int i = 0; i < 30; ++i) absl::StrAppend(&values, i ? ", " : "", "\"", i, "\"");
  const std::string error =
      ErrorOf(absl::StrCat(R"({"robots": [3], "rho": 0.1, "r": [)", values, "]}"));
  EXPECT_HAS(error, "r[19]: expected a number");
  EXPECT_LACKS(error, "r[20]");
  EXPECT_HAS(error, "; and 10 more problems");
}

// ------------------------------------------------------------- round trip

constexpr char kRichSpec[] = R"pb(
  name: "rich \"sweep\" \xc3\xa9"
  robots { joints: 3 }
  robots {
    links: [ 1.25, 1, 0.75 ]
    masses: [ 2, 0.5, 0.5 ]
  }
  robots {
    joints: 2
    links: [ 2, 0.9999999999999999 ]
  }
  resolvers { kind: RESOLVER_CLP }
  resolvers { kind: RESOLVER_OLP }
  resolvers { kind: RESOLVER_DLS dls_lambda: 0.015 }
  resolvers { kind: RESOLVER_GP gp_gain: 0.3 }
  r { start: 0.1 stop: 2.8 step: 0.1 }
  rho { values: [ 0.1, 0.30000000000000004, 1e-300 ] }
  w0 { start: 1 stop: 5 count: 9 }
  dt: 0.0005
  cycles: 300
  transient_cycles: 0
  analyses: [ ANALYSIS_NOISE, ANALYSIS_DIMENSIONS, ANALYSIS_PHASE_PLANE ]
  options {
    j_min: 2
    j_max: 12
    f_max: 12.5
    decimation: 3
    phase_plane_points: 123456789012
    channel: CHANNEL_Y
    amplitude: 0.01
    sigma: 0.001
    seed: 18446744073709551615
    bands: 150
    w_max: 80
  }
  q0: [ -0.5, 0, 3.141592653589793 ]
  points_per_job: 4
)pb";

TEST(SweepFileTest, RichSpecRoundTrips) {
  const v1::SweepSpec rich = TextProto(kRichSpec);
  const std::string text = SweepSpecToJson(rich).dump(2);
  ExpectProtoEq(Parsed(text), rich);
  // The canonical form is a fixed point.
  EXPECT_EQ(SweepSpecToJson(Parsed(text)).dump(2), text);
}

TEST(SweepFileTest, CanonicalFormOfTheSmallSweep) {
  const v1::SweepSpec small = Parsed(kSmallSweep);
  EXPECT_EQ(SweepSpecToJson(small).dump(),
            R"({"name":"small","robots":[{"joints":3},{"joints":4}],"resolvers":["CLP"],)"
            R"("r":{"start":0.5,"stop":2.5,"step":0.5},"rho":{"values":[0.1]},)"
            R"("w0":{"values":[3.0]},"dt":0.001,"cycles":20,"transient_cycles":2,)"
            R"("analyses":["DIMENSIONS","SPECTRUM"]})");
  ExpectProtoEq(Parsed(SweepSpecToJson(small).dump()), small);
}

// ------------------------------------------------------------- files

TEST(SweepFileTest, ExamplesParse) {
  const std::filesystem::path examples = RepoRoot() / "examples";
  absl::StatusOr<v1::SweepSpec> small = ReadSweepFile(examples / "small-sweep.json");
  ASSERT_TRUE(small.ok()) << small.status();
  ExpectProtoEq(*small, Parsed(kSmallSweep));

  absl::StatusOr<v1::SweepSpec> fig4 = ReadSweepFile(examples / "fig4-like.json");
  ASSERT_TRUE(fig4.ok()) << fig4.status();
  ASSERT_EQ(fig4->robots_size(), 2);
  EXPECT_EQ(fig4->robots(0).joints(), 3);
  EXPECT_EQ(fig4->robots(1).joints(), 4);
  EXPECT_EQ(fig4->r().start(), 0.1);
  EXPECT_EQ(fig4->r().stop(), 2.8);
  EXPECT_EQ(fig4->r().step(), 0.1);
  EXPECT_EQ(Vec(fig4->rho().values()), (std::vector<double>{0.1}));
  EXPECT_EQ(Vec(fig4->w0().values()), (std::vector<double>{3.0}));
  EXPECT_EQ(Vec(fig4->analyses()), (std::vector<int>{v1::ANALYSIS_DIMENSIONS}));

  absl::StatusOr<v1::SweepSpec> resolvers = ReadSweepFile(examples / "resolvers.json");
  ASSERT_TRUE(resolvers.ok()) << resolvers.status();
  EXPECT_EQ(resolvers->robots_size(), 1);
  ASSERT_EQ(resolvers->resolvers_size(), 4);
  EXPECT_EQ(resolvers->resolvers(0).kind(), v1::RESOLVER_CLP);
  EXPECT_EQ(resolvers->resolvers(1).kind(), v1::RESOLVER_OLP);
  EXPECT_EQ(resolvers->resolvers(2).kind(), v1::RESOLVER_DLS);
  EXPECT_EQ(resolvers->resolvers(2).dls_lambda(), 0.02);
  EXPECT_EQ(resolvers->resolvers(3).kind(), v1::RESOLVER_GP);
  EXPECT_GE(resolvers->r().values_size(), 2);
}

// Every whole sweep shown in docs/SWEEP-FORMAT.md (a ```json block that is
// an object) is accepted, so the document cannot drift from the parser.
TEST(SweepFileTest, DocumentedExamplesParse) {
  std::ifstream in(RepoRoot() / "docs" / "SWEEP-FORMAT.md");
  ASSERT_TRUE(in) << "docs/SWEEP-FORMAT.md not found";
  const std::string doc((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  int sweeps = 0;
  for (size_t at = doc.find("```json\n"); at != std::string::npos; at = doc.find("```json\n", at)) {
    at += 8;
    const size_t end = doc.find("```", at);
    ASSERT_NE(end, std::string::npos);
    const std::string block = doc.substr(at, end - at);
    if (block.rfind("{", 0) != 0) continue;  // a fragment such as "resolver": "CLP"
    EXPECT_TRUE(ParseSweepJson(block).ok()) << ParseSweepJson(block).status() << "\n" << block;
    ++sweeps;
  }
  EXPECT_GE(sweeps, 5);
}

class SweepFileOnDiskTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           absl::StrCat("clpsweep_sweep_file_test_", ::getpid());
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ignored;
    std::filesystem::permissions(dir_ / "locked.json", std::filesystem::perms::owner_all, ignored);
    std::filesystem::remove_all(dir_, ignored);
  }
  std::string Write(const std::string& name, const std::string& text) {
    const std::filesystem::path path = dir_ / name;
    std::ofstream(path) << text;
    return path.string();
  }
  std::filesystem::path dir_;
};

TEST_F(SweepFileOnDiskTest, MissingFileIsNotFoundNamingThePath) {
  const std::string path = (dir_ / "absent.json").string();
  absl::StatusOr<v1::SweepSpec> spec = ReadSweepFile(path);
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kNotFound);
  EXPECT_HAS(spec.status().message(), path);
}

TEST_F(SweepFileOnDiskTest, UnreadableFileIsPermissionDenied) {
  const std::string path = Write("locked.json", kSmallSweep);
  std::filesystem::permissions(path, std::filesystem::perms::none);
  if (std::FILE* f = std::fopen(path.c_str(), "rb")) {  // root reads anything
    std::fclose(f);
    GTEST_SKIP() << "running with the privilege to read a mode-000 file";
  }
  absl::StatusOr<v1::SweepSpec> spec = ReadSweepFile(path);
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_HAS(spec.status().message(), path);
}

TEST_F(SweepFileOnDiskTest, ADirectoryIsRefusedNamingThePath) {
  absl::StatusOr<v1::SweepSpec> spec = ReadSweepFile(dir_.string());
  EXPECT_FALSE(spec.ok());
  EXPECT_HAS(spec.status().message(), dir_.string());
}

TEST_F(SweepFileOnDiskTest, ParseErrorsArePrefixedWithThePath) {
  const std::string path = Write("bad.json", WithBase(R"("cylces": 20)"));
  absl::StatusOr<v1::SweepSpec> spec = ReadSweepFile(path);
  EXPECT_EQ(spec.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_HAS(spec.status().message(),
             absl::StrCat(path, ": cylces: unknown key (did you mean \"cycles\"?)"));
  EXPECT_TRUE(ReadSweepFile(Write("good.json", kSmallSweep)).ok());
}

}  // namespace
}  // namespace clpsweep::client
