#include "client/plot.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <stdlib.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>
#include <thread>
#include <tuple>

#include "absl/status/statusor.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "client/csv.h"

extern char** environ;

namespace clpsweep::client::plot {
namespace {

namespace fs = std::filesystem;

constexpr auto kGnuplotTimeout = std::chrono::seconds(120);
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// The colour scale of a spectrum spans at most this many decades below its
// largest value: round-off floors (1e-17 and below) would squash the rest.
constexpr double kSpectrumFloor = 1e-12;

// Distinguishable colours (the "tab10" set), one per curve, cycled.
constexpr const char* kColors[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd",
                                   "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22"};

std::string Color(size_t index) { return kColors[index % std::size(kColors)]; }

// Light solid grid lines, major and minor, behind the data.
constexpr char kGrid[] = "set grid back lt 1 lc rgb '#e3e3e3' lw 1, lt 1 lc rgb '#f1f1f1' lw 1\n";

// ---------------------------------------------------------------- text

// `text` with every character that gnuplot's enhanced mode would interpret
// escaped, and control characters made spaces: it prints as written.
std::string Escape(absl::string_view text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '\\':
      case '^':
      case '_':
      case '@':
      case '&':
      case '~':
      case '{':
      case '}':
        out += '\\';
        out += c;
        break;
      default:
        out += static_cast<unsigned char>(c) < 0x20 ? ' ' : c;
    }
  }
  return out;
}

// A gnuplot single-quoted string holding `markup` (enhanced text: parts
// taken from data must have gone through Escape).
std::string Quote(absl::string_view markup) {
  std::string out = "'";
  for (char c : markup) {
    if (c == '\'') out += '\'';
    out += static_cast<unsigned char>(c) < 0x20 ? ' ' : c;
  }
  out += "'";
  return out;
}

// For titles and tables.
std::string Short(double v) { return std::isfinite(v) ? absl::StrFormat("%.4g", v) : "n/a"; }

// For data files: round-trip exact.
std::string Full(double v) { return std::isfinite(v) ? absl::StrFormat("%.17g", v) : "NaN"; }

std::string RobotName(int joints) { return absl::StrCat(joints, "R"); }

std::string ResolverName(v1::Resolver resolver) {
  switch (resolver) {
    case v1::RESOLVER_CLP:
      return "CLP";
    case v1::RESOLVER_OLP:
      return "OLP";
    case v1::RESOLVER_DLS:
      return "DLS";
    case v1::RESOLVER_GP:
      return "GP";
    default:
      return "";
  }
}

// The label of an axis of a surface, with its unit, as markup.
std::string AxisLabel(absl::string_view axis) {
  if (axis == "r") return "r (m)";
  if (axis == "rho") return "ρ (m)";
  if (axis == "w0") return "ω_0 (rad/s)";
  if (axis == "w_over_w0") return "ω/ω_0 (dimensionless)";
  if (axis == "robot") return "robot (joints)";
  if (axis == "resolver") return "resolver (index)";
  return Escape(axis);
}

// A series' name from its labels, as markup: "3R", "3R, ρ = 0.1".
std::string SeriesLabel(const v1::Series& series) {
  const std::map<std::string, std::string> labels(series.labels().begin(), series.labels().end());
  std::vector<std::string> parts;
  for (const auto& [key, value] : labels) {
    if (absl::StartsWith(key, "resolver.")) continue;  // names of resolver indices on an axis
    if (key == "robot") {
      std::pair<std::string, std::string> split = absl::StrSplit(value, absl::MaxSplits('#', 1));
      parts.push_back(absl::StrCat(Escape(split.first), "R", split.second.empty() ? "" : " #",
                                   Escape(split.second)));
    } else if (key == "resolver") {
      parts.push_back(Escape(absl::AsciiStrToUpper(value)));
    } else if (key == "rho") {
      parts.push_back(absl::StrCat("ρ = ", Escape(value), " m"));
    } else if (key == "r") {
      parts.push_back(absl::StrCat("r = ", Escape(value), " m"));
    } else if (key == "w0") {
      parts.push_back(absl::StrCat("ω_0 = ", Escape(value), " rad/s"));
    } else {
      parts.push_back(absl::StrCat(Escape(key), " = ", Escape(value)));
    }
  }
  return absl::StrJoin(parts, ", ");
}

// ---------------------------------------------------------------- figures

enum class Format { kPng, kSvg };

absl::StatusOr<Format> FormatOf(const std::string& path) {
  const std::string extension = absl::AsciiStrToLower(fs::path(path).extension().string());
  if (extension == ".png") return Format::kPng;
  if (extension == ".svg") return Format::kSvg;
  return absl::InvalidArgumentError(absl::StrCat("cannot tell the picture format of \"", path,
                                                 "\": its name must end in .png or .svg"));
}

// A picture ready to render: its data files and the script that draws them.
// The script runs after the terminal is set, with the gnuplot string
// variable `dir` naming the directory of the data files.
struct Figure {
  int width = 1000;  // px
  int height = 700;
  std::vector<std::pair<std::string, std::string>> files;  // name, contents
  std::string script;

  // Adds a data file; returns the gnuplot expression of its path.
  std::string AddFile(std::string contents) {
    std::string name = absl::StrCat("data", files.size(), ".dat");
    std::string expression = absl::StrCat("dir.'/", name, "'");
    files.emplace_back(std::move(name), std::move(contents));
    return expression;
  }
};

// Where a panel's plot border lies, in pixels from the bottom left.
struct Box {
  double left, right, bottom, top;
};

// Room kept around a panel's border for tics, labels and the title, in px.
struct Pad {
  double left = 85, right = 25, bottom = 62, top = 40;
};

// The border of cell `index` (row-major, from the top left) of a rows x cols
// grid over `area`, with `pad` around each border.
Box GridCell(const Box& area, int rows, int cols, int index, const Pad& pad) {
  const double cell_width = (area.right - area.left) / cols;
  const double cell_height = (area.top - area.bottom) / rows;
  const int row = index / cols, col = index % cols;
  const double left = area.left + col * cell_width;
  const double top = area.top - row * cell_height;
  return {left + pad.left, left + cell_width - pad.right, top - cell_height + pad.bottom,
          top - pad.top};
}

// Starts a panel on `box`: every setting back to its default, then the
// border placed there.
std::string StartPanel(const Figure& figure, const Box& box) {
  return absl::StrFormat(
      "reset\n"
      "set lmargin at screen %.6f\nset rmargin at screen %.6f\n"
      "set bmargin at screen %.6f\nset tmargin at screen %.6f\n"
      "%s",
      box.left / figure.width, box.right / figure.width, box.bottom / figure.height,
      box.top / figure.height, kGrid);
}

// Starts a 3-D panel in `cell` (the whole cell: gnuplot keeps its own margins
// around a 3-D plot, and screen margins would distort it).
std::string Start3dPanel(const Figure& figure, const Box& cell) {
  return absl::StrFormat("reset\nset origin %.6f,%.6f\nset size %.6f,%.6f\n%s",
                         cell.left / figure.width, cell.bottom / figure.height,
                         (cell.right - cell.left) / figure.width,
                         (cell.top - cell.bottom) / figure.height, kGrid);
}

// A panel with nothing to show but `message`.
std::string EmptyPanel(absl::string_view title, absl::string_view message) {
  return absl::StrCat("set title ", Quote(title), "\nunset tics\nunset grid\n",
                      "set xrange [0:1]\nset yrange [0:1]\n", "set label 1 ", Quote(message),
                      " at graph 0.5,0.5 center\nplot NaN notitle\n");
}

struct LegendEntry {
  std::string title;  // markup
  std::string style;  // e.g. "with points pt 7 lc rgb '#1f77b4'"
};

// The width in px of a legend column that holds `entries`.
double LegendWidth(const std::vector<LegendEntry>& entries) {
  size_t longest = 0;
  for (const LegendEntry& entry : entries) longest = std::max(longest, entry.title.size());
  return std::clamp(60.0 + 7.5 * static_cast<double>(longest), 150.0, 380.0);
}

// A panel on `box` that draws only the legend of `entries`.
std::string LegendPanel(const Figure& figure, const Box& box,
                        const std::vector<LegendEntry>& entries) {
  std::string out = StartPanel(figure, box);
  absl::StrAppend(&out,
                  "unset border\nunset tics\nunset grid\nset xrange [0:1]\nset yrange [0:1]\n"
                  "set key inside center left Left reverse samplen 2.5 spacing 1.3\n"
                  "plot ");
  for (size_t i = 0; i < entries.size(); ++i) {
    absl::StrAppend(&out, i == 0 ? "" : ", \\\n  ", "NaN ", entries[i].style, " title ",
                    Quote(entries[i].title));
  }
  absl::StrAppend(&out, "\n");
  return out;
}

std::string PageTitle(absl::string_view markup) {
  return absl::StrCat("set multiplot title ", Quote(markup), " font ',14'\n");
}

// ---------------------------------------------------------------- running gnuplot

absl::Status ErrnoStatus(int error, absl::string_view what) {
  const std::string message = absl::StrCat(what, ": ", std::strerror(error));
  if (error == ENOENT) return absl::NotFoundError(message);
  if (error == EACCES || error == EPERM) return absl::PermissionDeniedError(message);
  return absl::UnavailableError(message);
}

std::optional<std::string> FindOnPath(absl::string_view program) {
  const char* path = std::getenv("PATH");
  for (absl::string_view dir : absl::StrSplit(path != nullptr ? path : "/usr/bin:/bin", ':')) {
    const std::string candidate = absl::StrCat(dir.empty() ? "." : dir, "/", program);
    struct stat info;
    if (::stat(candidate.c_str(), &info) == 0 && S_ISREG(info.st_mode) &&
        ::access(candidate.c_str(), X_OK) == 0) {
      return candidate;
    }
  }
  return std::nullopt;
}

// A private directory that removes itself with everything in it.
class TempDir {
 public:
  static absl::StatusOr<TempDir> Create() {
    std::error_code error;
    fs::path base = fs::temp_directory_path(error);
    if (error) base = "/tmp";
    std::string name = (base / "clpsweep-plot-XXXXXX").string();
    if (::mkdtemp(name.data()) == nullptr) {
      return ErrnoStatus(errno,
                         absl::StrCat("cannot create a temporary directory in ", base.string()));
    }
    return TempDir(std::move(name));
  }
  TempDir(TempDir&& other) noexcept : path_(std::move(other.path_)) { other.path_.clear(); }
  TempDir& operator=(TempDir&&) = delete;
  ~TempDir() {
    if (path_.empty()) return;
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  const std::string& path() const { return path_; }

 private:
  explicit TempDir(std::string path) : path_(std::move(path)) {}
  std::string path_;
};

absl::Status WriteFile(const std::string& path, absl::string_view contents) {
  FILE* file = std::fopen(path.c_str(), "wb");
  if (file == nullptr) return ErrnoStatus(errno, absl::StrCat("cannot write ", path));
  bool ok = std::fwrite(contents.data(), 1, contents.size(), file) == contents.size();
  const int error = errno;
  ok = std::fclose(file) == 0 && ok;
  if (!ok) return ErrnoStatus(error, absl::StrCat("cannot write ", path));
  return absl::OkStatus();
}

std::string ReadTail(const std::string& path, int lines) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream buffer;
  buffer << in.rdbuf();
  std::vector<std::string> all = absl::StrSplit(buffer.str(), '\n', absl::SkipWhitespace());
  if (static_cast<int>(all.size()) > lines) all.erase(all.begin(), all.end() - lines);
  return absl::StrJoin(all, "\n");
}

// Runs `gnuplot -d script` (no init files), its output into `log`.
absl::Status RunGnuplot(const std::string& gnuplot, const std::string& script,
                        const std::string& log) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0600);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  std::string arg0 = "gnuplot", arg1 = "-d", arg2 = script;
  char* argv[] = {arg0.data(), arg1.data(), arg2.data(), nullptr};
  pid_t pid = 0;
  const int spawned = ::posix_spawn(&pid, gnuplot.c_str(), &actions, nullptr, argv, environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) return ErrnoStatus(spawned, absl::StrCat("cannot run ", gnuplot));

  const auto deadline = std::chrono::steady_clock::now() + kGnuplotTimeout;
  auto pause = std::chrono::milliseconds(2);
  int status = 0;
  while (true) {
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) break;
    if (done < 0 && errno != EINTR) return ErrnoStatus(errno, "cannot wait for gnuplot");
    if (std::chrono::steady_clock::now() > deadline) {
      ::kill(pid, SIGKILL);
      while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
      }
      return absl::DeadlineExceededError(
          absl::StrCat("gnuplot ran past ", kGnuplotTimeout.count(), " s and was stopped"));
    }
    std::this_thread::sleep_for(pause);
    pause = std::min(pause * 2, std::chrono::milliseconds(50));
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return absl::OkStatus();
  const std::string reason = WIFEXITED(status) ? absl::StrCat("exit status ", WEXITSTATUS(status))
                                               : absl::StrCat("signal ", WTERMSIG(status));
  return absl::InternalError(absl::StrCat("gnuplot failed (", reason, "):\n", ReadTail(log, 8)));
}

// Puts the finished picture `from` where `to` names, as every --out is
// written (WriteFileAtomically: a regular file replaced whole, a FIFO or a
// device written into). On error `to` is untouched.
absl::Status MoveIntoPlace(const std::string& from, const std::string& to) {
  std::ifstream in(from, std::ios::binary);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  if (!in.good() && !in.eof()) return ErrnoStatus(errno, absl::StrCat("cannot read ", from));
  return WriteFileAtomically(to, bytes.str());
}

absl::Status Render(const Figure& figure, Format format, const std::string& out_path) {
  fs::path dir = fs::path(out_path).parent_path();
  if (dir.empty()) dir = ".";
  std::error_code error;
  if (!fs::is_directory(dir, error)) {
    return absl::NotFoundError(
        absl::StrCat("cannot write \"", out_path, "\": no directory ", dir.string()));
  }
  const std::optional<std::string> gnuplot = FindOnPath("gnuplot");
  if (!gnuplot) return CheckGnuplot();

  absl::StatusOr<TempDir> temp = TempDir::Create();
  if (!temp.ok()) return temp.status();
  for (const auto& [name, contents] : figure.files) {
    if (absl::Status s = WriteFile(absl::StrCat(temp->path(), "/", name), contents); !s.ok()) {
      return s;
    }
  }
  const std::string picture =
      absl::StrCat(temp->path(), "/picture", format == Format::kPng ? ".png" : ".svg");
  std::string script;
  if (format == Format::kPng) {
    absl::StrAppendFormat(&script,
                          "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) {\n"
                          "  set terminal pngcairo size %d,%d enhanced font 'Sans,11' "
                          "linewidth 1.2 background '#ffffff'\n"
                          "} else {\n"
                          "  set terminal png size %d,%d enhanced font 'Sans,11' "
                          "background '#ffffff'\n"
                          "}\n",
                          figure.width, figure.height, figure.width, figure.height);
  } else {
    absl::StrAppendFormat(&script,
                          "set terminal svg size %d,%d enhanced font 'Sans,12' linewidth 1.2 "
                          "background '#ffffff'\n",
                          figure.width, figure.height);
  }
  absl::StrAppend(&script, "set encoding utf8\nset output ", Quote(picture),
                  "\ndir = ", Quote(temp->path()), "\n", figure.script, "set output\n");
  const std::string script_path = absl::StrCat(temp->path(), "/plot.gp");
  if (absl::Status s = WriteFile(script_path, script); !s.ok()) return s;
  if (absl::Status s = RunGnuplot(*gnuplot, script_path, temp->path() + "/gnuplot.log"); !s.ok()) {
    return s;
  }
  const auto size = fs::file_size(picture, error);
  if (error || size == 0) {
    return absl::InternalError(absl::StrCat("gnuplot wrote no picture for \"", out_path,
                                            "\": ", ReadTail(temp->path() + "/gnuplot.log", 8)));
  }
  return MoveIntoPlace(picture, out_path);
}

// ---------------------------------------------------------------- data

// "x y" lines of the finite pairs; a blank line at each hole, which breaks a
// gnuplot curve there. Counts the pairs written into `*valid`.
std::string CurveData(const std::vector<double>& x, const std::vector<double>& y,
                      const std::vector<bool>& ok, int* valid) {
  std::string out;
  bool broken = true;
  *valid = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    if (ok[i] && std::isfinite(x[i]) && std::isfinite(y[i])) {
      absl::StrAppend(&out, Full(x[i]), " ", Full(y[i]), "\n");
      broken = false;
      ++*valid;
    } else if (!broken) {
      out += "\n";
      broken = true;
    }
  }
  return out;
}

absl::Status CheckSeries(const v1::Series& series, int index, absl::string_view what) {
  const size_t cells = static_cast<size_t>(series.x_size()) * std::max(1, series.y_size());
  if (static_cast<size_t>(series.values_size()) != cells ||
      series.done_size() != series.values_size()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: series %d has %d x and %d y values but %d values and %d done flags", what, index,
        series.x_size(), series.y_size(), series.values_size(), series.done_size()));
  }
  return absl::OkStatus();
}

std::string MetricLabel(absl::string_view metric, absl::string_view fallback) {
  if (metric.empty()) return std::string(fallback);
  if (metric == "dim_c") return "dim_C";
  if (metric == "dim_l") return "dim_L";
  return Escape(metric);
}

}  // namespace

absl::Status CheckGnuplot() {
  if (FindOnPath("gnuplot")) return absl::OkStatus();
  return absl::FailedPreconditionError(
      "gnuplot is not on PATH; install it (Debian/Ubuntu: apt-get install gnuplot-nox) to draw "
      "pictures");
}

// ---------------------------------------------------------------- Fig. 3

absl::Status PhasePlanes(const v1::PointCoordinates& at, const v1::PointResult& point,
                         const std::string& out_path) {
  absl::StatusOr<Format> format = FormatOf(out_path);
  if (!format.ok()) return format.status();
  const int joints = point.joints_size();
  bool any = false;
  for (int j = 0; j < joints; ++j) {
    const v1::JointResult& joint = point.joints(j);
    if (joint.phase_q_size() != joint.phase_qd_size()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("joint %d has %d phase_q but %d phase_qd samples", j + 1,
                          joint.phase_q_size(), joint.phase_qd_size()));
    }
    any = any || joint.phase_q_size() > 0;
  }
  if (!any) {
    return absl::FailedPreconditionError(
        absl::StrCat("point #", at.index(), " has no phase plane (status ",
                     v1::PointStatus_Name(point.status()), "); run it with ANALYSIS_PHASE_PLANE"));
  }

  Figure figure;
  const int cols = joints <= 3 ? joints : (joints == 4 ? 2 : 3);
  const int rows = (joints + cols - 1) / cols;
  const double title_px = 50;
  figure.width = std::max(1000, cols * 430 + 30);
  figure.height = static_cast<int>(rows * 400 + title_px);

  std::string title =
      absl::StrCat("Phase planes: ", RobotName(at.robot() > 0 ? at.robot() : joints));
  if (const std::string resolver = ResolverName(at.resolver()); !resolver.empty()) {
    absl::StrAppend(&title, ", ", resolver);
  }
  absl::StrAppend(&title, ", r = ", Short(at.r()), " m, ρ = ", Short(at.rho()),
                  " m, ω_0 = ", Short(at.w0()),
                  " rad/s, dim_L = ", point.has_dim_l() ? Short(point.dim_l()) : "n/a");
  if (!point.has_dim_l() && !point.dim_l_reason().empty()) {
    absl::StrAppend(&title, " (", Escape(point.dim_l_reason()), ")");
  }
  if (point.status() != v1::POINT_STATUS_OK) {
    absl::StrAppend(&title, " [", Escape(v1::PointStatus_Name(point.status())), "]");
  }
  figure.script = PageTitle(title);

  const Box area = {0, static_cast<double>(figure.width), 0, figure.height - title_px};
  for (int j = 0; j < joints; ++j) {
    const v1::JointResult& joint = point.joints(j);
    const int i = j + 1;
    absl::StrAppend(&figure.script, StartPanel(figure, GridCell(area, rows, cols, j, Pad())));
    const std::string panel_title =
        absl::StrCat("joint ", i, ": dim_C = ", joint.has_dim_c() ? Short(joint.dim_c()) : "n/a");
    const std::vector<double> q(joint.phase_q().begin(), joint.phase_q().end());
    const std::vector<double> qd(joint.phase_qd().begin(), joint.phase_qd().end());
    int valid = 0;
    std::string data = CurveData(q, qd, std::vector<bool>(q.size(), true), &valid);
    if (valid == 0) {
      absl::StrAppend(&figure.script, EmptyPanel(panel_title, "no phase plane"));
      continue;
    }
    const std::string file = figure.AddFile(std::move(data));
    absl::StrAppend(&figure.script, "set title ", Quote(panel_title), "\n",
                    absl::StrFormat("set xlabel 'q_%d (rad)'\nset ylabel 'q̇_%d (rad/s)'\n", i, i),
                    "set offsets graph 0.03, graph 0.03, graph 0.03, graph 0.03\n", "plot ", file,
                    " using 1:2 with lines lw 0.5 lc rgb '", Color(0), "' notitle\n");
  }
  absl::StrAppend(&figure.script, "unset multiplot\n");
  return Render(figure, *format, out_path);
}

// ---------------------------------------------------------------- Fig. 4

absl::Status Dimensions(const v1::Surface& dim_c, const v1::Surface& dim_l,
                        const std::string& out_path) {
  absl::StatusOr<Format> format = FormatOf(out_path);
  if (!format.ok()) return format.status();
  const v1::Surface* surfaces[] = {&dim_c, &dim_l};
  const char* names[] = {"dim_C", "dim_L"};
  for (int s = 0; s < 2; ++s) {
    for (int k = 0; k < surfaces[s]->series_size(); ++k) {
      const v1::Series& series = surfaces[s]->series(k);
      if (absl::Status status = CheckSeries(series, k, names[s]); !status.ok()) return status;
      if (series.y_size() > 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(names[s], " must be a surface over one axis (r), but it has y_axis \"",
                         surfaces[s]->y_axis(), "\""));
      }
    }
  }

  // One colour and legend entry per distinct series label, in both panels.
  std::map<std::string, size_t> color_of;
  std::vector<LegendEntry> legend;
  double x_min = std::numeric_limits<double>::infinity(), x_max = -x_min;
  for (const v1::Surface* surface : surfaces) {
    for (const v1::Series& series : surface->series()) {
      const std::string label = SeriesLabel(series);
      if (color_of.emplace(label, color_of.size()).second) {
        legend.push_back({label.empty() ? "all points" : label,
                          absl::StrCat("with linespoints pt 7 ps 0.7 lw 1.5 lc rgb '",
                                       Color(color_of[label]), "'")});
      }
      for (int i = 0; i < series.x_size(); ++i) {
        if (series.done(i) && std::isfinite(series.values(i))) {
          x_min = std::min(x_min, series.x(i));
          x_max = std::max(x_max, series.x(i));
        }
      }
    }
  }
  const bool show_legend =
      !legend.empty() && !(legend.size() == 1 && legend[0].title == "all points");

  Figure figure;
  const double title_px = 45;
  const double legend_px = show_legend ? LegendWidth(legend) : 0;
  figure.width = static_cast<int>(std::max(1000.0, 900 + legend_px));
  figure.height = 760;
  figure.script =
      PageTitle(absl::StrCat("Box-counting (dim_C) and Lyapunov (dim_L) dimensions against ",
                             dim_c.x_axis().empty() ? "r" : Escape(dim_c.x_axis())));
  const Box area = {0, figure.width - legend_px, 0, figure.height - title_px};
  const std::string x_label = AxisLabel(dim_c.x_axis().empty() ? "r" : dim_c.x_axis());
  // One x range for both panels, with room for the end markers.
  const double x_margin = x_min < x_max ? 0.03 * (x_max - x_min) : 0.5;
  const std::string ranges = x_min <= x_max ? absl::StrCat("set xrange [", Full(x_min - x_margin),
                                                           ":", Full(x_max + x_margin), "]\n")
                                            : std::string();
  const char* titles[] = {"Box-counting dimension (20) of the phase planes",
                          "Lyapunov dimension (19)"};
  for (int s = 0; s < 2; ++s) {
    const v1::Surface& surface = *surfaces[s];
    absl::StrAppend(&figure.script, StartPanel(figure, GridCell(area, 2, 1, s, Pad())));
    const std::string metric = MetricLabel(surface.metric(), names[s]);
    std::vector<std::string> curves;
    for (const v1::Series& series : surface.series()) {
      const std::vector<double> x(series.x().begin(), series.x().end());
      const std::vector<double> v(series.values().begin(), series.values().end());
      const std::vector<bool> done(series.done().begin(), series.done().end());
      int valid = 0;
      std::string data = CurveData(x, v, done, &valid);
      if (valid == 0) continue;
      curves.push_back(absl::StrCat(figure.AddFile(std::move(data)),
                                    " using 1:2 with linespoints pt 7 ps 0.7 lw 1.5 lc rgb '",
                                    Color(color_of[SeriesLabel(series)]), "' notitle"));
    }
    const std::string panel_title = absl::StrCat(titles[s], ", ", metric);
    if (curves.empty()) {
      absl::StrAppend(&figure.script, EmptyPanel(panel_title, "no data"));
      continue;
    }
    absl::StrAppend(&figure.script, "set title ", Quote(panel_title), "\nset xlabel ",
                    Quote(x_label), "\nset ylabel ",
                    Quote(absl::StrCat(metric, " (dimensionless)")), "\n", ranges,
                    "set offsets 0, 0, graph 0.08, graph 0.08\n", "plot ",
                    absl::StrJoin(curves, ", \\\n  "), "\n");
  }
  if (show_legend) {
    absl::StrAppend(
        &figure.script,
        LegendPanel(figure, {area.right + 10, figure.width - 5.0, 50, area.top - 40}, legend));
  }
  absl::StrAppend(&figure.script, "unset multiplot\n");
  return Render(figure, *format, out_path);
}

// ---------------------------------------------------------------- Figs. 5-8

absl::Status Bode(const std::vector<std::pair<v1::PointCoordinates, v1::PointResult>>& points,
                  int joints, const std::string& title, const std::string& out_path) {
  absl::StatusOr<Format> format = FormatOf(out_path);
  if (!format.ok()) return format.status();
  if (joints < 1) return absl::InvalidArgumentError(absl::StrCat("joints is ", joints));
  if (points.empty()) return absl::InvalidArgumentError("no points to draw");
  for (const auto& [at, result] : points) {
    for (int j = 0; j < result.joints_size(); ++j) {
      const v1::JointResult& joint = result.joints(j);
      if (joint.response_w_size() != joint.response_re_size() ||
          joint.response_w_size() != joint.response_im_size()) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "point #%d joint %d: %d response_w but %d response_re and %d response_im", at.index(),
            j + 1, joint.response_w_size(), joint.response_re_size(), joint.response_im_size()));
      }
    }
  }

  // What tells the points apart besides rho.
  std::set<double> rs, w0s;
  std::set<int> resolvers, robots;
  for (const auto& [at, result] : points) {
    rs.insert(at.r());
    w0s.insert(at.w0());
    resolvers.insert(at.resolver_index() * 16 + at.resolver());
    robots.insert(at.robot());
  }
  std::vector<std::string> labels;
  for (const auto& [at, result] : points) {
    std::string label = absl::StrCat("ρ = ", Short(at.rho()), " m");
    if (rs.size() > 1) absl::StrAppend(&label, ", r = ", Short(at.r()), " m");
    if (w0s.size() > 1) absl::StrAppend(&label, ", ω_0 = ", Short(at.w0()), " rad/s");
    if (resolvers.size() > 1) absl::StrAppend(&label, ", ", ResolverName(at.resolver()));
    if (robots.size() > 1) absl::StrAppend(&label, ", ", RobotName(at.robot()));
    labels.push_back(std::move(label));
  }

  Figure figure;
  const int cols = joints == 1 ? 1 : 2;
  const int rows = (joints + cols - 1) / cols;
  std::vector<bool> fitted(points.size(), false);
  std::vector<std::string> panels(joints);
  bool any = false;
  for (int j = 0; j < joints; ++j) {
    std::vector<std::string> curves, models;  // the lines go over all the dots
    for (size_t p = 0; p < points.size(); ++p) {
      const v1::PointResult& result = points[p].second;
      if (j >= result.joints_size()) continue;
      const v1::JointResult& joint = result.joints(j);
      std::string measured;
      double w_min = std::numeric_limits<double>::infinity(), w_max = 0;
      for (int b = 0; b < joint.response_w_size(); ++b) {
        const double w = joint.response_w(b);
        const double magnitude = std::hypot(joint.response_re(b), joint.response_im(b));
        if (!(w > 0) || !std::isfinite(w) || !(magnitude > 0) || !std::isfinite(magnitude)) {
          continue;
        }
        absl::StrAppend(&measured, Full(w), " ", Full(20 * std::log10(magnitude)), "\n");
        w_min = std::min(w_min, w);
        w_max = std::max(w_max, w);
      }
      if (measured.empty()) continue;
      curves.push_back(absl::StrCat(figure.AddFile(std::move(measured)),
                                    " using 1:2 with points pt 7 ps 0.45 lc rgb '", Color(p),
                                    "' notitle"));
      const v1::FractionalFit& fit = joint.fit();
      if (joint.has_fit() && std::isfinite(fit.k()) && fit.k() > 0 && std::isfinite(fit.a()) &&
          std::isfinite(fit.b()) && std::isfinite(fit.alpha())) {
        // (21) with (jw)^alpha = w^alpha e^{i alpha pi / 2}.
        std::string model;
        constexpr int kSamples = 400;
        for (int s = 0; s < kSamples; ++s) {
          const double w = w_min * std::pow(w_max / w_min, static_cast<double>(s) / (kSamples - 1));
          const std::complex<double> s_alpha =
              std::polar(std::pow(w, fit.alpha()), fit.alpha() * std::numbers::pi / 2);
          const double magnitude =
              fit.k() * std::abs(s_alpha + fit.a()) / std::abs(s_alpha + fit.b());
          if (magnitude > 0 && std::isfinite(magnitude)) {
            absl::StrAppend(&model, Full(w), " ", Full(20 * std::log10(magnitude)), "\n");
          }
        }
        if (!model.empty()) {
          fitted[p] = true;
          models.push_back(absl::StrCat(figure.AddFile(std::move(model)),
                                        " using 1:2 with lines lw 2 lc rgb '", Color(p),
                                        "' notitle"));
        }
      }
    }
    const std::string panel_title = absl::StrCat("joint ", j + 1);
    curves.insert(curves.end(), models.begin(), models.end());
    if (curves.empty()) {
      panels[j] = EmptyPanel(panel_title, "no frequency response");
      continue;
    }
    any = true;
    panels[j] =
        absl::StrCat("set title ", Quote(panel_title),
                     "\nset logscale x\nset format x '10^{%T}'\n"
                     "set mxtics 10\nset grid xtics mxtics ytics\n"
                     "set xlabel 'ω (rad/s)'\n",
                     absl::StrFormat("set ylabel '|G_%d| = |δq_%d/δx_{ref}| (dB)'\n", j + 1, j + 1),
                     "set offsets 0, 0, graph 0.05, graph 0.05\n", "plot ",
                     absl::StrJoin(curves, ", \\\n  "), "\n");
  }
  if (!any) {
    return absl::FailedPreconditionError(
        "none of the points has a frequency response for these joints; run the sweep with "
        "ANALYSIS_DOUBLET or ANALYSIS_NOISE");
  }

  std::vector<LegendEntry> legend;
  for (size_t p = 0; p < points.size(); ++p) {
    legend.push_back({labels[p], absl::StrCat("with points pt 7 ps 1 lc rgb '", Color(p), "'")});
    if (fitted[p]) {
      legend.push_back({absl::StrCat(labels[p], ", fit (21)"),
                        absl::StrCat("with lines lw 2 lc rgb '", Color(p), "'")});
    }
  }
  // The legend takes the grid's free cell, or a column of its own.
  const double title_px = 50;
  const bool free_cell = rows * cols > joints;
  const double legend_px = free_cell ? 0 : LegendWidth(legend);
  figure.width = static_cast<int>(cols * 540 + legend_px);
  figure.height = static_cast<int>(rows * 370 + title_px);
  figure.script = PageTitle(title.empty() ? std::string("Frequency response") : Escape(title));
  const Box area = {0, figure.width - legend_px, 0, figure.height - title_px};
  for (int j = 0; j < joints; ++j) {
    absl::StrAppend(&figure.script, StartPanel(figure, GridCell(area, rows, cols, j, Pad())),
                    panels[j]);
  }
  const Box legend_box = free_cell ? GridCell(area, rows, cols, joints, Pad())
                                   : Box{area.right + 10, figure.width - 5.0, 50, area.top - 30};
  absl::StrAppend(&figure.script, LegendPanel(figure, legend_box, legend), "unset multiplot\n");
  return Render(figure, *format, out_path);
}

// ---------------------------------------------------------------- Figs. 9-10

namespace {

// One axis after max-pooling: group k spans the cells [first[k], first[k+1]).
struct PooledAxis {
  std::vector<int> first;      // size groups + 1
  std::vector<double> center;  // per group
  std::vector<double> low, high;
};

// Groups the cells at coordinates `c` (ascending) into at most `limit`
// groups of equal count; a cell reaches halfway to its neighbours.
PooledAxis PoolAxis(const std::vector<double>& c, int limit) {
  const int n = static_cast<int>(c.size());
  std::vector<double> edges(n + 1);
  for (int i = 1; i < n; ++i) edges[i] = (c[i - 1] + c[i]) / 2;
  if (n == 1) {
    edges[0] = c[0] - 0.5;
    edges[1] = c[0] + 0.5;
  } else {
    edges[0] = c[0] - (c[1] - c[0]) / 2;
    edges[n] = c[n - 1] + (c[n - 1] - c[n - 2]) / 2;
  }
  const int group = std::max(1, (n + limit - 1) / std::max(1, limit));
  PooledAxis axis;
  for (int start = 0; start < n; start += group) {
    const int end = std::min(n, start + group);
    axis.first.push_back(start);
    axis.low.push_back(edges[start]);
    axis.high.push_back(edges[end]);
    axis.center.push_back((c[start] + c[end - 1]) / 2);
  }
  axis.first.push_back(n);
  return axis;
}

// A two-axis series as drawn: v[iy * x.size() + ix], NaN where nothing is
// drawn (holes, zeros), else no less than the bottom of the scale.
struct Sheet {
  std::vector<double> x, y, v;

  double At(size_t ix, size_t iy) const { return v[iy * x.size() + ix]; }

  // The maximum over the cells of the pooled cell (gx, gy), NaN if none.
  double Pooled(const PooledAxis& px, const PooledAxis& py, size_t gx, size_t gy) const {
    double best = kNaN;
    for (int iy = py.first[gy]; iy < py.first[gy + 1]; ++iy) {
      for (int ix = px.first[gx]; ix < px.first[gx + 1]; ++ix) {
        const double value = At(ix, iy);
        if (!(value <= best)) best = value;  // also when best is NaN
      }
    }
    return best;
  }
};

Sheet MakeSheet(const v1::Series& series, double low, bool transpose) {
  Sheet sheet;
  const size_t nx = series.x_size(), ny = series.y_size();
  sheet.x.assign(series.x().begin(), series.x().end());
  sheet.y.assign(series.y().begin(), series.y().end());
  sheet.v.resize(nx * ny);
  for (size_t iy = 0; iy < ny; ++iy) {
    for (size_t ix = 0; ix < nx; ++ix) {
      const size_t cell = iy * nx + ix;
      const double value = series.values(cell);
      const bool drawn = series.done(cell) && std::isfinite(value) && value > 0;
      sheet.v[transpose ? ix * ny + iy : cell] = drawn ? std::max(value, low) : kNaN;
    }
  }
  if (transpose) std::swap(sheet.x, sheet.y);
  return sheet;
}

}  // namespace

absl::Status SpectrumMap(const v1::Surface& spectrum, bool surface3d, const std::string& out_path) {
  absl::StatusOr<Format> format = FormatOf(out_path);
  if (!format.ok()) return format.status();
  if (spectrum.series_size() == 0) return absl::InvalidArgumentError("the surface has no series");
  double high = 0, smallest = std::numeric_limits<double>::infinity();
  for (int k = 0; k < spectrum.series_size(); ++k) {
    const v1::Series& series = spectrum.series(k);
    if (absl::Status s = CheckSeries(series, k, "spectrum"); !s.ok()) return s;
    for (int i = 0; i < series.values_size(); ++i) {
      const double v = series.values(i);
      if (series.done(i) && std::isfinite(v) && v > 0) {
        high = std::max(high, v);
        smallest = std::min(smallest, v);
      }
    }
  }
  // The scale, shared by every panel.
  double low = std::max(smallest, high * kSpectrumFloor);
  double top = high;
  if (high > 0 && low >= top) {
    low = top / 10;
    top = top * 10;
  }

  // The axes as given, unless a 3-D surface has w/w0 across: it is drawn
  // going back, the other axis across (reversed, so that its first values
  // are in front).
  const bool frequency_x = spectrum.x_axis() == "w_over_w0";
  const bool transpose = surface3d && frequency_x;
  std::string x_name = spectrum.x_axis().empty() ? "r" : spectrum.x_axis();
  std::string y_name = spectrum.y_axis().empty() ? "w_over_w0" : spectrum.y_axis();
  if (transpose) std::swap(x_name, y_name);

  const int n = spectrum.series_size();
  const int cols = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(n))));
  const int rows = (n + cols - 1) / cols;
  Figure figure;
  const double title_px = 50;
  figure.width = n == 1 ? 1000 : cols * 680;
  figure.height = static_cast<int>((n == 1 ? 650 : rows * 540) + title_px);
  figure.script = PageTitle(spectrum.metric().empty() || spectrum.metric() == "spectrum"
                                ? std::string("Spectrum |X| of the joint velocity")
                                : Escape(spectrum.metric()));
  const Box area = {0, static_cast<double>(figure.width), 0, figure.height - title_px};
  Pad heat_pad;
  heat_pad.right = 135;  // the colour box and its labels
  heat_pad.bottom = 68;  // outward tics
  const std::string scale = absl::StrCat(
      "set logscale cb\nset cbrange [", Full(low), ":", Full(top), "]\n",
      "set format cb '10^{%T}'\nset cblabel '|X| (rad/s)'\n",
      "set palette defined (0 '#440154', 1 '#3b528b', 2 '#21918c', 3 '#5ec962', 4 '#fde725')\n");

  for (int k = 0; k < n; ++k) {
    const v1::Series& series = spectrum.series(k);
    const std::string panel_title = SeriesLabel(series);
    if (series.y_size() == 0) {
      // One axis: |X| against w/w0 as a curve, holes and zeros as gaps.
      absl::StrAppend(&figure.script, StartPanel(figure, GridCell(area, rows, cols, k, Pad())));
      std::vector<bool> ok(series.x_size());
      std::vector<double> v(series.values().begin(), series.values().end());
      for (int i = 0; i < series.x_size(); ++i) {
        ok[i] = series.done(i) && v[i] > 0;
        v[i] = std::max(v[i], low);
      }
      int valid = 0;
      std::string data = CurveData({series.x().begin(), series.x().end()}, v, ok, &valid);
      if (valid == 0) {
        absl::StrAppend(&figure.script, EmptyPanel(panel_title, "no data"));
        continue;
      }
      absl::StrAppend(&figure.script, "set title ", Quote(panel_title), "\nset xlabel ",
                      Quote(AxisLabel(spectrum.x_axis().empty() ? "w_over_w0" : spectrum.x_axis())),
                      "\nset ylabel '|X| (rad/s)'\nset logscale y\nset format y '10^{%T}'\n",
                      "set yrange [", Full(low), ":", Full(top * 2), "]\n", "plot ",
                      figure.AddFile(std::move(data)), " using 1:2 with lines lw 1 lc rgb '",
                      Color(0), "' notitle\n");
      continue;
    }

    const Sheet sheet = MakeSheet(series, low, transpose);
    const Box cell = GridCell(area, rows, cols, k, surface3d ? Pad{0, 0, 0, 0} : heat_pad);
    absl::StrAppend(&figure.script,
                    surface3d ? Start3dPanel(figure, cell) : StartPanel(figure, cell));
    // A heat map keeps its cells at least 2 px wide; a surface keeps few
    // enough facets to be read.
    const int x_limit = surface3d ? 100 : static_cast<int>((cell.right - cell.left) / 2);
    const int y_limit = surface3d ? 160 : static_cast<int>((cell.top - cell.bottom) / 2);
    const PooledAxis px = PoolAxis(sheet.x, x_limit);
    const PooledAxis py = PoolAxis(sheet.y, y_limit);
    // Heat-map cells reach 0.6 px over their upper neighbours: anti-aliasing
    // would leave a hairline seam between exactly abutting boxes.
    const double x_overlap =
        0.6 * (px.high.back() - px.low.front()) / std::max(1.0, cell.right - cell.left);
    const double y_overlap =
        0.6 * (py.high.back() - py.low.front()) / std::max(1.0, cell.top - cell.bottom);
    std::string data;
    int valid = 0;
    for (size_t gx = 0; gx < px.center.size(); ++gx) {
      for (size_t gy = 0; gy < py.center.size(); ++gy) {
        const double v = sheet.Pooled(px, py, gx, gy);
        if (!std::isnan(v)) ++valid;
        if (surface3d) {
          // A grid of scans, one per x, NaN where a facet is left out.
          absl::StrAppend(&data, Full(px.center[gx]), " ", Full(py.center[gy]), " ", Full(v), "\n");
        } else if (!std::isnan(v)) {
          absl::StrAppend(&data, Full(px.center[gx]), " ", Full(py.center[gy]), " ",
                          Full(px.low[gx]), " ", Full(px.high[gx] + x_overlap), " ",
                          Full(py.low[gy]), " ", Full(py.high[gy] + y_overlap), " ", Full(v), "\n");
        }
      }
      if (surface3d) data += "\n";
    }
    if (valid == 0) {
      absl::StrAppend(&figure.script, EmptyPanel(panel_title, "no data"));
      continue;
    }
    const std::string file = figure.AddFile(std::move(data));
    absl::StrAppend(&figure.script, "set title ", Quote(panel_title), "\n", scale);
    if (surface3d) {
      const bool facets = px.center.size() > 1 && py.center.size() > 1;
      const double x_pad = facets ? 0 : 0.5;
      absl::StrAppend(&figure.script, "set xlabel ", Quote(AxisLabel(x_name)), " rotate parallel\n",
                      "set ylabel ", Quote(AxisLabel(y_name)), " rotate parallel\n",
                      "set zlabel '|X| (rad/s)' rotate parallel\n", "set logscale z\nset zrange [",
                      Full(low), ":", Full(top), "]\nset format z '10^{%T}'\n", "set xyplane at ",
                      Full(low), "\nset view 62, 60\nset pm3d depthorder\n",
                      // The colours repeat the labelled z axis.
                      "unset colorbox\n", "set xrange [", Full(px.center.back() + x_pad), ":",
                      Full(px.center.front() - x_pad), "]\n", "set yrange [",
                      Full(py.center.front()), ":", Full(py.center.back()), "]\n", "splot ", file,
                      facets ? " using 1:2:3 with pm3d notitle\n"
                             : " using 1:2:3:3 with lines lw 1.5 lc palette notitle\n");
    } else {
      absl::StrAppend(&figure.script, "set xlabel ", Quote(AxisLabel(x_name)), "\nset ylabel ",
                      Quote(AxisLabel(y_name)),
                      "\nunset grid\nset xtics out nomirror\nset ytics out nomirror\n",
                      "set xrange [", Full(px.low.front()), ":", Full(px.high.back()), "]\n",
                      "set yrange [", Full(py.low.front()), ":", Full(py.high.back()), "]\n",
                      "plot ", file,
                      " using 1:2:3:4:5:6:7 with boxxyerror fs solid 1.0 noborder lc palette "
                      "notitle\n");
    }
  }
  absl::StrAppend(&figure.script, "unset multiplot\n");
  return Render(figure, *format, out_path);
}

// ---------------------------------------------------------------- Tables

namespace {

std::optional<double> Param(const v1::FitRow& row, const std::string& name) {
  auto it = row.params().find(name);
  if (it == row.params().end() || !std::isfinite(it->second)) return std::nullopt;
  return it->second;
}

double ParamOr(const v1::FitRow& row, const std::string& name, double fallback) {
  return Param(row, name).value_or(fallback);
}

// The rows of `kind`, in table order.
std::vector<const v1::FitRow*> SortedRows(const std::vector<v1::FitRow>& rows,
                                          const std::string& kind) {
  std::vector<const v1::FitRow*> out;
  for (const v1::FitRow& row : rows) {
    if (row.kind() == kind) out.push_back(&row);
  }
  const auto key = [](const v1::FitRow* row) {
    return std::make_tuple(row->robot(), ParamOr(*row, "robot_index", 0),
                           ParamOr(*row, "resolver_index", 0), ParamOr(*row, "w0", 0), row->r(),
                           row->joint(), row->rho());
  };
  std::stable_sort(out.begin(), out.end(),
                   [&](const v1::FitRow* a, const v1::FitRow* b) { return key(a) < key(b); });
  return out;
}

// Whether the rows hold more than one value of the column.
bool Varies(const std::vector<const v1::FitRow*>& rows,
            const std::function<double(const v1::FitRow&)>& column) {
  std::set<double> values;
  for (const v1::FitRow* row : rows) values.insert(column(*row));
  return values.size() > 1;
}

struct Column {
  std::string header;
  std::function<std::string(const v1::FitRow&)> cell;
};

std::vector<std::string> ParamNames(const std::string& kind) {
  if (kind == "fractional") return {"a", "b", "k", "alpha"};
  return {"a", "b", "c", "d"};
}

std::string RhoCell(const v1::FitRow& row, const std::function<std::string(double)>& number) {
  return row.kind() == "dc_law" && row.rho() == 0 ? "all" : number(row.rho());
}

std::string CsvField(absl::string_view text) {
  if (text.find_first_of(",\"\n\r") == absl::string_view::npos) return std::string(text);
  std::string out = "\"";
  for (char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string MarkdownCell(absl::string_view text) {
  std::string out;
  for (char c : text) {
    if (c == '|') out += '\\';
    out += (c == '\n' || c == '\r') ? ' ' : c;
  }
  return out;
}

}  // namespace

std::string FitTableMarkdown(const std::vector<v1::FitRow>& rows, const std::string& kind) {
  if (kind != "fractional" && kind != "dc_law") return "";
  const std::vector<const v1::FitRow*> sorted = SortedRows(rows, kind);
  const auto number = [](double v) { return Short(v); };
  const auto param = [](const std::string& name) {
    return [name](const v1::FitRow& row) {
      const std::optional<double> v = Param(row, name);
      return v ? Short(*v) : std::string("n/a");
    };
  };

  // Robots that share a joint count are told apart by their index.
  std::map<int, std::set<double>> robot_indices;
  for (const v1::FitRow* row : sorted) {
    robot_indices[row->robot()].insert(ParamOr(*row, "robot_index", 0));
  }
  std::vector<Column> columns;
  columns.push_back({"robot", [&](const v1::FitRow& row) {
                       std::string robot = RobotName(row.robot());
                       if (robot_indices[row.robot()].size() > 1) {
                         absl::StrAppend(&robot, " #", ParamOr(row, "robot_index", 0));
                       }
                       return robot;
                     }});
  columns.push_back({"joint", [](const v1::FitRow& row) { return absl::StrCat(row.joint()); }});
  if (kind == "fractional" && Varies(sorted, [](const v1::FitRow& row) { return row.r(); })) {
    columns.push_back({"r (m)", [&](const v1::FitRow& row) { return number(row.r()); }});
  }
  if (Varies(sorted, [](const v1::FitRow& row) { return ParamOr(row, "resolver_index", 0); })) {
    columns.push_back({"resolver", [](const v1::FitRow& row) {
                         return absl::StrCat("#", ParamOr(row, "resolver_index", 0));
                       }});
  }
  if (Varies(sorted, [](const v1::FitRow& row) { return ParamOr(row, "w0", 0); })) {
    columns.push_back({"w0 (rad/s)", param("w0")});
  }
  columns.push_back({"rho (m)", [&](const v1::FitRow& row) { return RhoCell(row, number); }});
  for (const std::string& name : ParamNames(kind)) columns.push_back({name, param(name)});
  if (kind == "fractional") {
    columns.push_back({"rms (dB)", param("rms_db")});
  } else {
    columns.push_back({"points", param("points")});
  }
  if (std::any_of(sorted.begin(), sorted.end(),
                  [](const v1::FitRow* row) { return !row->error().empty(); })) {
    columns.push_back({"error", [](const v1::FitRow& row) { return MarkdownCell(row.error()); }});
  }

  std::vector<std::string> header, separator;
  for (const Column& column : columns) {
    header.push_back(column.header);
    separator.push_back("---");
  }
  std::string out = absl::StrCat("| ", absl::StrJoin(header, " | "), " |\n|",
                                 absl::StrJoin(separator, "|"), "|\n");
  for (const v1::FitRow* row : sorted) {
    std::vector<std::string> cells;
    for (const Column& column : columns) cells.push_back(column.cell(*row));
    absl::StrAppend(&out, "| ", absl::StrJoin(cells, " | "), " |\n");
  }
  return out;
}

std::string FitTableCsv(const std::vector<v1::FitRow>& rows, const std::string& kind) {
  if (kind != "fractional" && kind != "dc_law") return "";
  const std::vector<const v1::FitRow*> sorted = SortedRows(rows, kind);
  const auto number = [](double v) {
    return std::isfinite(v) ? absl::StrFormat("%.17g", v) : std::string();
  };
  const auto param = [&](const std::string& name) {
    return [name, number](const v1::FitRow& row) {
      const std::optional<double> v = Param(row, name);
      return v ? number(*v) : std::string();
    };
  };
  std::vector<Column> columns;
  columns.push_back({"robot", [](const v1::FitRow& row) { return absl::StrCat(row.robot()); }});
  columns.push_back({"joint", [](const v1::FitRow& row) { return absl::StrCat(row.joint()); }});
  if (kind == "fractional") {
    columns.push_back({"r", [&](const v1::FitRow& row) { return number(row.r()); }});
  }
  columns.push_back({"rho", [&](const v1::FitRow& row) { return RhoCell(row, number); }});
  for (const std::string& name : ParamNames(kind)) columns.push_back({name, param(name)});
  if (kind == "fractional") {
    columns.push_back({"rms_db", param("rms_db")});
  } else {
    columns.push_back({"rms_ln", param("rms_ln")});
    columns.push_back({"points", param("points")});
  }
  for (const char* name : {"robot_index", "resolver_index", "w0"}) {
    columns.push_back({name, param(name)});
  }
  if (kind == "fractional") columns.push_back({"index", param("index")});
  columns.push_back({"error", [](const v1::FitRow& row) { return CsvField(row.error()); }});

  std::vector<std::string> header;
  for (const Column& column : columns) header.push_back(column.header);
  std::string out = absl::StrCat(absl::StrJoin(header, ","), "\n");
  for (const v1::FitRow* row : sorted) {
    std::vector<std::string> cells;
    for (const Column& column : columns) cells.push_back(column.cell(*row));
    absl::StrAppend(&out, absl::StrJoin(cells, ","), "\n");
  }
  return out;
}

}  // namespace clpsweep::client::plot
