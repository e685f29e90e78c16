#include "client/csv.h"

#include <string>
#include <utility>
#include <vector>

#include "gtest/gtest.h"

namespace clpsweep::client {
namespace {

TEST(CsvTest, ParsesRowsAndAHeader) {
  auto data = ParseXyCsv("q,qd\n1,2\n 3.5 , -4e-3 \r\n\n+5,6\n");
  ASSERT_TRUE(data.ok()) << data.status();
  EXPECT_EQ(data->x, (std::vector<double>{1, 3.5, 5}));
  EXPECT_EQ(data->y, (std::vector<double>{2, -4e-3, 6}));
  data = ParseXyCsv("0,0\n1,1");
  ASSERT_TRUE(data.ok());
  EXPECT_EQ(data->x.size(), 2u);
}

TEST(CsvTest, RefusesMalformedInputNamingTheLine) {
  auto bad = ParseXyCsv("x,y\n1,2\n3\n");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("line 3"), std::string::npos);
  EXPECT_FALSE(ParseXyCsv("1,2,3\n").ok());
  EXPECT_FALSE(ParseXyCsv("1,abc\n").ok());
  EXPECT_FALSE(ParseXyCsv("1,nan\n").ok());
  EXPECT_FALSE(ParseXyCsv("1,inf\n").ok());
  EXPECT_FALSE(ParseXyCsv("x,y\n").ok());
  EXPECT_FALSE(ParseXyCsv("").ok());
  EXPECT_FALSE(ParseXyCsv("x,y\na,b\n").ok());  // only the first line may be a header
}

// Found by fuzz_csv: a refusal quoted the whole line, however long.
TEST(CsvTest, ARefusalQuotesACutLine) {
  const absl::StatusOr<XyData> data =
      ParseXyCsv("x,y\n1,\r" + std::string(100000, 'z') + "\n");
  ASSERT_FALSE(data.ok());
  EXPECT_LT(data.status().message().size(), 100u) << data.status();
  EXPECT_NE(data.status().message().find("line 2: not a number in '1,\\x0dzzz"),
            absl::string_view::npos)
      << data.status();
}

TEST(CsvTest, MissingFileIsNotFound) {
  EXPECT_EQ(ReadXyCsv("/nonexistent/file.csv").status().code(), absl::StatusCode::kNotFound);
}

// RFC 4180: a field is quoted only when it must be, with its quotes doubled.
TEST(CsvTest, RowsQuoteOnlyWhatMustBe) {
  const std::pair<std::string, std::string> kFields[] = {{"plain text 1.5", "plain text 1.5"},
                                                         {"", ""},
                                                         {"a,b", "\"a,b\""},
                                                         {"say \"hi\"", "\"say \"\"hi\"\"\""},
                                                         {"line\nbreak", "\"line\nbreak\""},
                                                         {"cr\r", "\"cr\r\""}};
  for (const auto& [text, written] : kFields) EXPECT_EQ(CsvField(text), written) << text;
  EXPECT_EQ(CsvRow({"x", "", "1,2"}), "x,,\"1,2\"\n");
  EXPECT_EQ(CsvRow({}), "\n");
}

}  // namespace
}  // namespace clpsweep::client
