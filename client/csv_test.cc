#include "client/csv.h"

#include <cstdio>
#include <filesystem>
#include <fstream>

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

TEST(CsvTest, MissingFileIsNotFound) {
  EXPECT_EQ(ReadXyCsv("/nonexistent/file.csv").status().code(), absl::StatusCode::kNotFound);
}

TEST(CsvTest, AtomicWriteReplacesWholeAndLeavesNothingOnError) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "clpsweep_csv_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "out.csv").string();
  ASSERT_TRUE(WriteFileAtomically(path, "a\n").ok());
  ASSERT_TRUE(WriteFileAtomically(path, "b,c\n").ok());
  std::ifstream in(path);
  std::string contents((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(contents, "b,c\n");
  EXPECT_FALSE(WriteFileAtomically((dir / "missing" / "x.csv").string(), "x").ok());
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    (void)entry;
    ++files;
  }
  EXPECT_EQ(files, 1);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace clpsweep::client
