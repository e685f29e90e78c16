#include "common/file.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "gtest/gtest.h"

namespace clpsweep {
namespace {

TEST(ErrnoErrorTest, MapsTheCodesACallerActsOn) {
  const absl::Status missing = ErrnoError(ENOENT, "cannot read x");
  EXPECT_EQ(missing.code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(missing.message(), "cannot read x: No such file or directory");
  EXPECT_EQ(ErrnoError(EACCES, "w").code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(ErrnoError(EPERM, "w").code(), absl::StatusCode::kPermissionDenied);
  const absl::Status full = ErrnoError(ENOSPC, "cannot write y");
  EXPECT_EQ(full.code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(full.message(), "cannot write y: No space left on device");
}

TEST(ReadFileTest, ReadsAWholeFileAndNamesAMissingOne) {
  const std::string path = ::testing::TempDir() + "/clpsweep_read_file_" + std::to_string(getpid());
  std::ofstream(path, std::ios::binary) << std::string("a\0b\n", 4);
  absl::StatusOr<std::string> read = ReadFile(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(*read, std::string("a\0b\n", 4));
  std::remove(path.c_str());
  read = ReadFile(path);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(read.status().message().find(path), absl::string_view::npos) << read.status();
  // A directory opens, but is no file to read.
  const absl::Status directory = ReadFile(::testing::TempDir()).status();
  EXPECT_EQ(directory.code(), absl::StatusCode::kFailedPrecondition) << directory;
  EXPECT_NE(directory.message().find("directory"), absl::string_view::npos) << directory;
}

TEST(WriteFileAtomicallyTest, ReplacesWholeAndLeavesNothingOnError) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "clpsweep_file_test";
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

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

class OutFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        std::filesystem::temp_directory_path() / ("clpsweep_out_test_" + std::to_string(getpid()));
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  std::filesystem::path dir_;
};

// --out to a FIFO writes into it (a reader gets the bytes), and the FIFO
// stays one; it is not replaced by a regular file.
TEST_F(OutFileTest, WritesThroughAFifo) {
  const std::string fifo = Path("pipe");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::string got;
  std::thread reader([&] {
    const int fd = ::open(fifo.c_str(), O_RDONLY | O_NONBLOCK);
    ASSERT_GE(fd, 0);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    bool seen = false;
    while (std::chrono::steady_clock::now() < deadline) {
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      char buffer[256];
      const ssize_t n = ::read(fd, buffer, sizeof buffer);
      if (n > 0) {
        got.append(buffer, n);
        seen = true;
      } else if (n == 0 && seen) {
        break;  // the writer closed it
      }
    }
    ::close(fd);
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(100));  // the reader is there
  const absl::Status written = WriteFileAtomically(fifo, "a,b\n1,2\n");
  reader.join();
  EXPECT_TRUE(written.ok()) << written;
  EXPECT_EQ(got, "a,b\n1,2\n");
  EXPECT_TRUE(std::filesystem::is_fifo(fifo));
}

// Through a symlink, the file it names is replaced whole; the link stays.
TEST_F(OutFileTest, ReplacesTheFileASymlinkNames) {
  const std::string target = Path("target.csv"), link = Path("link.csv");
  std::ofstream(target) << "old\n";
  ::chmod(target.c_str(), 0640);
  std::filesystem::create_symlink(target, link);
  ASSERT_TRUE(WriteFileAtomically(link, "new\n").ok());
  EXPECT_TRUE(std::filesystem::is_symlink(link));
  EXPECT_EQ(Slurp(target), "new\n");
  struct stat st;
  ASSERT_EQ(::stat(target.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0640u);  // a replaced file keeps its mode
  // A link to nothing yet: the file is made where it points.
  const std::string dangling = Path("dangling.csv");
  std::filesystem::create_symlink(Path("made.csv"), dangling);
  ASSERT_TRUE(WriteFileAtomically(dangling, "made\n").ok());
  EXPECT_TRUE(std::filesystem::is_symlink(dangling));
  EXPECT_EQ(Slurp(Path("made.csv")), "made\n");
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir_)) files += !entry.is_symlink();
  EXPECT_EQ(files, 2);  // no temporary file left
}

TEST_F(OutFileTest, RefusesADirectoryWithTheReason) {
  const absl::Status s = WriteFileAtomically(dir_.string(), "x");
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("directory"), absl::string_view::npos) << s;
}

// Device nodes (made here, so no system file is at risk): written into, and
// a write that fails (a node like /dev/full) says so; neither is replaced.
TEST_F(OutFileTest, WritesThroughDeviceNodes) {
  const std::string null = Path("null"), full = Path("full");
  if (::mknod(null.c_str(), S_IFCHR | 0666, makedev(1, 3)) != 0 ||
      ::mknod(full.c_str(), S_IFCHR | 0666, makedev(1, 7)) != 0) {
    GTEST_SKIP() << "mknod needs root";
  }
  EXPECT_TRUE(WriteFileAtomically(null, "discarded\n").ok());
  const absl::Status s = WriteFileAtomically(full, "nowhere to go\n");
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("No space left"), absl::string_view::npos) << s;
  struct stat st;
  ASSERT_EQ(::stat(null.c_str(), &st), 0);
  EXPECT_TRUE(S_ISCHR(st.st_mode));
  ASSERT_EQ(::stat(full.c_str(), &st), 0);
  EXPECT_TRUE(S_ISCHR(st.st_mode));
}

}  // namespace
}  // namespace clpsweep
