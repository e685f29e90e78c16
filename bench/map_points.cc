// clpsweep_map_points: the points a regime map (client/map.h) spends to
// locate a boundary over (r, rho), against the uniform grid that locates it
// as well.
//
// Both locate a crossing to within half an edge: the map stops when every
// triangle its boundary crosses is within the resolution along each axis
// (its edges' half extents <= resolution / 2), and a uniform grid of step
// h locates a crossing to h / 2. So the uniform grid that locates it as well
// has the step of the resolution: over r in [0.5, 2.45] and rho in
// [0.05, 0.5] m at 0.02 m, 99 x 24 = 2,376 points (the last step of each
// axis shorter).
//
// Parts:
//   synthetic  known boundaries shaped like the arms' (a line, a curve r_s(rho),
//              a wavy one, a circle, two boundaries): the map's points and the
//              ratio; no engine.
//   engine     the 3R arm through the engine itself (engine/batch.h, every
//              core), with the regime-map preset's settling transient (at
//              most --max-transient cycles, a stall of --stall cycles: the
//              engine's defaults) and a window of one cycle, no analyses (the
//              regime is the transient's): its regime split CHAOTIC against
//              the rest, the boundary r_s(rho). With --uniform the uniform
//              grid is run too, and the two boundaries are compared (each
//              one's crossings to the nearest of the other's; the grid's
//              again without those around a one-point feature, which the grid
//              does not resolve either).
//
// Usage: clpsweep_map_points [--part synthetic|engine|all] [--resolution 0.02]
//                            [--robot 3] [--max-transient 3000] [--stall 700]
//                            [--budget 3000] [--rho-step 0.15] [--ring 4]
//                            [--uniform] [--quick] [--cache FILE]
//   --quick  the engine part on a 0.1 m resolution with a 150-cycle transient
//   --cache  the engine's regimes by (r, rho) kept in FILE (read at the start,
//            written at the end): the engine is deterministic, so a second
//            run (another refinement rule, say) computes only the points the
//            first did not, and counts the same points as without the cache
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "client/map.h"
#include "engine/batch.h"
#include "engine/point.h"
#include "engine/settle.h"

namespace clpsweep {
namespace {

using client::BoundaryLine;
using client::LearnMap;
using client::MapOptions;
using client::MapPoint;
using client::MapResult;

constexpr double kPi = 3.14159265358979323846;
constexpr double kX0 = 0.5, kX1 = 2.45, kY0 = 0.05, kY1 = 0.5;

std::vector<double> Steps(double lo, double hi, double step) {
  std::vector<double> v;
  const int n = static_cast<int>(std::ceil((hi - lo) / step - 1e-9));
  for (int i = 0; i <= n; ++i) v.push_back(std::min(hi, lo + step * i));
  return v;
}

// The regime-map preset's coarse grid: r every 0.25 m to 2.25, then 2.45
// (r + rho stays inside the 3 m reach at rho = 0.5), rho every `rho_step`
// (0.15 m: 9 x 4).
double g_rho_step = 0.15;
double g_ring = 4;
MapOptions Options(double resolution, int64_t budget) {
  MapOptions o;
  std::vector<double> r = Steps(kX0, 2.25, 0.25);
  r.push_back(kX1);
  o.x = {"r", r, resolution};
  o.y = {"rho", Steps(kY0, kY1, g_rho_step), resolution};
  o.budget = budget;
  o.batch = 16;
  o.ring_factor = g_ring;
  return o;
}

int64_t UniformPoints(double resolution) {
  return static_cast<int64_t>(Steps(kX0, kX1, resolution).size() *
                              Steps(kY0, kY1, resolution).size());
}

struct Synthetic {
  const char* name;
  std::function<double(double, double)> regime;
};

void SyntheticPart(double resolution) {
  const Synthetic cases[] = {
      {"line r_s = 1.0 + 1.5 rho", [](double r, double rho) { return r < 1.0 + 1.5 * rho; }},
      {"curve r_s = 1.2 + 2 rho^2", [](double r, double rho) { return r < 1.2 + 2 * rho * rho; }},
      {"wavy r_s = 1.5 + 0.24 sin", [](double r, double rho) {
         return r < 1.5 + 0.24 * std::sin(2 * kPi * (rho - kY0) / 0.225);
       }},
      {"circle of 0.16 m", [](double r, double rho) { return std::hypot(r - 1.5, rho - 0.275) < 0.16; }},
      {"two boundaries", [](double r, double rho) {
         return r < 1.0 + 0.5 * rho ? 0.0 : r > 1.9 - 0.6 * rho ? 2.0 : 1.0;
       }},
  };
  const int64_t uniform = UniformPoints(resolution);
  std::printf("synthetic boundaries, resolution %.4g m (uniform grid: %lld points)\n", resolution,
              static_cast<long long>(uniform));
  std::printf("%-28s %8s %8s %8s %8s\n", "boundary", "points", "batches", "stop", "ratio");
  for (const Synthetic& s : cases) {
    client::MapEvaluator evaluate = [&](const std::vector<MapPoint>& at)
        -> absl::StatusOr<std::vector<std::optional<double>>> {
      std::vector<std::optional<double>> out;
      for (const MapPoint& p : at) out.push_back(s.regime(p.x, p.y));
      return out;
    };
    absl::StatusOr<MapResult> map = LearnMap(Options(resolution, 1000000), {}, evaluate);
    if (!map.ok()) {
      std::cerr << s.name << ": " << map.status() << "\n";
      std::exit(1);
    }
    std::printf("%-28s %8zu %8d %8s %8.1f\n", s.name, map->points.size(), map->batches,
                client::MapStopName(map->stop).c_str(),
                static_cast<double>(uniform) / map->points.size());
  }
}

struct EngineSettings {
  int robot = 3;
  // The preset's (and the engine's) settling transient.
  int max_transient = 3000;
  int stall = 700;
};

engine::PointSpec Spec(const EngineSettings& e, double r, double rho) {
  engine::PointSpec spec;
  spec.arm = engine::EqualArm(e.robot);
  spec.r = r;
  spec.rho = rho;
  spec.cycles = 1;
  spec.transient.max_cycles = e.max_transient;
  spec.transient.rule.stall_cycles = e.stall;
  spec.analyses.dimensions = false;
  spec.analyses.spectrum = false;
  spec.analyses.phase_plane = false;
  return spec;
}

// The engine's answers by (r, rho) (--cache), with the settings they were
// computed under.
struct Cache {
  std::string path, settings;
  std::map<std::pair<double, double>, std::optional<double>> values;
  int64_t hits = 0, computed = 0;
};
Cache g_cache;

std::string CacheSettings(const EngineSettings& e) {
  return absl::StrFormat("clpsweep_map_points regimes robot=%d max_transient=%d stall=%d", e.robot,
                         e.max_transient, e.stall);
}

void LoadCache(const EngineSettings& e) {
  g_cache.settings = CacheSettings(e);
  std::ifstream in(g_cache.path);
  if (!in) return;  // a new cache
  std::string line;
  if (!std::getline(in, line) || line != g_cache.settings) {
    std::cerr << g_cache.path << " holds regimes of other settings ('" << line << "', not '"
              << g_cache.settings << "')\n";
    std::exit(2);
  }
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    std::string r, rho, value;
    if (!(fields >> r >> rho >> value)) continue;
    const std::pair<double, double> at{std::strtod(r.c_str(), nullptr),
                                       std::strtod(rho.c_str(), nullptr)};
    g_cache.values[at] = value == "-" ? std::nullopt : std::optional<double>(std::stod(value));
  }
}

void SaveCache() {
  if (g_cache.path.empty()) return;
  const std::string tmp = g_cache.path + ".tmp";
  {
    std::ofstream out(tmp);
    out << g_cache.settings << "\n";
    for (const auto& [at, value] : g_cache.values) {
      out << absl::StrFormat("%a %a %s\n", at.first, at.second,
                             value ? absl::StrFormat("%g", *value) : std::string("-"));
    }
  }
  std::rename(tmp.c_str(), g_cache.path.c_str());
}

// CHAOTIC as 1, PERIODIC and UNSETTLED as 0, a point not OK as a hole.
std::vector<std::optional<double>> Chaotic(const EngineSettings& e,
                                           const std::vector<MapPoint>& at) {
  std::vector<engine::PointSpec> specs;
  std::vector<size_t> missing;
  std::vector<std::optional<double>> out(at.size());
  for (size_t i = 0; i < at.size(); ++i) {
    auto it = g_cache.values.find({at[i].x, at[i].y});
    if (!g_cache.path.empty() && it != g_cache.values.end()) {
      out[i] = it->second;
      ++g_cache.hits;
      continue;
    }
    missing.push_back(i);
    specs.push_back(Spec(e, at[i].x, at[i].y));
  }
  std::vector<engine::PointResult> results(specs.size());
  engine::RunBatch(specs, absl::MakeSpan(results), 0);
  for (size_t k = 0; k < missing.size(); ++k) {
    const engine::PointResult& result = results[k];
    std::optional<double> v;
    if (result.status == engine::PointStatus::kOk) {
      v = result.regime == engine::Regime::kChaotic ? 1.0 : 0.0;
    }
    out[missing[k]] = v;
    g_cache.values[{at[missing[k]].x, at[missing[k]].y}] = v;
    ++g_cache.computed;
  }
  if (!missing.empty()) SaveCache();  // a run stopped halfway keeps what it computed
  return out;
}

// A crossing of a uniform grid: the midpoint of neighbouring points (along r
// or along rho) of different classes. `speck`: one of the two is a point of
// one class alone among its neighbours (those along r and rho), a feature
// smaller than the grid's step that the grid sees by where its points fall,
// and does not resolve either.
struct GridCrossing {
  double x, y;
  bool speck;
};

std::vector<GridCrossing> GridCrossings(const std::vector<double>& rs,
                                        const std::vector<double>& rhos,
                                        const std::vector<std::optional<double>>& v) {
  const size_t nx = rs.size(), ny = rhos.size();
  auto cls = [&](size_t i, size_t j) {
    const std::optional<double>& x = v[j * nx + i];
    return x ? *x : -1.0;
  };
  auto alone = [&](size_t i, size_t j) {
    const double c = cls(i, j);
    return (i == 0 || cls(i - 1, j) != c) && (i + 1 == nx || cls(i + 1, j) != c) &&
           (j == 0 || cls(i, j - 1) != c) && (j + 1 == ny || cls(i, j + 1) != c);
  };
  std::vector<GridCrossing> out;
  for (size_t j = 0; j < ny; ++j) {
    for (size_t i = 0; i < nx; ++i) {
      if (i + 1 < nx && cls(i, j) != cls(i + 1, j)) {
        out.push_back({(rs[i] + rs[i + 1]) / 2, rhos[j], alone(i, j) || alone(i + 1, j)});
      }
      if (j + 1 < ny && cls(i, j) != cls(i, j + 1)) {
        out.push_back({rs[i], (rhos[j] + rhos[j + 1]) / 2, alone(i, j) || alone(i, j + 1)});
      }
    }
  }
  return out;
}

double Nearest(const std::vector<std::pair<double, double>>& set, double x, double y) {
  double best = INFINITY;
  for (const auto& [a, b] : set) best = std::min(best, std::hypot(a - x, b - y));
  return best;
}

void EnginePart(const EngineSettings& e, double resolution, int64_t budget, bool uniform) {
  std::printf("\n%dR arm through the engine: settling transient of at most %d cycles, stall %d, "
              "window 1 cycle, no analyses; CHAOTIC against the rest; resolution %.4g m; %u "
              "threads\n",
              e.robot, e.max_transient, e.stall, resolution, std::thread::hardware_concurrency());
  const auto start = std::chrono::steady_clock::now();
  int64_t points = 0;
  client::MapEvaluator evaluate = [&](const std::vector<MapPoint>& at)
      -> absl::StatusOr<std::vector<std::optional<double>>> {
    points += static_cast<int64_t>(at.size());
    return Chaotic(e, at);
  };
  absl::StatusOr<MapResult> map = LearnMap(Options(resolution, budget), {}, evaluate);
  if (!map.ok()) {
    std::cerr << map.status() << "\n";
    std::exit(1);
  }
  const double map_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const int64_t grid = UniformPoints(resolution);
  double max_dx = 0, max_dy = 0;
  size_t vertices = 0;
  std::vector<std::pair<double, double>> crossings;
  for (const BoundaryLine& line : map->boundary) {
    max_dx = std::max(max_dx, line.max_dx);
    max_dy = std::max(max_dy, line.max_dy);
    vertices += line.vertices.size();
    for (const auto& v : line.vertices) crossings.push_back({v.x, v.y});
  }
  std::printf("map: %lld points in %d batches (%.1f s), stopped at the %s; %zu boundary lines, "
              "%zu vertices, uncertainty <= %.4g m in r, %.4g m in rho\n",
              static_cast<long long>(points), map->batches, map_s,
              client::MapStopName(map->stop).c_str(), map->boundary.size(), vertices, max_dx,
              max_dy);
  std::printf("uniform grid of the same resolution: %lld points; ratio %.1f\n",
              static_cast<long long>(grid), static_cast<double>(grid) / points);
  if (!uniform) return;
  const std::vector<double> rs = Steps(kX0, kX1, resolution), rhos = Steps(kY0, kY1, resolution);
  std::vector<MapPoint> all;
  for (double rho : rhos) {
    for (double r : rs) all.push_back({r, rho, std::nullopt});
  }
  const auto grid_start = std::chrono::steady_clock::now();
  // In chunks, so that a --cache keeps what a run stopped halfway computed.
  std::vector<std::optional<double>> values;
  for (size_t i = 0; i < all.size(); i += 256) {
    const std::vector<MapPoint> chunk(all.begin() + i, all.begin() + std::min(all.size(), i + 256));
    for (const std::optional<double>& v : Chaotic(e, chunk)) values.push_back(v);
  }
  const double grid_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - grid_start).count();
  const std::vector<GridCrossing> grid_crossings = GridCrossings(rs, rhos, values);
  // Each crossing of one, to the nearest of the other's: where both see the
  // same boundary, within a few resolutions; a larger figure is a part of
  // the boundary one of them missed (an island smaller than the map's coarse
  // cells, or a crossing the grid's points straddle twice). The grid's
  // crossings around one-point features (specks) are counted apart.
  std::vector<std::pair<double, double>> grid_points;
  for (const GridCrossing& c : grid_crossings) grid_points.push_back({c.x, c.y});
  std::vector<double> to_map, to_map_resolved, to_grid;
  for (const GridCrossing& c : grid_crossings) {
    to_map.push_back(Nearest(crossings, c.x, c.y));
    if (!c.speck) to_map_resolved.push_back(to_map.back());
  }
  for (const auto& [x, y] : crossings) to_grid.push_back(Nearest(grid_points, x, y));
  auto summary = [&](std::vector<double> d, double within) {
    std::sort(d.begin(), d.end());
    size_t near = 0;
    for (double x : d) near += x <= within ? 1 : 0;
    return absl::StrFormat("%zu crossings, %.0f%% within %.3g m, median %.4g m, max %.4g m",
                           d.size(), d.empty() ? 0.0 : 100.0 * near / d.size(), within,
                           d.empty() ? 0.0 : d[d.size() / 2], d.empty() ? 0.0 : d.back());
  };
  std::printf("uniform grid run: %zu points (%.1f s); map time / grid time %.3f\n", all.size(),
              grid_s, map_s / grid_s);
  std::printf("  grid crossings to the map's: %s\n", summary(to_map, 2 * resolution).c_str());
  std::printf("    of which not at a one-point feature: %s\n",
              summary(to_map_resolved, 2 * resolution).c_str());
  std::printf("  map crossings to the grid's: %s\n", summary(to_grid, 2 * resolution).c_str());
}

double Number(const char* flag, const char* text) {
  double v = 0;
  if (!absl::SimpleAtod(text, &v)) {
    std::cerr << flag << ": not a number: " << text << "\n";
    std::exit(2);
  }
  return v;
}

}  // namespace
}  // namespace clpsweep

int main(int argc, char** argv) {
  using namespace clpsweep;
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // each line as it comes, into a log too
  std::string part = "all";
  double resolution = 0.02;
  int64_t budget = 3000;
  bool uniform = false;
  EngineSettings e;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto next = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::cerr << arg << " needs a value\n";
        std::exit(2);
      }
      return argv[++i];
    };
    if (arg == "--part") {
      part = next();
    } else if (arg == "--resolution") {
      resolution = Number("--resolution", next());
    } else if (arg == "--robot") {
      e.robot = static_cast<int>(Number("--robot", next()));
    } else if (arg == "--max-transient") {
      e.max_transient = static_cast<int>(Number("--max-transient", next()));
    } else if (arg == "--stall") {
      e.stall = static_cast<int>(Number("--stall", next()));
    } else if (arg == "--budget") {
      budget = static_cast<int64_t>(Number("--budget", next()));
    } else if (arg == "--rho-step") {
      g_rho_step = Number("--rho-step", next());
    } else if (arg == "--ring") {
      g_ring = Number("--ring", next());
    } else if (arg == "--cache") {
      g_cache.path = next();
    } else if (arg == "--uniform") {
      uniform = true;
    } else if (arg == "--quick") {
      resolution = 0.1;
      e.max_transient = 150;
      e.stall = 60;
    } else {
      std::cerr << "unknown flag " << arg << "\n";
      return 2;
    }
  }
  if (!(resolution > 0) || e.robot < 2 || e.max_transient < 1 || e.stall < 1 || budget < 54) {
    std::cerr << "bad flags: --resolution > 0, --robot >= 2, --max-transient and --stall >= 1, "
                 "--budget >= 54\n";
    return 2;
  }
  if (part != "synthetic" && part != "engine" && part != "all") {
    std::cerr << "--part is synthetic, engine or all\n";
    return 2;
  }
  if (part != "engine") SyntheticPart(resolution);
  if (!g_cache.path.empty()) LoadCache(e);
  if (part != "synthetic") EnginePart(e, resolution, budget, uniform);
  if (!g_cache.path.empty()) {
    std::printf("cache %s: %lld points read from it, %lld computed\n", g_cache.path.c_str(),
                static_cast<long long>(g_cache.hits), static_cast<long long>(g_cache.computed));
  }
  return 0;
}
