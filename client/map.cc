#include "client/map.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace clpsweep::client {
namespace {

// Lattice units per coarse cell along each axis: 2^20 leaves 40 bisections
// (20 halvings of a cell each way) before a midpoint stops being a lattice
// point, far below any resolution a sweep asks for.
constexpr int64_t kCell = int64_t{1} << 20;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// The longest chain of neighbours one split may refine first. A mesh made
// by bisection from a coarse grid has chains of a few triangles; the bound
// only guards against a mesh this code did not make.
constexpr size_t kMaxChain = 64;

using Lattice = std::pair<int64_t, int64_t>;  // (u, v)

double Coord(const std::vector<double>& values, int64_t u) {
  const int64_t i = u / kCell, f = u % kCell;
  if (f == 0) return values[i];
  return values[i] + (values[i + 1] - values[i]) * (static_cast<double>(f) / kCell);
}

// The lattice coordinate of x along an axis, if x is one (within a relative
// 1e-9 of the axis's span or of |x|).
std::optional<int64_t> LatticeOf(const std::vector<double>& values, double x) {
  if (!std::isfinite(x)) return std::nullopt;
  const double tol = 1e-9 * std::max(std::abs(x), values.back() - values.front());
  if (x < values.front() - tol || x > values.back() + tol) return std::nullopt;
  int64_t i = std::upper_bound(values.begin(), values.end(), x) - values.begin() - 1;
  i = std::clamp<int64_t>(i, 0, static_cast<int64_t>(values.size()) - 2);
  const double f = (x - values[i]) / (values[i + 1] - values[i]) * kCell;
  const int64_t u = i * kCell + std::llround(std::clamp(f, 0.0, static_cast<double>(kCell)));
  if (std::abs(Coord(values, u) - x) > tol) return std::nullopt;
  return u;
}

bool SameClass(double a, double b) { return (std::isnan(a) && std::isnan(b)) || a == b; }
// NaN (a hole) last.
bool ClassLess(double a, double b) {
  if (std::isnan(a)) return false;
  if (std::isnan(b)) return true;
  return a < b;
}

struct Vertex {
  Lattice at;
  double x = 0, y = 0;
  std::optional<double> value;
  bool evaluated = false;  // has its value (or is a known hole); else pending or missing
  bool added = false;      // evaluated by this call
};

// A right triangle in lattice coordinates: the right angle at `apex`, the
// longest edge (b, c).
struct Triangle {
  int apex = 0, b = 0, c = 0;
  bool alive = true;
};

using Edge = std::pair<int, int>;  // vertex ids, smaller first
Edge MakeEdge(int p, int q) { return p < q ? Edge{p, q} : Edge{q, p}; }

class Mesh {
 public:
  explicit Mesh(const MapOptions& options) : o_(options) {}

  const std::vector<Vertex>& vertices() const { return vertices_; }
  std::vector<Vertex>& vertices() { return vertices_; }
  const std::vector<Triangle>& triangles() const { return triangles_; }

  std::optional<int> Find(Lattice at) const {
    auto it = ids_.find(at);
    if (it == ids_.end()) return std::nullopt;
    return it->second;
  }
  int VertexAt(Lattice at) {
    if (std::optional<int> id = Find(at)) return *id;
    Vertex v;
    v.at = at;
    v.x = Coord(o_.x.values, at.first);
    v.y = Coord(o_.y.values, at.second);
    vertices_.push_back(v);
    ids_[at] = static_cast<int>(vertices_.size()) - 1;
    return static_cast<int>(vertices_.size()) - 1;
  }

  void AddTriangle(int apex, int b, int c) {
    triangles_.push_back({apex, b, c, true});
    const int t = static_cast<int>(triangles_.size()) - 1;
    for (Edge e : {MakeEdge(apex, b), MakeEdge(b, c), MakeEdge(c, apex)}) edges_[e].push_back(t);
  }

  // The coarse grid: each cell split along its diagonal (0,0)-(1,1), so the
  // two triangles of a cell share their longest edge.
  void Coarse() {
    const int64_t nx = static_cast<int64_t>(o_.x.values.size());
    const int64_t ny = static_cast<int64_t>(o_.y.values.size());
    for (int64_t j = 0; j < ny; ++j) {
      for (int64_t i = 0; i < nx; ++i) VertexAt({i * kCell, j * kCell});
    }
    for (int64_t j = 0; j + 1 < ny; ++j) {
      for (int64_t i = 0; i + 1 < nx; ++i) {
        const int p00 = *Find({i * kCell, j * kCell});
        const int p10 = *Find({(i + 1) * kCell, j * kCell});
        const int p01 = *Find({i * kCell, (j + 1) * kCell});
        const int p11 = *Find({(i + 1) * kCell, (j + 1) * kCell});
        AddTriangle(p10, p00, p11);
        AddTriangle(p01, p11, p00);
      }
    }
  }

  // The live triangle across edge e from t, or -1.
  int Across(int t, Edge e) const {
    auto it = edges_.find(e);
    if (it == edges_.end()) return -1;
    for (int other : it->second) {
      if (other != t) return other;
    }
    return -1;
  }
  Edge Hyp(int t) const { return MakeEdge(triangles_[t].b, triangles_[t].c); }

  // The midpoint of t's longest edge, when it is a lattice point.
  std::optional<Lattice> Midpoint(int t) const {
    const Lattice& b = vertices_[triangles_[t].b].at;
    const Lattice& c = vertices_[triangles_[t].c].at;
    if ((b.first + c.first) % 2 != 0 || (b.second + c.second) % 2 != 0) return std::nullopt;
    return Lattice{(b.first + c.first) / 2, (b.second + c.second) / 2};
  }

  // The triangles to split, last first, so that t splits with no hanging
  // vertex: t, the one across its longest edge when that edge is not also
  // the neighbour's longest, and so on. Empty when a midpoint is off the
  // lattice.
  std::vector<int> Chain(int t) const {
    std::vector<int> chain = {t};
    while (chain.size() <= kMaxChain) {
      const int cur = chain.back();
      if (!Midpoint(cur)) return {};
      const int n = Across(cur, Hyp(cur));
      if (n < 0 || Hyp(n) == Hyp(cur)) return chain;
      chain.push_back(n);
    }
    return {};
  }

  // Splits the chain (from Chain), creating its midpoints.
  void Refine(const std::vector<int>& chain) {
    for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
      const int t = *it;
      const int m = VertexAt(*Midpoint(t));
      const int n = Across(t, Hyp(t));
      Bisect(t, m);
      if (n >= 0) Bisect(n, m);
    }
  }

  // The largest extent, in resolutions, of t's edges between corners
  // that `differ`.
  template <typename Differ>
  double CrossedSizeOf(int t, const Differ& differ) const {
    const Triangle& tri = triangles_[t];
    double size = 0;
    const std::pair<int, int> edges[] = {{tri.apex, tri.b}, {tri.b, tri.c}, {tri.c, tri.apex}};
    for (const auto& [p, q] : edges) {
      if (!differ(p, q)) continue;
      const Vertex& a = vertices_[p];
      const Vertex& b = vertices_[q];
      size = std::max({size, std::abs(a.x - b.x) / o_.x.resolution,
                       std::abs(a.y - b.y) / o_.y.resolution});
    }
    return size;
  }

  double SizeOf(int t) const {
    const Triangle& tri = triangles_[t];
    const Vertex& a = vertices_[tri.apex];
    const Vertex& b = vertices_[tri.b];
    const Vertex& c = vertices_[tri.c];
    const double ex = std::max({a.x, b.x, c.x}) - std::min({a.x, b.x, c.x});
    const double ey = std::max({a.y, b.y, c.y}) - std::min({a.y, b.y, c.y});
    return std::max(ex / o_.x.resolution, ey / o_.y.resolution);
  }

 private:
  void Bisect(int t, int m) {
    Triangle tri = triangles_[t];
    triangles_[t].alive = false;
    for (Edge e : {MakeEdge(tri.apex, tri.b), MakeEdge(tri.b, tri.c), MakeEdge(tri.c, tri.apex)}) {
      std::vector<int>& list = edges_[e];
      list.erase(std::remove(list.begin(), list.end(), t), list.end());
    }
    AddTriangle(m, tri.apex, tri.b);
    AddTriangle(m, tri.c, tri.apex);
  }

  const MapOptions& o_;
  std::vector<Vertex> vertices_;
  std::map<Lattice, int> ids_;
  std::vector<Triangle> triangles_;
  std::map<Edge, std::vector<int>> edges_;
};

// The class of a vertex for the boundary: the regime, or below/above the
// level; NaN for a hole. nullopt: a numeric map without a level has none.
std::optional<double> ClassOf(const MapOptions& o, const Vertex& v) {
  if (!v.evaluated || !v.value) return kNaN;
  if (o.metric == MapMetric::kRegime) return *v.value;
  if (!o.level) return std::nullopt;
  return *v.value >= *o.level ? 1.0 : 0.0;
}

bool Evaluated(const Mesh& mesh, int t) {
  const Triangle& tri = mesh.triangles()[t];
  const auto& v = mesh.vertices();
  return v[tri.apex].evaluated && v[tri.b].evaluated && v[tri.c].evaluated;
}

bool Disagrees(const MapOptions& o, const Mesh& mesh, int t) {
  const Triangle& tri = mesh.triangles()[t];
  const auto& v = mesh.vertices();
  const std::optional<double> a = ClassOf(o, v[tri.apex]), b = ClassOf(o, v[tri.b]),
                              c = ClassOf(o, v[tri.c]);
  if (!a) return false;
  return !SameClass(*a, *b) || !SameClass(*b, *c);
}

// python-adaptive's deviation loss in the map's unit square.
double NumericLoss(const MapOptions& o, const Mesh& mesh, int t, double range) {
  const Triangle& tri = mesh.triangles()[t];
  const auto& vs = mesh.vertices();
  const double sx = o.x.values.back() - o.x.values.front();
  const double sy = o.y.values.back() - o.y.values.front();
  const int corner[3] = {tri.apex, tri.b, tri.c};
  double u[3], w[3];
  for (int i = 0; i < 3; ++i) {
    u[i] = (vs[corner[i]].x - o.x.values.front()) / sx;
    w[i] = (vs[corner[i]].y - o.y.values.front()) / sy;
  }
  const double det = (u[1] - u[0]) * (w[2] - w[0]) - (u[2] - u[0]) * (w[1] - w[0]);
  const double area = 0.5 * std::abs(det);
  double loss = 0.3 * area;
  for (int i = 0; i < 3; ++i) {
    if (!vs[corner[i]].value) return loss;
  }
  if (det == 0) return loss;
  double dev = 0;
  for (int i = 0; i < 3; ++i) {
    const int p = corner[i], q = corner[(i + 1) % 3];
    const int n = mesh.Across(t, MakeEdge(p, q));
    if (n < 0) continue;
    const Triangle& nt = mesh.triangles()[n];
    int opposite = nt.apex;
    for (int k : {nt.apex, nt.b, nt.c}) {
      if (k != p && k != q) opposite = k;
    }
    const Vertex& ov = vs[opposite];
    if (!ov.evaluated || !ov.value) continue;
    const double pu = (ov.x - o.x.values.front()) / sx, pw = (ov.y - o.y.values.front()) / sy;
    // Barycentric coordinates of the neighbour's far corner (extrapolated).
    const double l1 = ((pu - u[0]) * (w[2] - w[0]) - (u[2] - u[0]) * (pw - w[0])) / det;
    const double l2 = ((u[1] - u[0]) * (pw - w[0]) - (pu - u[0]) * (w[1] - w[0])) / det;
    const double l0 = 1 - l1 - l2;
    const double linear =
        l0 * *vs[corner[0]].value + l1 * *vs[corner[1]].value + l2 * *vs[corner[2]].value;
    dev = std::max(dev, std::abs(*ov.value - linear) / range);
  }
  return loss + dev * std::sqrt(area);
}

// The triangles worth splitting with their losses, largest first, ties
// broken by the midpoint's lattice coordinates so that the order depends on
// the points alone (a resumed map chooses as the map it continues would).
std::vector<std::pair<double, int>> Candidates(const MapOptions& o, const Mesh& mesh) {
  const auto& tris = mesh.triangles();
  std::vector<std::pair<double, int>> out;
  std::vector<char> taken(tris.size(), 0);
  auto add = [&](int t, double loss) {
    if (taken[t]) return;
    taken[t] = 1;
    out.push_back({loss, t});
  };
  if (o.metric == MapMetric::kRegime || o.level) {
    std::vector<int> boundary;
    for (int t = 0; t < static_cast<int>(tris.size()); ++t) {
      if (tris[t].alive && Evaluated(mesh, t) && Disagrees(o, mesh, t)) boundary.push_back(t);
    }
    // A boundary triangle is split while an edge the boundary crosses is
    // longer than the resolution: that edge's half extents are the
    // uncertainty of the boundary's vertex on it. An edge whose ends agree
    // locates nothing, so a triangle whose crossed edges are short enough
    // is left as it is, however long its third edge (the larger first).
    for (int t : boundary) {
      if (mesh.CrossedSizeOf(t, [&](int p, int q) {
            return !SameClass(*ClassOf(o, mesh.vertices()[p]), *ClassOf(o, mesh.vertices()[q]));
          }) > 1 + 1e-9) {
        add(t, mesh.SizeOf(t));
      }
    }
    for (int t : boundary) {
      const Triangle& tri = tris[t];
      for (Edge e : {MakeEdge(tri.apex, tri.b), MakeEdge(tri.b, tri.c), MakeEdge(tri.c, tri.apex)}) {
        const int n = mesh.Across(t, e);
        if (n < 0 || !Evaluated(mesh, n) || Disagrees(o, mesh, n)) continue;
        const double size = mesh.SizeOf(n);
        if (size > o.ring_factor * (1 + 1e-9)) add(n, size / o.ring_factor);
      }
    }
  } else {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const Vertex& v : mesh.vertices()) {
      if (v.evaluated && v.value) lo = std::min(lo, *v.value), hi = std::max(hi, *v.value);
    }
    const double range = hi > lo ? hi - lo : 1;
    for (int t = 0; t < static_cast<int>(tris.size()); ++t) {
      if (!tris[t].alive || !Evaluated(mesh, t) || mesh.SizeOf(t) <= 1 + 1e-9) continue;
      add(t, NumericLoss(o, mesh, t, range));
    }
  }
  std::vector<std::pair<double, Lattice>> keys(tris.size());
  for (const auto& [loss, t] : out) keys[t] = {loss, mesh.Midpoint(t).value_or(Lattice{-1, -1})};
  std::sort(out.begin(), out.end(), [&](const auto& a, const auto& b) {
    if (a.first != b.first) return a.first > b.first;
    return keys[a.second].second < keys[b.second].second;
  });
  return out;
}

// Splits every triangle whose midpoint is a point already known, as the
// map that made those points split them.
void Replay(Mesh& mesh) {
  bool changed = true;
  while (changed) {
    changed = false;
    for (int t = 0; t < static_cast<int>(mesh.triangles().size()); ++t) {
      if (!mesh.triangles()[t].alive) continue;
      const std::optional<Lattice> m = mesh.Midpoint(t);
      if (!m || !mesh.Find(*m)) continue;
      const std::vector<int> chain = mesh.Chain(t);
      if (chain.empty()) continue;
      bool known = true;
      for (int c : chain) known = known && mesh.Find(*mesh.Midpoint(c)).has_value();
      if (!known) continue;
      mesh.Refine(chain);
      changed = true;
    }
  }
}

// ---------------------------------------------------------------- boundary

// A crossing's identity: an edge by its ends' lattice coordinates, or a
// triangle's centroid (a junction of three classes) by its corners'.
using NodeKey = std::tuple<int, Lattice, Lattice>;

std::vector<BoundaryLine> TraceBoundary(const MapOptions& o, const Mesh& mesh) {
  const auto& vs = mesh.vertices();
  const auto& tris = mesh.triangles();
  using ClassPair = std::pair<double, double>;
  auto pair_less = [](const ClassPair& a, const ClassPair& b) {
    if (!SameClass(a.first, b.first)) return ClassLess(a.first, b.first);
    if (!SameClass(a.second, b.second)) return ClassLess(a.second, b.second);
    return false;
  };
  std::map<NodeKey, BoundaryVertex> nodes;
  std::map<ClassPair, std::vector<std::pair<NodeKey, NodeKey>>, decltype(pair_less)> segments(
      pair_less);

  auto edge_node = [&](int p, int q) -> NodeKey {
    Lattice a = vs[p].at, b = vs[q].at;
    if (b < a) std::swap(a, b), std::swap(p, q);
    const NodeKey key{0, a, b};
    if (nodes.count(key) == 0) {
      const Vertex& vp = vs[p];
      const Vertex& vq = vs[q];
      double s = 0.5;
      if (o.metric == MapMetric::kNumeric && vp.value && vq.value && *vq.value != *vp.value) {
        s = std::clamp((*o.level - *vp.value) / (*vq.value - *vp.value), 0.0, 1.0);
      }
      nodes[key] = {vp.x + s * (vq.x - vp.x), vp.y + s * (vq.y - vp.y),
                    0.5 * std::abs(vq.x - vp.x), 0.5 * std::abs(vq.y - vp.y)};
    }
    return key;
  };

  for (int t = 0; t < static_cast<int>(tris.size()); ++t) {
    if (!tris[t].alive || !Evaluated(mesh, t)) continue;
    const int corner[3] = {tris[t].apex, tris[t].b, tris[t].c};
    double cls[3];
    bool has_classes = true;
    for (int i = 0; i < 3; ++i) {
      const std::optional<double> c = ClassOf(o, vs[corner[i]]);
      if (!c) has_classes = false;
      cls[i] = c.value_or(0);
    }
    if (!has_classes) continue;
    std::vector<std::pair<NodeKey, ClassPair>> crossings;
    for (int i = 0; i < 3; ++i) {
      const int j = (i + 1) % 3;
      if (SameClass(cls[i], cls[j])) continue;
      ClassPair pair = ClassLess(cls[i], cls[j]) ? ClassPair{cls[i], cls[j]}
                                                 : ClassPair{cls[j], cls[i]};
      crossings.push_back({edge_node(corner[i], corner[j]), pair});
    }
    if (crossings.size() == 2) {
      segments[crossings[0].second].push_back({crossings[0].first, crossings[1].first});
    } else if (crossings.size() == 3) {
      std::array<Lattice, 3> at = {vs[corner[0]].at, vs[corner[1]].at, vs[corner[2]].at};
      std::sort(at.begin(), at.end());
      const NodeKey junction{1, at[0], at[2]};
      const auto [x0, x1] = std::minmax({vs[corner[0]].x, vs[corner[1]].x, vs[corner[2]].x});
      const auto [y0, y1] = std::minmax({vs[corner[0]].y, vs[corner[1]].y, vs[corner[2]].y});
      nodes[junction] = {(vs[corner[0]].x + vs[corner[1]].x + vs[corner[2]].x) / 3,
                         (vs[corner[0]].y + vs[corner[1]].y + vs[corner[2]].y) / 3,
                         0.5 * (x1 - x0), 0.5 * (y1 - y0)};
      for (const auto& [node, pair] : crossings) segments[pair].push_back({node, junction});
    }
  }

  std::vector<BoundaryLine> lines;
  for (const auto& [pair, segs] : segments) {
    std::map<NodeKey, std::vector<int>> at;
    for (int s = 0; s < static_cast<int>(segs.size()); ++s) {
      at[segs[s].first].push_back(s);
      at[segs[s].second].push_back(s);
    }
    std::vector<char> used(segs.size(), 0);
    auto walk = [&](const NodeKey& start) {
      BoundaryLine line;
      line.a = pair.first;
      line.b = pair.second;
      NodeKey cur = start;
      std::vector<NodeKey> path = {cur};
      for (;;) {
        int next = -1;
        for (int s : at[cur]) {
          if (!used[s]) {
            next = s;
            break;
          }
        }
        if (next < 0) break;
        used[next] = 1;
        cur = segs[next].first == cur ? segs[next].second : segs[next].first;
        path.push_back(cur);
      }
      if (path.size() > 2 && path.back() == path.front()) {
        line.closed = true;
        path.pop_back();
      }
      for (const NodeKey& k : path) {
        const BoundaryVertex& v = nodes[k];
        line.vertices.push_back(v);
        line.max_dx = std::max(line.max_dx, v.dx);
        line.max_dy = std::max(line.max_dy, v.dy);
      }
      lines.push_back(std::move(line));
    };
    // Open lines from their ends first, then the loops left.
    for (const auto& [node, list] : at) {
      if (list.size() != 2) {
        for (int s : list) {
          if (!used[s]) walk(node);
        }
      }
    }
    for (const auto& [node, list] : at) {
      for (int s : list) {
        if (!used[s]) walk(node);
      }
    }
  }
  return lines;
}

absl::Status CheckAxis(const MapAxis& axis, absl::string_view which) {
  const std::string name = axis.name.empty() ? std::string(which) : axis.name;
  if (axis.values.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "axis ", name, " has ", axis.values.size(),
        axis.values.size() == 1 ? " value" : " values", "; a map needs at least 2 along each axis"));
  }
  if (axis.values.size() > 10000) {
    return absl::InvalidArgumentError(
        absl::StrCat("axis ", name, " has ", axis.values.size(), " values, more than 10000"));
  }
  for (size_t i = 0; i < axis.values.size(); ++i) {
    if (!std::isfinite(axis.values[i])) {
      return absl::InvalidArgumentError(absl::StrCat("axis ", name, ": a value is not finite"));
    }
    if (i > 0 && !(axis.values[i] > axis.values[i - 1])) {
      return absl::InvalidArgumentError(
          absl::StrCat("axis ", name, ": values must be strictly increasing"));
    }
  }
  if (!(axis.resolution > 0) || !std::isfinite(axis.resolution)) {
    return absl::InvalidArgumentError(absl::StrCat("axis ", name, ": the resolution must be > 0, got ",
                                                   axis.resolution));
  }
  return absl::OkStatus();
}

absl::StatusOr<MapResult> Learn(const MapOptions& o, const std::vector<MapPoint>& known,
                                const MapEvaluator* evaluate) {
  if (absl::Status s = ValidateMapOptions(o); !s.ok()) return s;
  Mesh mesh(o);
  mesh.Coarse();
  MapResult result;
  for (const MapPoint& p : known) {
    const std::optional<int64_t> u = LatticeOf(o.x.values, p.x);
    const std::optional<int64_t> v = LatticeOf(o.y.values, p.y);
    if (!u || !v) {
      ++result.off_lattice;
      continue;
    }
    Vertex& vertex = mesh.vertices()[mesh.VertexAt({*u, *v})];
    if (vertex.evaluated) continue;  // a point given twice: the first counts
    vertex.value = p.value;
    vertex.evaluated = true;
  }
  Replay(mesh);

  auto run = [&](const std::vector<int>& ids) -> absl::Status {
    if (ids.empty()) return absl::OkStatus();
    std::vector<MapPoint> at;
    for (int id : ids) at.push_back({mesh.vertices()[id].x, mesh.vertices()[id].y, std::nullopt});
    absl::StatusOr<std::vector<std::optional<double>>> values = (*evaluate)(at);
    if (!values.ok()) return values.status();
    if (values->size() != ids.size()) {
      return absl::InternalError(absl::StrCat("the evaluator returned ", values->size(),
                                              " values for ", ids.size(), " points"));
    }
    for (size_t i = 0; i < ids.size(); ++i) {
      Vertex& v = mesh.vertices()[ids[i]];
      v.value = (*values)[i];
      v.evaluated = true;
      v.added = true;
    }
    result.evaluated += static_cast<int64_t>(ids.size());
    ++result.batches;
    return absl::OkStatus();
  };

  if (evaluate != nullptr) {
    std::vector<int> coarse;
    for (int id = 0; id < static_cast<int>(mesh.vertices().size()); ++id) {
      if (!mesh.vertices()[id].evaluated) coarse.push_back(id);
    }
    if (absl::Status s = run(coarse); !s.ok()) return s;
    for (;;) {
      if (o.max_batches > 0 && result.batches >= o.max_batches) {
        result.stop = MapStop::kBatches;
        break;
      }
      int64_t points = 0;
      for (const Vertex& v : mesh.vertices()) points += v.evaluated ? 1 : 0;
      std::vector<int> batch;
      bool over_budget = false, split = false;
      for (const auto& [loss, t] : Candidates(o, mesh)) {
        if (static_cast<int>(batch.size()) >= o.batch) break;
        if (!mesh.triangles()[t].alive) continue;  // split by a chain of this batch
        const std::vector<int> chain = mesh.Chain(t);
        if (chain.empty()) continue;
        int64_t fresh = 0;
        for (int c : chain) {
          const std::optional<int> id = mesh.Find(*mesh.Midpoint(c));
          if (!id || !mesh.vertices()[*id].evaluated) ++fresh;
        }
        if (points + static_cast<int64_t>(batch.size()) + fresh > o.budget) {
          over_budget = true;
          continue;
        }
        if (!batch.empty() && static_cast<int64_t>(batch.size()) + fresh > o.batch) continue;
        const size_t before = mesh.vertices().size();
        mesh.Refine(chain);
        split = true;
        for (size_t id = before; id < mesh.vertices().size(); ++id) {
          batch.push_back(static_cast<int>(id));
        }
      }
      if (!split) {
        result.stop = over_budget ? MapStop::kBudget : MapStop::kResolution;
        break;
      }
      if (absl::Status s = run(batch); !s.ok()) return s;
    }
  }

  for (const Vertex& v : mesh.vertices()) {
    result.points.push_back({v.x, v.y, v.evaluated ? v.value : std::nullopt});
    result.added.push_back(v.added);
  }
  for (const Triangle& t : mesh.triangles()) {
    if (t.alive) result.triangles.push_back({t.apex, t.b, t.c});
  }
  result.boundary = TraceBoundary(o, mesh);
  return result;
}

}  // namespace

absl::Status ValidateMapOptions(const MapOptions& o) {
  if (absl::Status s = CheckAxis(o.x, "x"); !s.ok()) return s;
  if (absl::Status s = CheckAxis(o.y, "y"); !s.ok()) return s;
  const int64_t coarse = static_cast<int64_t>(o.x.values.size() * o.y.values.size());
  if (o.budget < coarse) {
    return absl::InvalidArgumentError(absl::StrCat("the budget of ", o.budget,
                                                   " points is below the coarse grid's ", coarse));
  }
  if (o.batch < 1) {
    return absl::InvalidArgumentError(absl::StrCat("the batch must be >= 1, got ", o.batch));
  }
  if (o.max_batches < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_batches must be >= 0, got ", o.max_batches));
  }
  if (!(o.ring_factor >= 1) || !std::isfinite(o.ring_factor)) {
    return absl::InvalidArgumentError(
        absl::StrCat("the ring factor must be >= 1, got ", o.ring_factor));
  }
  if (o.level) {
    if (o.metric == MapMetric::kRegime) {
      return absl::InvalidArgumentError("a level is for a numeric metric, not the regime");
    }
    if (!std::isfinite(*o.level)) return absl::InvalidArgumentError("the level is not finite");
  }
  return absl::OkStatus();
}

absl::StatusOr<MapResult> LearnMap(const MapOptions& options, const std::vector<MapPoint>& known,
                                   const MapEvaluator& evaluate) {
  if (!evaluate) return absl::InvalidArgumentError("no evaluator");
  return Learn(options, known, &evaluate);
}

absl::StatusOr<MapResult> RebuildMap(const MapOptions& options,
                                     const std::vector<MapPoint>& known) {
  return Learn(options, known, nullptr);
}

std::string MapStopName(MapStop stop) {
  switch (stop) {
    case MapStop::kResolution:
      return "resolution";
    case MapStop::kBudget:
      return "budget";
    case MapStop::kBatches:
      return "batches";
  }
  return "unknown";
}

}  // namespace clpsweep::client
