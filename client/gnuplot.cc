#include "client/gnuplot.h"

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
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "common/file.h"
#include "common/number.h"

extern char** environ;

namespace clpsweep::client::gnuplot {
namespace {

namespace fs = std::filesystem;

constexpr auto kGnuplotTimeout = std::chrono::seconds(120);

// ---------------------------------------------------------------- running gnuplot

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
      return ErrnoError(errno,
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
  if (file == nullptr) return ErrnoError(errno, absl::StrCat("cannot write ", path));
  bool ok = std::fwrite(contents.data(), 1, contents.size(), file) == contents.size();
  const int error = errno;
  ok = std::fclose(file) == 0 && ok;
  if (!ok) return ErrnoError(error, absl::StrCat("cannot write ", path));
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
  if (spawned != 0) return ErrnoError(spawned, absl::StrCat("cannot run ", gnuplot));

  const auto deadline = std::chrono::steady_clock::now() + kGnuplotTimeout;
  auto pause = std::chrono::milliseconds(2);
  int status = 0;
  while (true) {
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) break;
    if (done < 0 && errno != EINTR) return ErrnoError(errno, "cannot wait for gnuplot");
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
  absl::StatusOr<std::string> bytes = ReadFile(from);
  if (!bytes.ok()) return bytes.status();
  return WriteFileAtomically(to, *bytes);
}

}  // namespace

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
std::string Full(double v) { return std::isfinite(v) ? RoundTrip(v) : "NaN"; }

std::string RobotName(int joints) { return absl::StrCat(joints, "R"); }

std::string ResolverLabel(v1::Resolver resolver) {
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
  if (axis == "dls_lambda") return "DLS λ (m)";
  if (axis == "gp_gain") return "GP k_0 (dimensionless)";
  if (axis == "link_scale") return "link scale (dimensionless)";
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

absl::StatusOr<Format> FormatOf(const std::string& path) {
  const std::string extension = absl::AsciiStrToLower(fs::path(path).extension().string());
  if (extension == ".png") return Format::kPng;
  if (extension == ".svg") return Format::kSvg;
  return absl::InvalidArgumentError(absl::StrCat("cannot tell the picture format of \"", path,
                                                 "\": its name must end in .png or .svg"));
}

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

// The width in px of a legend column that holds `entries`.
double LegendWidth(const std::vector<LegendEntry>& entries) {
  size_t longest = 0;
  for (const LegendEntry& entry : entries) longest = std::max(longest, entry.title.size());
  return std::clamp(60.0 + 9.0 * static_cast<double>(longest), 150.0, 420.0);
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

std::string CaptionLabel(const Figure& figure, absl::string_view markup) {
  if (markup.empty()) return "";
  return absl::StrFormat("set label 99 %s at screen %.6f, screen %.6f left font ',10' front\n",
                         Quote(markup), 10.0 / figure.width, 10.0 / figure.height);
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

absl::Status CheckGnuplot() {
  if (FindOnPath("gnuplot")) return absl::OkStatus();
  return absl::FailedPreconditionError(
      "gnuplot is not on PATH; install it (Debian/Ubuntu: apt-get install gnuplot-nox) to draw "
      "pictures");
}

const v1::Series* TwinSeries(const v1::Surface& surface, const v1::Series& of) {
  const std::string label = SeriesLabel(of);
  for (const v1::Series& series : surface.series()) {
    if (SeriesLabel(series) == label && series.x_size() == of.x_size() &&
        std::equal(series.x().begin(), series.x().end(), of.x().begin())) {
      return &series;
    }
  }
  return nullptr;
}

int RegimePointType(const v1::Series* regime, int i) {
  if (regime == nullptr || !regime->done(i)) return 7;
  const double v = regime->values(i);
  return v == 0 ? 7 : v == 2 ? 5 : 6;
}

}  // namespace clpsweep::client::gnuplot
