// Runs the clpsweep binary as a user would and checks its output, exit codes
// and error lines.
#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace {

struct Outcome {
  int code = -1;
  std::string out, err;
};

Outcome Clpsweep(const std::string& args) {
  // Tests run in parallel: each call has its own stderr file.
  std::string err_path = std::filesystem::temp_directory_path() / "clpsweep_cli_err_XXXXXX";
  const int fd = mkstemp(err_path.data());
  close(fd);
  const std::string command = std::string(CLPSWEEP_BIN) + " " + args + " 2>" + err_path;
  Outcome run;
  FILE* pipe = popen(command.c_str(), "r");
  std::array<char, 4096> buffer;
  size_t n;
  while ((n = fread(buffer.data(), 1, buffer.size(), pipe)) > 0) run.out.append(buffer.data(), n);
  const int status = pclose(pipe);
  run.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream err(err_path);
  run.err.assign(std::istreambuf_iterator<char>(err), std::istreambuf_iterator<char>());
  std::filesystem::remove(err_path);
  return run;
}

int Lines(const std::string& s) {
  int lines = 0;
  for (char c : s) lines += c == '\n';
  return lines;
}

std::string TempFile(const std::string& name, const std::string& contents) {
  const std::string path = std::filesystem::temp_directory_path() / name;
  std::ofstream(path) << contents;
  return path;
}

TEST(CliTest, SimulateJsonHasTheDocumentedFields) {
  const Outcome run =
      Clpsweep("simulate --robot 3 --r 1 --rho 0.1 --cycles 20 --transient 2 --json");
  ASSERT_EQ(run.code, 0) << run.err;
  const nlohmann::json j = nlohmann::json::parse(run.out);
  EXPECT_EQ(j["status"], "OK");
  for (const char* key : {"dim_c", "drift", "dc"}) {
    ASSERT_TRUE(j[key].is_array()) << key;
    EXPECT_EQ(j[key].size(), 3u) << key;
  }
  for (const char* key :
       {"dim_l", "lambda1", "lambda2", "tracking_error_max", "mu_min", "mu_mean", "mu_max"}) {
    EXPECT_TRUE(j[key].is_number()) << key;
  }
  EXPECT_GT(j["dim_c"][0].get<double>(), 1.0);
  EXPECT_LT(j["tracking_error_max"].get<double>(), 1e-6);
}

TEST(CliTest, SimulateWritesCsvFiles) {
  const std::string plane = std::filesystem::temp_directory_path() / "clpsweep_plane.csv";
  const std::string spectrum = std::filesystem::temp_directory_path() / "clpsweep_spectrum.csv";
  const std::string response = std::filesystem::temp_directory_path() / "clpsweep_response.csv";
  const Outcome run = Clpsweep(
      "simulate --robot 3 --r 2 --rho 0.1 --cycles 10 --transient 1 "
      "--excitation doublet --phase-plane-csv " +
      plane + " --spectrum-csv " + spectrum + " --response-csv " + response);
  ASSERT_EQ(run.code, 0) << run.err;
  std::ifstream p(plane), s(spectrum), r(response);
  std::string header;
  std::getline(p, header);
  EXPECT_EQ(header, "joint,q,qd");
  std::getline(s, header);
  EXPECT_EQ(header, "w_over_w0,x_1,x_2,x_3");
  std::getline(r, header);
  EXPECT_EQ(header, "joint,w,magnitude,phase,fit_magnitude");
  // The human summary names the status and the fit table.
  EXPECT_NE(run.out.find("OK"), std::string::npos);
  EXPECT_NE(run.out.find("alpha"), std::string::npos);
}

// LYAPUNOV from the command line: the spectrum in the JSON (per step, per
// second = per step / dt, per cycle), the table in the summary, the
// convergence curve in a CSV file whose last row is the result.
TEST(CliTest, SimulateLyapunov) {
  const Outcome run = Clpsweep(
      "simulate --robot 3 --r 1.2 --rho 0.1 --cycles 3 --transient 2 --lyapunov "
      "--lyapunov-points 10 --json --full");
  ASSERT_EQ(run.code, 0) << run.err;
  const nlohmann::json j = nlohmann::json::parse(run.out)["lyapunov"];
  ASSERT_EQ(j["per_step"].size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(j["per_second"][i].get<double>(), j["per_step"][i].get<double>() / 0.001);
  }
  EXPECT_LT(j["per_step"][2].get<double>(), -3);  // a task-space direction
  EXPECT_EQ(j["convergence"]["steps"].size(), 10u);
  EXPECT_EQ(j["convergence"]["per_second"].back(), j["per_second"]);
  EXPECT_EQ(j["reorthonormalize_every"], 1);

  const std::string csv = std::filesystem::temp_directory_path() / "clpsweep_lyapunov.csv";
  const Outcome human = Clpsweep(
      "simulate --robot 3 --r 1.2 --rho 0.1 --cycles 3 --transient 2 --lyapunov-points 10 "
      "--lyapunov-csv " + csv);
  ASSERT_EQ(human.code, 0) << human.err;
  EXPECT_NE(human.out.find("Kaplan-Yorke"), std::string::npos) << human.out;
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "step,t,lambda_1,lambda_2,lambda_3");
  int rows = 0;
  while (std::getline(in, line)) ++rows;
  EXPECT_EQ(rows, 10);
}

TEST(CliTest, BadSimulateInputGetsOneLineAndNonZeroExit) {
  for (const char* args : {
           "simulate --robot 3 --r 2.95 --rho 0.1",  // unreachable
           "simulate --robot 1 --r 1 --rho 0.1",     // k < 2
           "simulate --robot 3 --r nan --rho 0.1",   // NaN
           "simulate --robot 3 --r 1 --rho 0",       // rho <= 0
           "simulate --robot 3 --r 1 --rho 0.1 --resolver newton",
           "simulate --robot 3 --r abc --rho 0.1",  // not a number
           "simulate --robot 3 --rho 0.1",          // missing --r
           "simulate --robot 3 --r 1 --rho 0.1 --cycles 0",
           "simulate --robot 3 --r 1 --rho 0.1 --lyapunov --lyapunov-every 0",  // m <= 0
           // 1 cycle, 2094 steps: too short for 10 blocks of m = 300
           "simulate --robot 3 --r 1 --rho 0.1 --cycles 1 --lyapunov --lyapunov-every 300",
       }) {
    const Outcome run = Clpsweep(args);
    EXPECT_NE(run.code, 0) << args;
    EXPECT_EQ(Lines(run.err), 1) << args << ": " << run.err;
    EXPECT_EQ(run.err.rfind("clpsweep: error: ", 0), 0u) << run.err;
    EXPECT_TRUE(run.out.empty()) << args;
  }
}

TEST(CliTest, BoxdimOfASegmentAndOfPoints) {
  std::string csv = "x,y\n";
  // Both columns the same text, so they normalise to the same doubles and the
  // polyline is exactly the diagonal.
  for (int i = 0; i <= 100; ++i) {
    const std::string v = std::to_string(i / 100.0);
    csv += v + "," + v + "\n";
  }
  const std::string path = TempFile("clpsweep_segment.csv", csv);
  Outcome run = Clpsweep("analyze boxdim --input " + path + " --json");
  ASSERT_EQ(run.code, 0) << run.err;
  nlohmann::json j = nlohmann::json::parse(run.out);
  EXPECT_NEAR(j["dim_c"].get<double>(), 1.0, 1e-12);
  EXPECT_NEAR(j["r2"].get<double>(), 1.0, 1e-12);
  EXPECT_EQ(j["counts"].size(), 9u);
  EXPECT_EQ(j["counts"][8]["count"], 1024);

  run = Clpsweep("analyze boxdim --input " + path + " --points --jmin 2 --jmax 8 --json");
  ASSERT_EQ(run.code, 0) << run.err;
  j = nlohmann::json::parse(run.out);
  EXPECT_EQ(j["counts"].size(), 7u);
  EXPECT_EQ(j["counts"][6]["count"], 101);  // 101 points in distinct 1/256 boxes
}

TEST(CliTest, BadBoxdimInputGetsOneLineAndNonZeroExit) {
  const std::string malformed = TempFile("clpsweep_bad.csv", "x,y\n1,2\n3,four\n");
  const std::string nan = TempFile("clpsweep_nan.csv", "1,2\nnan,3\n");
  const std::string empty = TempFile("clpsweep_empty.csv", "x,y\n");
  const std::string good = TempFile("clpsweep_good.csv", "0,0\n1,1\n");
  for (const std::string& args : std::vector<std::string>{
           "analyze boxdim --input " + malformed, "analyze boxdim --input " + nan,
           "analyze boxdim --input " + empty, "analyze boxdim --input /nonexistent.csv",
           "analyze boxdim --input " + good + " --jmin 5 --jmax 3",
           std::string("analyze boxdim")}) {
    const Outcome run = Clpsweep(args);
    EXPECT_NE(run.code, 0) << args;
    EXPECT_EQ(Lines(run.err), 1) << args << ": " << run.err;
  }
  EXPECT_NE(Clpsweep("analyze boxdim --input " + malformed).err.find("line 3"), std::string::npos);
}

// An id past int64 used to be clamped silently to 2^63 - 1, asking for
// another sweep than the one named; it is refused before any call is made.
TEST(CliTest, IdsOutOfRangeAreRefusedNotClamped) {
  for (const std::string args :
       {"export 99999999999999999999 --format csv", "status 99999999999999999999",
        "point 1 -99999999999999999999", "cancel 0", "watch -3", "status 1e3"}) {
    const Outcome run = Clpsweep(args + " --server 127.0.0.1:1");
    EXPECT_EQ(run.code, 2) << args << ": " << run.err;
    EXPECT_EQ(Lines(run.err), 1) << args << ": " << run.err;
    EXPECT_EQ(run.err.find("unreachable"), std::string::npos) << args << ": " << run.err;
  }
  const Outcome run = Clpsweep("status 99999999999999999999 --server 127.0.0.1:1");
  EXPECT_NE(run.err.find("99999999999999999999"), std::string::npos) << run.err;
}

// An output that cannot be written (a full disk: /dev/full) is an error,
// with one line, whichever way the output goes.
TEST(CliTest, AFailedWriteOfTheOutputIsAnError) {
  const std::string curve = TempFile("clpsweep_full_curve.csv", "x,y\n0,0\n1,1\n");
  for (const std::string& args : std::vector<std::string>{
           "simulate --robot 3 --r 1 --rho 0.1 --cycles 5 --transient 1 --json > /dev/full",
           "simulate --robot 3 --r 1 --rho 0.1 --cycles 5 --transient 1 > /dev/full",
           "analyze boxdim --input " + curve + " --json > /dev/full", "--help > /dev/full",
           "simulate --robot 3 --r 1 --rho 0.1 --cycles 5 --transient 1 --spectrum-csv "
           "/dev/full"}) {
    const Outcome run = Clpsweep(args);
    EXPECT_EQ(run.code, 1) << args << ": " << run.err;
    EXPECT_EQ(Lines(run.err), 1) << args << ": " << run.err;
    EXPECT_NE(run.err.find("No space left on device"), std::string::npos)
        << args << ": " << run.err;
  }
}

TEST(CliTest, HelpAndVersion) {
  Outcome run = Clpsweep("--help");
  EXPECT_EQ(run.code, 0);
  EXPECT_NE(run.out.find("simulate"), std::string::npos);
  run = Clpsweep("simulate --help");
  EXPECT_EQ(run.code, 0);
  EXPECT_NE(run.out.find("--rho"), std::string::npos);
  run = Clpsweep("--version");
  EXPECT_EQ(run.code, 0);
  EXPECT_NE(run.out.find("clpsweep-engine/"), std::string::npos);
  // The project's version, then the engine's (which keys the cache).
  EXPECT_EQ(run.out.rfind("clpsweep 0.", 0), 0u) << run.out;
  EXPECT_NE(run.out.find("\nengine clpsweep-engine/"), std::string::npos) << run.out;
}

TEST(CliTest, AnUnknownCommandGetsTheClosestOne) {
  Outcome run = Clpsweep("simulat --robot 3");
  EXPECT_EQ(run.code, 2);
  EXPECT_EQ(run.err, "clpsweep: error: unknown command 'simulat'; did you mean 'simulate'? (see --help)\n");
  EXPECT_EQ(run.out, "");
  // After the options that may come first, too.
  run = Clpsweep("--server 127.0.0.1:1 cancle 1");
  EXPECT_EQ(run.code, 2);
  EXPECT_NE(run.err.find("did you mean 'cancel'?"), std::string::npos) << run.err;
  // Nothing near: the list.
  run = Clpsweep("frobnicate");
  EXPECT_EQ(run.code, 2);
  EXPECT_NE(run.err.find("the commands are simulate, analyze, submit,"), std::string::npos)
      << run.err;
}

}  // namespace

namespace {

// Peak resident memory of one run of the binary, kB (wait4 gives each
// child's own figure).
long PeakKilobytes(const std::vector<std::string>& args) {
  const pid_t pid = fork();
  if (pid == 0) {
    const int null = open("/dev/null", O_WRONLY);
    dup2(null, 1);
    std::vector<char*> argv = {const_cast<char*>(CLPSWEEP_BIN)};
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(CLPSWEEP_BIN, argv.data());
    _exit(127);
  }
  int status = 0;
  struct rusage usage;
  wait4(pid, &status, 0, &usage);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  return usage.ru_maxrss;
}

// Memory stays bounded: a default 500-cycle 16R point keeps k (N + 1)
// doubles of joint angles (134 MB), one joint's velocities and one FFT of
// the record at a time. What the point needs is measured above the process's
// own footprint (its libraries), taken from a one-cycle run.
TEST(CliTest, Default16RPointNeedsAbout200Megabytes) {
  const long base = PeakKilobytes({"simulate", "--robot", "16", "--r", "1", "--rho", "0.1",
                                   "--cycles", "1", "--transient", "0"});
  const long peak = PeakKilobytes({"simulate", "--robot", "16", "--r", "1", "--rho", "0.1"});
  EXPECT_LT(peak - base, 200 * 1024) << "peak " << peak << " kB, base " << base << " kB";
  std::cout << "16R default point: peak " << peak << " kB, base " << base << " kB\n";
}

}  // namespace
