#include "client/plot.h"

#include <stdlib.h>

#include <cmath>
#include <complex>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace clpsweep::client::plot {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

#define SKIP_WITHOUT_GNUPLOT()                                                    \
  do {                                                                            \
    if (!CheckGnuplot().ok()) GTEST_SKIP() << "gnuplot is not installed on PATH"; \
  } while (0)

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

// Checks that `path` is a complete picture in the format of its extension.
void ExpectPicture(const fs::path& path) {
  ASSERT_TRUE(fs::exists(path)) << path;
  const std::string bytes = ReadAll(path);
  ASSERT_FALSE(bytes.empty()) << path;
  if (absl::AsciiStrToLower(path.extension().string()) == ".png") {
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << path;
  } else {
    EXPECT_THAT(bytes, HasSubstr("<svg")) << path;
    EXPECT_THAT(bytes, HasSubstr("</svg>")) << path;
  }
}

std::vector<std::string> Entries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) {
    names.push_back(entry.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

// The private directories the plots leave in the temporary directory.
int PlotTempDirs() {
  int count = 0;
  for (const auto& entry : fs::directory_iterator(fs::temp_directory_path())) {
    if (absl::StartsWith(entry.path().filename().string(), "clpsweep-plot-")) ++count;
  }
  return count;
}

class PlotTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::path(::testing::TempDir()) / absl::StrCat("plot_test_", info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    // A temporary root of its own, so that tests running in parallel in
    // other processes do not change the count.
    const fs::path tmp = dir_.string() + ".tmp";
    fs::remove_all(tmp);
    fs::create_directories(tmp);
    const char* old_tmp = std::getenv("TMPDIR");
    old_tmpdir_ = old_tmp != nullptr ? old_tmp : "";
    setenv("TMPDIR", tmp.c_str(), 1);
    temp_dirs_before_ = PlotTempDirs();
  }
  void TearDown() override {
    EXPECT_EQ(PlotTempDirs(), temp_dirs_before_) << "a temporary directory was left behind";
    // CLPSWEEP_PLOT_DIR=/tmp/plots keeps the pictures for looking at.
    if (const char* keep = std::getenv("CLPSWEEP_PLOT_DIR"); keep != nullptr) {
      fs::create_directories(keep);
      for (const auto& entry : fs::directory_iterator(dir_)) {
        fs::copy_file(entry.path(), fs::path(keep) / entry.path().filename(),
                      fs::copy_options::overwrite_existing);
      }
    }
    fs::remove_all(dir_);
    fs::remove_all(dir_.string() + ".tmp");
    if (old_tmpdir_.empty()) {
      unsetenv("TMPDIR");
    } else {
      setenv("TMPDIR", old_tmpdir_.c_str(), 1);
    }
  }
  std::string Out(const std::string& name) const { return (dir_ / name).string(); }

  fs::path dir_;
  std::string old_tmpdir_;
  int temp_dirs_before_ = 0;
};

// ---------------------------------------------------------------- inputs

v1::PointCoordinates Coordinates(int robot, double r, double rho) {
  v1::PointCoordinates at;
  at.set_index(7);
  at.set_robot(robot);
  at.set_resolver(v1::RESOLVER_CLP);
  at.set_r(r);
  at.set_rho(rho);
  at.set_w0(3);
  return at;
}

// Drifting ellipses, one per joint, as in Fig. 3.
v1::PointResult PhasePoint(int joints) {
  v1::PointResult point;
  point.set_status(v1::POINT_STATUS_OK);
  point.set_dim_l(0.88);
  for (int j = 0; j < joints; ++j) {
    v1::JointResult* joint = point.add_joints();
    joint->set_dim_c(1.6 + 0.01 * j);
    joint->set_has_phase_plane(true);
    const double amplitude = 0.2 / (j + 1);
    for (int n = 0; n < 4000; ++n) {
      const double t = n * 0.02;
      const double drift = 0.1 * std::sin(0.05 * t);
      joint->add_phase_q(amplitude * std::cos(3 * t) + drift - 0.5 * j);
      joint->add_phase_qd(-3 * amplitude * std::sin(3 * t) + 0.005 * std::cos(0.05 * t));
    }
  }
  return point;
}

v1::Series* AddSeries(v1::Surface* surface, const std::string& robot) {
  v1::Series* series = surface->add_series();
  (*series->mutable_labels())["robot"] = robot;
  return series;
}

// dim_C or dim_L against r for the 3R and 4R robots, with holes.
v1::Surface DimensionSurface(const std::string& metric, double level) {
  v1::Surface surface;
  surface.set_metric(metric);
  surface.set_x_axis("r");
  for (int robot : {3, 4}) {
    v1::Series* series = AddSeries(&surface, absl::StrCat(robot));
    for (int i = 0; i < 29; ++i) {
      const double r = 0.1 * (i + 1);
      series->add_x(r);
      const bool hole = (robot == 3 && (i == 9 || i == 10)) || (robot == 4 && i == 20);
      series->add_values(hole ? std::nan("") : level + 0.1 * robot * std::exp(-r) - 0.02 * r);
      series->add_done(!hole);
    }
  }
  return surface;
}

// Bands of G = k (s^alpha + a) / (s^alpha + b), with the fit itself.
std::vector<std::pair<v1::PointCoordinates, v1::PointResult>> BodePoints(int joints) {
  std::vector<std::pair<v1::PointCoordinates, v1::PointResult>> points;
  for (double rho : {0.1, 0.3, 0.5}) {
    v1::PointResult result;
    result.set_status(v1::POINT_STATUS_OK);
    for (int j = 0; j < joints; ++j) {
      v1::JointResult* joint = result.add_joints();
      joint->set_has_response(true);
      v1::FractionalFit* fit = joint->mutable_fit();
      fit->set_k(0.96 - 0.2 * j);
      fit->set_a(0.05 + rho);
      fit->set_b(0.004 + 0.02 * rho);
      fit->set_alpha(1.1 - 0.3 * rho);
      fit->set_rms_db(0.4);
      for (int band = 0; band < 200; ++band) {
        const double w = 0.0126 * std::pow(100 / 0.0126, band / 199.0);
        const std::complex<double> s =
            std::polar(std::pow(w, fit->alpha()), fit->alpha() * std::numbers::pi / 2);
        const std::complex<double> g =
            fit->k() * (s + fit->a()) / (s + fit->b()) * (1 + 0.1 * std::sin(17.0 * band + j));
        joint->add_response_w(w);
        joint->add_response_re(g.real());
        joint->add_response_im(g.imag());
      }
    }
    points.emplace_back(Coordinates(joints, 2, rho), std::move(result));
  }
  return points;
}

// |X_1| over r (x) and w/w0 (y): harmonics above r_s, a spread spectrum below,
// a few exact zeros and one r not computed yet.
v1::Surface SpectrumSurface(int series_count) {
  v1::Surface surface;
  surface.set_metric("spectrum");
  surface.set_x_axis("r");
  surface.set_y_axis("w_over_w0");
  for (int k = 0; k < series_count; ++k) {
    v1::Series* series = AddSeries(&surface, absl::StrCat(3 + k));
    for (int i = 0; i < 28; ++i) series->add_x(0.1 * (i + 1));
    for (int m = 0; m <= 2000; ++m) series->add_y(m * 0.005);
    const double r_s = 1.0 + 0.5 * k;
    for (int m = 0; m <= 2000; ++m) {
      const double ratio = m * 0.005;
      for (int i = 0; i < 28; ++i) {
        const double r = 0.1 * (i + 1);
        double v = 1e-6 * std::exp(-ratio);
        if (r < r_s) v += 1e-3 * std::exp(-ratio / 3) * (1.2 + std::sin(40 * ratio + r));
        if (m % 200 == 0) v += 0.3 / (1 + m / 200);  // the harmonics of w0
        if (m == 0) v = 1e-2 * r * r;                // DC
        const bool hole = i == 12;
        if (m == 777 || m == 1500) v = 0;  // exact zeros: drawn as missing
        series->add_values(hole ? std::nan("") : v);
        series->add_done(!hole);
      }
    }
  }
  return surface;
}

// ---------------------------------------------------------------- pictures

TEST_F(PlotTest, PhasePlanesRenderPngAndSvg) {
  SKIP_WITHOUT_GNUPLOT();
  const v1::PointResult point = PhasePoint(3);
  for (const char* name : {"phase_planes.png", "phase_planes.svg"}) {
    ASSERT_TRUE(PhasePlanes(Coordinates(3, 1, 0.1), point, Out(name)).ok()) << name;
    ExpectPicture(dir_ / name);
  }
  const std::string svg = ReadAll(dir_ / "phase_planes.svg");
  EXPECT_THAT(svg, HasSubstr("1.62"));  // joint 3's dim_C in its title
  EXPECT_THAT(svg, HasSubstr("0.88"));  // dim_L in the page title
  EXPECT_EQ(Entries(dir_), (std::vector<std::string>{"phase_planes.png", "phase_planes.svg"}));
}

TEST_F(PlotTest, PhasePlanesOfFourJoints) {
  SKIP_WITHOUT_GNUPLOT();
  ASSERT_TRUE(PhasePlanes(Coordinates(4, 1.5, 0.1), PhasePoint(4), Out("phase_4r.png")).ok());
  ExpectPicture(dir_ / "phase_4r.png");
}

TEST_F(PlotTest, PhasePlanesRefuseAPointWithoutThem) {
  v1::PointResult point;
  point.set_status(v1::POINT_STATUS_SINGULAR);
  point.add_joints()->set_dim_c(1);
  const absl::Status status = PhasePlanes(Coordinates(3, 1, 0.1), point, Out("none.png"));
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;
  EXPECT_THAT(status.message(), HasSubstr("POINT_STATUS_SINGULAR"));

  point.mutable_joints(0)->add_phase_q(1);
  EXPECT_EQ(PhasePlanes(Coordinates(3, 1, 0.1), point, Out("none.png")).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(Entries(dir_).empty());
}

TEST_F(PlotTest, DimensionsWithHoles) {
  SKIP_WITHOUT_GNUPLOT();
  const v1::Surface dim_c = DimensionSurface("dim_c", 1.4);
  const v1::Surface dim_l = DimensionSurface("dim_l", 0.8);
  for (const char* name : {"dimensions.png", "dimensions.svg"}) {
    ASSERT_TRUE(Dimensions(dim_c, dim_l, Out(name)).ok()) << name;
    ExpectPicture(dir_ / name);
  }
  EXPECT_THAT(ReadAll(dir_ / "dimensions.svg"), HasSubstr("4R"));  // the legend
}

TEST_F(PlotTest, DimensionsOfAnEmptySweepSayNoData) {
  SKIP_WITHOUT_GNUPLOT();
  v1::Surface dim_c = DimensionSurface("dim_c", 1.4);
  for (v1::Series& series : *dim_c.mutable_series()) {
    for (int i = 0; i < series.done_size(); ++i) series.set_done(i, false);
  }
  ASSERT_TRUE(Dimensions(dim_c, v1::Surface(), Out("dimensions_empty.svg")).ok());
  ASSERT_TRUE(Dimensions(dim_c, v1::Surface(), Out("dimensions_empty.png")).ok());
  ExpectPicture(dir_ / "dimensions_empty.png");
  EXPECT_THAT(ReadAll(dir_ / "dimensions_empty.svg"), HasSubstr("no data"));
  // No series at all, and one series without labels: no legend.
  ASSERT_TRUE(Dimensions(v1::Surface(), v1::Surface(), Out("dimensions_none.png")).ok());
  ExpectPicture(dir_ / "dimensions_none.png");
  v1::Surface single = DimensionSurface("dim_c", 1.4);
  single.mutable_series()->RemoveLast();
  single.mutable_series(0)->clear_labels();
  ASSERT_TRUE(Dimensions(single, v1::Surface(), Out("dimensions_single.png")).ok());
  ExpectPicture(dir_ / "dimensions_single.png");
}

TEST_F(PlotTest, DimensionsRefuseBadSurfaces) {
  v1::Surface dim_c = DimensionSurface("dim_c", 1.4);
  v1::Surface two_axes = dim_c;
  two_axes.set_y_axis("rho");
  two_axes.mutable_series(0)->add_y(0.1);
  EXPECT_EQ(Dimensions(two_axes, dim_c, Out("d.png")).code(), absl::StatusCode::kInvalidArgument);
  v1::Surface short_done = dim_c;
  short_done.mutable_series(1)->mutable_done()->RemoveLast();
  EXPECT_EQ(Dimensions(dim_c, short_done, Out("d.png")).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(Entries(dir_).empty());
}

TEST_F(PlotTest, BodeWithTheFittedModel) {
  SKIP_WITHOUT_GNUPLOT();
  for (int joints : {3, 4}) {
    for (const char* extension : {".png", ".svg"}) {
      const std::string name = absl::StrCat("bode_", joints, "r", extension);
      ASSERT_TRUE(Bode(BodePoints(joints), joints,
                       absl::StrCat("CLP, ", joints, "R robot, r = 2 m, doublet"), Out(name))
                      .ok())
          << name;
      ExpectPicture(dir_ / name);
    }
  }
  EXPECT_THAT(ReadAll(dir_ / "bode_3r.svg"), HasSubstr("fit (21)"));
}

TEST_F(PlotTest, BodeEscapesTheTitle) {
  SKIP_WITHOUT_GNUPLOT();
  auto points = BodePoints(2);
  points[1].second.mutable_joints(0)->clear_fit();  // a joint without a fit: points only
  const std::string title = "it's \"quoted\", a_b ^c {d} @e &f ~g \\h\nnext";
  ASSERT_TRUE(Bode(points, 2, title, Out("bode_title.svg")).ok());
  ASSERT_TRUE(Bode(points, 2, title, Out("bode_title.png")).ok());
  ExpectPicture(dir_ / "bode_title.png");
  const std::string svg = ReadAll(dir_ / "bode_title.svg");
  EXPECT_THAT(svg, HasSubstr("it's"));
  EXPECT_THAT(svg, HasSubstr("a_b"));
}

TEST_F(PlotTest, BodeRefusesWhatItCannotDraw) {
  EXPECT_EQ(Bode({}, 3, "", Out("b.png")).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Bode(BodePoints(3), 0, "", Out("b.png")).code(), absl::StatusCode::kInvalidArgument);
  auto points = BodePoints(3);
  points[0].second.mutable_joints(1)->add_response_w(1);
  EXPECT_EQ(Bode(points, 3, "", Out("b.png")).code(), absl::StatusCode::kInvalidArgument);
  std::vector<std::pair<v1::PointCoordinates, v1::PointResult>> silent = {
      {Coordinates(3, 2, 0.1), PhasePoint(3)}};
  EXPECT_EQ(Bode(silent, 3, "", Out("b.png")).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(Entries(dir_).empty());
}

TEST_F(PlotTest, SpectrumMapAsHeatMapAndSurface) {
  SKIP_WITHOUT_GNUPLOT();
  const v1::Surface one = SpectrumSurface(1);
  const v1::Surface two = SpectrumSurface(2);
  for (const char* extension : {".png", ".svg"}) {
    for (bool surface3d : {false, true}) {
      const std::string kind = surface3d ? "surface" : "map";
      const std::string name1 = absl::StrCat("spectrum_", kind, extension);
      ASSERT_TRUE(SpectrumMap(one, surface3d, Out(name1)).ok()) << name1;
      ExpectPicture(dir_ / name1);
      const std::string name2 = absl::StrCat("spectrum_", kind, "_two", extension);
      ASSERT_TRUE(SpectrumMap(two, surface3d, Out(name2)).ok()) << name2;
      ExpectPicture(dir_ / name2);
    }
  }
}

TEST_F(PlotTest, SpectrumMapWithFrequencyOnX) {
  SKIP_WITHOUT_GNUPLOT();
  // The same data transposed: w/w0 across, r up.
  const v1::Surface original = SpectrumSurface(1);
  const v1::Series& in = original.series(0);
  v1::Surface surface;
  surface.set_metric("spectrum");
  surface.set_x_axis("w_over_w0");
  surface.set_y_axis("r");
  v1::Series* out = surface.add_series();
  *out->mutable_x() = in.y();
  *out->mutable_y() = in.x();
  for (int ir = 0; ir < in.x_size(); ++ir) {
    for (int m = 0; m < in.y_size(); ++m) {
      out->add_values(in.values(m * in.x_size() + ir));
      out->add_done(in.done(m * in.x_size() + ir));
    }
  }
  ASSERT_TRUE(SpectrumMap(surface, false, Out("spectrum_transposed.png")).ok());
  ExpectPicture(dir_ / "spectrum_transposed.png");
}

TEST_F(PlotTest, SpectrumOfOnePointIsACurve) {
  SKIP_WITHOUT_GNUPLOT();
  v1::Surface surface;
  surface.set_metric("spectrum");
  surface.set_x_axis("w_over_w0");
  v1::Series* series = surface.add_series();
  for (int m = 0; m <= 1000; ++m) {
    series->add_x(m * 0.01);
    series->add_values(m % 100 == 0 ? 0.5 : 1e-4 * std::exp(-m * 0.01) * (m == 550 ? 0 : 1));
    series->add_done(m < 900 || m > 920);
  }
  for (bool surface3d : {false, true}) {
    const std::string name = surface3d ? "spectrum_curve_3d.png" : "spectrum_curve.png";
    ASSERT_TRUE(SpectrumMap(surface, surface3d, Out(name)).ok()) << name;
    ExpectPicture(dir_ / name);
  }
}

TEST_F(PlotTest, SpectrumMapRefusesBadSurfaces) {
  EXPECT_EQ(SpectrumMap(v1::Surface(), false, Out("s.png")).code(),
            absl::StatusCode::kInvalidArgument);
  v1::Surface surface = SpectrumSurface(1);
  surface.mutable_series(0)->add_values(1);
  EXPECT_EQ(SpectrumMap(surface, false, Out("s.png")).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(Entries(dir_).empty());
}

// ---------------------------------------------------------------- failures

TEST_F(PlotTest, BadExtensionIsRefused) {
  const v1::PointResult point = PhasePoint(3);
  for (const char* name : {"picture.pdf", "picture", "picture.png.txt"}) {
    EXPECT_EQ(PhasePlanes(Coordinates(3, 1, 0.1), point, Out(name)).code(),
              absl::StatusCode::kInvalidArgument)
        << name;
    EXPECT_EQ(
        Dimensions(DimensionSurface("dim_c", 1), DimensionSurface("dim_l", 1), Out(name)).code(),
        absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(Bode(BodePoints(3), 3, "", Out(name)).code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(SpectrumMap(SpectrumSurface(1), false, Out(name)).code(),
              absl::StatusCode::kInvalidArgument);
  }
  EXPECT_TRUE(Entries(dir_).empty());
}

TEST_F(PlotTest, UpperCaseExtensionIsAccepted) {
  SKIP_WITHOUT_GNUPLOT();
  ASSERT_TRUE(PhasePlanes(Coordinates(3, 1, 0.1), PhasePoint(3), Out("UPPER.PNG")).ok());
  ExpectPicture(dir_ / "UPPER.PNG");
}

TEST_F(PlotTest, MissingDirectoryIsRefusedAndNothingIsLeft) {
  const std::string out = (dir_ / "no" / "such" / "dir" / "p.png").string();
  const absl::Status status = PhasePlanes(Coordinates(3, 1, 0.1), PhasePoint(3), out);
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound) << status;
  EXPECT_TRUE(Entries(dir_).empty());
  EXPECT_FALSE(fs::exists(dir_ / "no"));
}

TEST_F(PlotTest, AFailedRenderKeepsTheOldFile) {
  { std::ofstream(dir_ / "old.png") << "old"; }
  v1::PointResult no_phase;
  no_phase.add_joints();
  EXPECT_FALSE(PhasePlanes(Coordinates(3, 1, 0.1), no_phase, Out("old.png")).ok());
  EXPECT_EQ(ReadAll(dir_ / "old.png"), "old");
  EXPECT_EQ(Entries(dir_), std::vector<std::string>{"old.png"});
}

TEST_F(PlotTest, ARenderReplacesTheOldFile) {
  SKIP_WITHOUT_GNUPLOT();
  { std::ofstream(dir_ / "replace.png") << "old"; }
  ASSERT_TRUE(PhasePlanes(Coordinates(3, 1, 0.1), PhasePoint(3), Out("replace.png")).ok());
  ExpectPicture(dir_ / "replace.png");
  EXPECT_EQ(Entries(dir_), std::vector<std::string>{"replace.png"});
}

TEST_F(PlotTest, MissingGnuplotIsAFailedPrecondition) {
  const char* old = std::getenv("PATH");
  const std::string saved = old != nullptr ? old : "";
  const fs::path empty = dir_ / "empty_bin";
  fs::create_directories(empty);
  ::setenv("PATH", empty.c_str(), 1);
  const absl::Status check = CheckGnuplot();
  const absl::Status status =
      PhasePlanes(Coordinates(3, 1, 0.1), PhasePoint(3), Out("no_gnuplot.png"));
  ::setenv("PATH", saved.c_str(), 1);
  EXPECT_EQ(check.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;
  EXPECT_THAT(status.message(), HasSubstr("apt-get install gnuplot"));
  EXPECT_FALSE(fs::exists(dir_ / "no_gnuplot.png"));
  fs::remove_all(empty);
}

// Puts an executable `gnuplot` with `body` first on PATH while alive.
class FakeGnuplot {
 public:
  FakeGnuplot(const fs::path& dir, const std::string& body) : dir_(dir / "fake_bin") {
    fs::create_directories(dir_);
    std::ofstream(dir_ / "gnuplot") << "#!/bin/sh\n" << body << "\n";
    fs::permissions(dir_ / "gnuplot", fs::perms::owner_all);
    const char* path = std::getenv("PATH");
    saved_ = path != nullptr ? path : "";
    ::setenv("PATH", absl::StrCat(dir_.string(), ":", saved_).c_str(), 1);
  }
  ~FakeGnuplot() {
    ::setenv("PATH", saved_.c_str(), 1);
    fs::remove_all(dir_);
  }

 private:
  fs::path dir_;
  std::string saved_;
};

TEST_F(PlotTest, AFailingGnuplotLeavesNothing) {
  absl::Status status;
  {
    // Writes half a picture, then fails the way gnuplot reports script errors.
    FakeGnuplot fake(dir_,
                     "echo partial > \"$(dirname \"$2\")/picture.png\"\n"
                     "echo '\"plot.gp\" line 3: undefined variable: boom' >&2\nexit 1");
    status = PhasePlanes(Coordinates(3, 1, 0.1), PhasePoint(3), Out("failed.png"));
  }
  EXPECT_EQ(status.code(), absl::StatusCode::kInternal) << status;
  EXPECT_THAT(status.message(), HasSubstr("undefined variable: boom"));
  EXPECT_TRUE(Entries(dir_).empty());
}

TEST_F(PlotTest, AnEmptyPictureIsAnError) {
  absl::Status status;
  {
    FakeGnuplot fake(dir_, "exit 0");
    status = Bode(BodePoints(3), 3, "", Out("empty.svg"));
  }
  EXPECT_EQ(status.code(), absl::StatusCode::kInternal) << status;
  EXPECT_TRUE(Entries(dir_).empty());
}

}  // namespace
}  // namespace clpsweep::client::plot
