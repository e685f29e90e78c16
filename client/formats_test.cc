// The client's pure formatters: what `table`, `surface` and `export` print.
#include "client/formats.h"

#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_split.h"
#include "gtest/gtest.h"

namespace clpsweep::client {
namespace {

// The fields of one CSV line as RFC 4180 reads them (quoted fields may hold
// commas; "" inside quotes is one quote). No line breaks inside fields here.
std::vector<std::string> ReadCsvLine(const std::string& line) {
  std::vector<std::string> fields(1);
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        fields.back() += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        fields.back() += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      fields.emplace_back();
    } else {
      fields.back() += c;
    }
  }
  return fields;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines = absl::StrSplit(text, '\n');
  EXPECT_EQ(lines.back(), "");  // every line ends in LF
  lines.pop_back();
  return lines;
}

// `table --format csv`: a fit's error holding a comma and a quote stays one
// field, and reads back as it was.
TEST(FormatsTest, FitTableCsvQuotesAnErrorWithACommaAndAQuote) {
  v1::FitRow ok;
  ok.set_kind("fractional");
  ok.set_robot(3);
  ok.set_joint(1);
  ok.set_r(0.5);
  ok.set_rho(0.1);
  (*ok.mutable_params())["a"] = 2.5;
  v1::FitRow failed = ok;
  failed.mutable_params()->clear();
  failed.set_error("too few bands, 2 of 3 (\"doublet\")");
  const std::vector<std::string> lines = Lines(FormatFitTable({ok, failed}, "csv"));
  ASSERT_EQ(lines.size(), 3u);
  const std::vector<std::string> header = ReadCsvLine(lines[0]);
  EXPECT_EQ(header, std::vector<std::string>({"kind", "robot", "joint", "r", "rho", "a", "error"}));
  EXPECT_EQ(ReadCsvLine(lines[1]),
            std::vector<std::string>({"fractional", "3", "1", "0.5", "0.1", "2.5", ""}));
  EXPECT_EQ(lines[2], "fractional,3,1,0.5,0.1,,\"too few bands, 2 of 3 (\"\"doublet\"\")\"");
  const std::vector<std::string> row = ReadCsvLine(lines[2]);
  ASSERT_EQ(row.size(), header.size());
  EXPECT_EQ(row.back(), failed.error());
}

// `export --format csv`: a point's error is kept whole, quoted, not blanked.
TEST(FormatsTest, ExportCsvKeepsAnErrorWholeInOneField) {
  v1::PointCoordinates at;
  at.set_index(7);
  at.set_robot(3);
  at.set_resolver(v1::RESOLVER_CLP);
  at.set_r(1.25);
  at.set_rho(0.1);
  at.set_w0(3);
  v1::PointResult result;
  result.set_status(v1::POINT_STATUS_FAILED);
  result.set_error("singular, at step 12\nand after");
  const std::vector<std::string> lines = Lines(ExportCsv({{at, result}}));
  // The error's LF is inside quotes: the row spans two lines of text.
  ASSERT_EQ(lines.size(), 3u);
  const std::vector<std::string> header = ReadCsvLine(lines[0]);
  EXPECT_EQ(header.back(), "error");
  const std::vector<std::string> row = ReadCsvLine(lines[1] + "\n" + lines[2]);
  ASSERT_EQ(row.size(), header.size());
  EXPECT_EQ(row[0], "7");
  EXPECT_EQ(row[2], "clp");
  EXPECT_EQ(row[3], "1.25");
  EXPECT_EQ(row[6], "FAILED");
  EXPECT_EQ(row.back(), result.error());
}

// The resolver column is the engine's name of the kind; a value this build
// does not know leaves the field empty.
TEST(FormatsTest, ExportCsvNamesTheResolverAsTheEngineDoes) {
  v1::PointCoordinates at;
  at.set_robot(3);
  v1::PointResult pending;
  pending.set_status(v1::POINT_STATUS_PENDING);
  for (const auto& [wire, name] :
       std::vector<std::pair<v1::Resolver, std::string>>{{v1::RESOLVER_CLP, "clp"},
                                                         {v1::RESOLVER_OLP, "olp"},
                                                         {v1::RESOLVER_DLS, "dls"},
                                                         {v1::RESOLVER_GP, "gp"},
                                                         {v1::RESOLVER_UNSPECIFIED, ""},
                                                         {static_cast<v1::Resolver>(99), ""}}) {
    at.set_resolver(wire);
    const std::vector<std::string> lines = Lines(ExportCsv({{at, pending}}));
    ASSERT_EQ(lines.size(), 2u);
    EXPECT_EQ(ReadCsvLine(lines[1])[2], name) << static_cast<int>(wire);
  }
}

// `export --format csv` and `--format json` of a sweep with the optional
// axes: link_scale, dls_lambda and gp_gain columns, last and only where a
// point has the value; a point of another resolver has an empty cell.
TEST(FormatsTest, ExportHasTheOptionalAxes) {
  v1::SweepSpec spec;
  spec.add_robots()->set_joints(3);
  spec.add_resolvers()->set_kind(v1::RESOLVER_CLP);
  spec.add_resolvers()->set_kind(v1::RESOLVER_DLS);
  spec.mutable_r()->add_values(1.25);
  spec.mutable_rho()->add_values(0.1);
  spec.mutable_dls_lambda()->add_values(0.05);
  spec.mutable_link_scale()->add_values(0.8);
  v1::PointCoordinates clp;
  clp.set_index(0);
  clp.set_robot(3);
  clp.set_resolver(v1::RESOLVER_CLP);
  clp.set_r(1.25);
  clp.set_rho(0.1);
  clp.set_w0(3);
  clp.set_link_scale(0.8);
  v1::PointCoordinates dls = clp;
  dls.set_index(1);
  dls.set_resolver(v1::RESOLVER_DLS);
  dls.set_resolver_index(1);
  dls.set_dls_lambda(0.05);
  v1::PointResult pending;
  pending.set_status(v1::POINT_STATUS_PENDING);
  const std::vector<std::string> lines = Lines(ExportCsv({{clp, pending}, {dls, pending}}));
  ASSERT_EQ(lines.size(), 3u);
  const std::vector<std::string> header = ReadCsvLine(lines[0]);
  ASSERT_GE(header.size(), 2u);
  EXPECT_EQ(header[header.size() - 2], "link_scale");
  EXPECT_EQ(header.back(), "dls_lambda");  // no point has a gain: no gp_gain column
  const std::vector<std::string> first = ReadCsvLine(lines[1]);
  const std::vector<std::string> second = ReadCsvLine(lines[2]);
  ASSERT_EQ(first.size(), header.size());
  EXPECT_EQ(first[header.size() - 2], "0.8");
  EXPECT_EQ(first.back(), "");
  EXPECT_EQ(second.back(), "0.05");

  // A sweep without them has the columns it had.
  v1::PointCoordinates plain = clp;
  plain.clear_link_scale();
  EXPECT_EQ(ReadCsvLine(Lines(ExportCsv({{plain, pending}}))[0]).back(), "error");

  absl::StatusOr<std::string> json = ExportJson(spec, {{clp, pending}, {dls, pending}});
  ASSERT_TRUE(json.ok()) << json.status();
  const nlohmann::json all = nlohmann::json::parse(*json);
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0]["link_scale"], 0.8);
  EXPECT_FALSE(all[0].contains("dls_lambda"));
  EXPECT_EQ(all[1]["dls_lambda"], 0.05);
}

// `surface --format csv`: a label holding a comma is one field.
TEST(FormatsTest, SurfaceCsvQuotesALabel) {
  v1::Surface surface;
  surface.set_metric("dim_c");
  surface.set_x_axis("r");
  v1::Series* s = surface.add_series();
  (*s->mutable_labels())["robot"] = "3R, equal";
  s->add_x(0.5);
  s->add_values(1.5);
  s->add_done(true);
  s->add_x(1.0);
  s->add_values(0);
  s->add_done(false);
  EXPECT_EQ(FormatSurface(surface, "csv"),
            "robot,r,dim_c\n\"3R, equal\",0.5,1.5\n\"3R, equal\",1,\n");
}

TEST(FormatsTest, StateNamesAndTheEnd) {
  EXPECT_EQ(StateName(v1::SWEEP_STATE_DONE), "DONE");
  EXPECT_TRUE(Final(v1::SWEEP_STATE_CANCELLED));
  EXPECT_TRUE(Final(v1::SWEEP_STATE_FAILED));
  EXPECT_FALSE(Final(v1::SWEEP_STATE_RUNNING));
}

}  // namespace
}  // namespace clpsweep::client
