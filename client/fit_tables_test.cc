#include "client/fit_tables.h"

#include <string>
#include <vector>

#include "absl/strings/str_split.h"
#include "gtest/gtest.h"

namespace clpsweep::client {
namespace {

v1::FitRow FractionalRow(int robot, int joint, double rho, double k, double a, double b,
                         double alpha) {
  v1::FitRow row;
  row.set_robot(robot);
  row.set_joint(joint);
  row.set_rho(rho);
  row.set_r(2);
  row.set_kind("fractional");
  auto& params = *row.mutable_params();
  params["k"] = k;
  params["a"] = a;
  params["b"] = b;
  params["alpha"] = alpha;
  params["rms_db"] = 0.25;
  params["robot_index"] = 0;
  params["resolver_index"] = 0;
  params["w0"] = 3;
  params["index"] = 11;
  return row;
}

v1::FitRow DcRow(int joint, double rho, double a, double b, double c, double d, int points) {
  v1::FitRow row;
  row.set_robot(3);
  row.set_joint(joint);
  row.set_rho(rho);
  row.set_kind("dc_law");
  auto& params = *row.mutable_params();
  params["a"] = a;
  params["b"] = b;
  params["c"] = c;
  params["d"] = d;
  params["rms_ln"] = 0.1;
  params["points"] = points;
  params["robot_index"] = 0;
  params["resolver_index"] = 0;
  params["w0"] = 3;
  return row;
}

std::vector<std::string> Lines(const std::string& text) {
  return absl::StrSplit(text, '\n', absl::SkipEmpty());
}

std::vector<v1::FitRow> TableRows() {
  std::vector<v1::FitRow> rows;
  // Out of order on purpose: the table sorts by joint, then rho.
  rows.push_back(FractionalRow(3, 2, 0.1, 0.50, 0.07, 0.007, 1.03));
  rows.push_back(FractionalRow(3, 1, 0.3, 0.96, 0.03, 0.007, 1.07));
  rows.push_back(FractionalRow(3, 1, 0.1, 0.96, 0.01, 0.004, 1.0912345678901234));
  v1::FitRow failed = FractionalRow(3, 2, 0.3, 0, 0, 0, 0);
  for (const char* name : {"k", "a", "b", "alpha", "rms_db"}) failed.mutable_params()->erase(name);
  (*failed.mutable_params())["index"] = 12;
  failed.set_error("the fit did not converge, | at all");
  rows.push_back(failed);
  rows.push_back(DcRow(1, 0.1, 465, 0.14, 4.2, 2.2, 10));
  rows.push_back(DcRow(1, 0, 480, 0.16, 3.4, 2.1, 40));
  rows.push_back(DcRow(2, 0, 315, 0.96, 3.2, 1.9, 40));
  return rows;
}

TEST(FitTableTest, FractionalMarkdown) {
  const std::vector<std::string> lines = Lines(FitTableMarkdown(TableRows(), "fractional"));
  ASSERT_EQ(lines.size(), 2u + 4u);
  EXPECT_EQ(lines[0], "| robot | joint | rho (m) | a | b | k | alpha | rms (dB) | error |");
  EXPECT_EQ(lines[1], "|---|---|---|---|---|---|---|---|---|");
  EXPECT_EQ(lines[2], "| 3R | 1 | 0.1 | 0.01 | 0.004 | 0.96 | 1.091 | 0.25 |  |");
  EXPECT_EQ(lines[3], "| 3R | 1 | 0.3 | 0.03 | 0.007 | 0.96 | 1.07 | 0.25 |  |");
  EXPECT_EQ(lines[4], "| 3R | 2 | 0.1 | 0.07 | 0.007 | 0.5 | 1.03 | 0.25 |  |");
  EXPECT_EQ(
      lines[5],
      "| 3R | 2 | 0.3 | n/a | n/a | n/a | n/a | n/a | the fit did not converge, \\| at all |");
}

TEST(FitTableTest, MarkdownAddsColumnsThatVary) {
  std::vector<v1::FitRow> rows = TableRows();
  rows[0].set_r(1.5);
  (*rows[1].mutable_params())["w0"] = 6;
  const std::vector<std::string> lines = Lines(FitTableMarkdown(rows, "fractional"));
  ASSERT_GE(lines.size(), 1u);
  EXPECT_EQ(lines[0],
            "| robot | joint | r (m) | w0 (rad/s) | rho (m) | a | b | k | alpha | rms (dB) | "
            "error |");
}

TEST(FitTableTest, DcLawMarkdown) {
  const std::vector<std::string> lines = Lines(FitTableMarkdown(TableRows(), "dc_law"));
  ASSERT_EQ(lines.size(), 2u + 3u);
  EXPECT_EQ(lines[0], "| robot | joint | rho (m) | a | b | c | d | points |");
  EXPECT_EQ(lines[1], "|---|---|---|---|---|---|---|---|");
  EXPECT_EQ(lines[2], "| 3R | 1 | all | 480 | 0.16 | 3.4 | 2.1 | 40 |");
  EXPECT_EQ(lines[3], "| 3R | 1 | 0.1 | 465 | 0.14 | 4.2 | 2.2 | 10 |");
  EXPECT_EQ(lines[4], "| 3R | 2 | all | 315 | 0.96 | 3.2 | 1.9 | 40 |");
}

TEST(FitTableTest, FractionalCsv) {
  const std::vector<std::string> lines = Lines(FitTableCsv(TableRows(), "fractional"));
  ASSERT_EQ(lines.size(), 1u + 4u);
  EXPECT_EQ(lines[0],
            "robot,joint,r,rho,a,b,k,alpha,rms_db,robot_index,resolver_index,w0,index,error");
  // Numbers in their shortest round-trip form.
  EXPECT_EQ(lines[1], "3,1,2,0.1,0.01,0.004,0.96,1.0912345678901234,0.25,0,0,3,11,");
  EXPECT_EQ(lines[4], "3,2,2,0.3,,,,,,0,0,3,12,\"the fit did not converge, | at all\"");
  // Every number reads back as the same double.
  const std::vector<std::string> fields = absl::StrSplit(lines[1], ',');
  EXPECT_EQ(std::stod(fields[7]), 1.0912345678901234);
}

TEST(FitTableTest, DcLawCsv) {
  const std::vector<std::string> lines = Lines(FitTableCsv(TableRows(), "dc_law"));
  ASSERT_EQ(lines.size(), 1u + 3u);
  EXPECT_EQ(lines[0], "robot,joint,rho,a,b,c,d,rms_ln,points,robot_index,resolver_index,w0,error");
  EXPECT_EQ(lines[1], "3,1,all,480,0.16,3.4,2.1,0.1,40,0,0,3,");
}

TEST(FitTableTest, UnknownKindGivesNothing) {
  EXPECT_EQ(FitTableMarkdown(TableRows(), "other"), "");
  EXPECT_EQ(FitTableCsv(TableRows(), "other"), "");
}

TEST(FitTableTest, NoRowsGiveAHeaderOnly) {
  EXPECT_EQ(Lines(FitTableMarkdown({}, "dc_law")).size(), 2u);
  EXPECT_EQ(Lines(FitTableCsv({}, "fractional")).size(), 1u);
}

}  // namespace
}  // namespace clpsweep::client
