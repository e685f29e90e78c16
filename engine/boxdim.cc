#include "engine/boxdim.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/types/span.h"

namespace clpsweep::engine {
namespace {

constexpr int kMaxLevel = 12;
// docs/MODEL.md section 4: an axis whose range is below this maps to 0.
constexpr double kMinRange = 1e-12;

// ---------------------------------------------------------------------------
// Exact sign of a sum of products (Shewchuk, "Adaptive Precision
// Floating-Point Arithmetic and Fast Robust Geometric Predicates", 1997).

// a + b == s + e exactly.
inline void TwoSum(double a, double b, double& s, double& e) {
  s = a + b;
  const double b_virtual = s - a;
  const double a_virtual = s - b_virtual;
  e = (a - a_virtual) + (b - b_virtual);
}

// a * b == p + e exactly unless the product underflows. std::fma is correctly
// rounded in software where the CPU has no FMA, so this holds on every worker.
inline void TwoProduct(double a, double b, double& p, double& e) {
  p = a * b;
  e = std::fma(a, b, -p);
}

// The sign of the exact sum of terms[0..n). Grow-Expansion keeps a
// nonoverlapping expansion ordered by magnitude, so the sign of the sum is the
// sign of its largest nonzero component.
int ExactSumSign(const double* terms, int n) {
  double expansion[16];
  int size = 0;
  for (int t = 0; t < n; ++t) {
    double q = terms[t];
    int out = 0;
    for (int k = 0; k < size; ++k) {
      double h;
      TwoSum(q, expansion[k], q, h);
      if (h != 0) expansion[out++] = h;
    }
    if (q != 0) expansion[out++] = q;
    size = out;
  }
  if (size == 0) return 0;
  return expansion[size - 1] > 0 ? 1 : -1;
}

// The sign of (cx - x0)(y1 - y0) - (cy - y0)(x1 - x0) by exact arithmetic.
// Expanded: cx y1 - cx y0 - x0 y1 - cy x1 + cy x0 + y0 x1 (the x0 y0 terms
// cancel), six exact products. Kept out of line: it runs for hardly any
// corner, and inlined it would crowd the walk's loop.
[[gnu::noinline]] int ExactOrientationSign(double x0, double y0, double x1, double y1, double cx,
                                           double cy) {
  double terms[12];
  TwoProduct(cx, y1, terms[0], terms[1]);
  TwoProduct(-cx, y0, terms[2], terms[3]);
  TwoProduct(-x0, y1, terms[4], terms[5]);
  TwoProduct(-cy, x1, terms[6], terms[7]);
  TwoProduct(cy, x0, terms[8], terms[9]);
  TwoProduct(y0, x1, terms[10], terms[11]);
  return ExactSumSign(terms, 12);
}

// The sign of (cx - x0)(y1 - y0) - (cy - y0)(x1 - x0), exactly: which side of
// the line through p0 and p1 the point c lies on. A floating-point filter
// settles almost every call; the exact sum runs only when the rounded value is
// too close to 0 to trust, which in practice means c on or next to the line.
inline int OrientationSign(double x0, double y0, double x1, double y1, double cx, double cy) {
  const double left = (cx - x0) * (y1 - y0);
  const double right = (cy - y0) * (x1 - x0);
  const double det = left - right;
  // Shewchuk's ccwerrboundA: a bound on the rounding error of det.
  constexpr double kEps = std::numeric_limits<double>::epsilon() / 2;
  constexpr double kErrBound = (3.0 + 16.0 * kEps) * kEps;
  const double bound = kErrBound * (std::abs(left) + std::abs(right));
  if (det > bound) return 1;
  if (det < -bound) return -1;
  return ExactOrientationSign(x0, y0, x1, y1, cx, cy);
}

// ---------------------------------------------------------------------------
// The bitmap, in Morton order: bit index = x bits in the even positions, y bits
// in the odd ones. A box (i, j) at level l has its parent at level l - 1 at
// index >> 2, so the four children of a parent are four adjacent bits.

// Spreads the low 16 bits of v to the even bit positions.
constexpr uint32_t SpreadBits(uint32_t v) {
  v &= 0x0000FFFFu;
  v = (v | (v << 8)) & 0x00FF00FFu;
  v = (v | (v << 4)) & 0x0F0F0F0Fu;
  v = (v | (v << 2)) & 0x33333333u;
  v = (v | (v << 1)) & 0x55555555u;
  return v;
}

// SpreadBits of every grid coordinate, 0 .. 2^kMaxLevel - 1 (16 KiB): one
// load instead of five dependent shift-and-mask steps for each box marked,
// which is most of what marking a box costs.
constexpr std::array<uint32_t, size_t{1} << kMaxLevel> SpreadTable() {
  std::array<uint32_t, size_t{1} << kMaxLevel> table{};
  for (uint32_t v = 0; v < table.size(); ++v) table[v] = SpreadBits(v);
  return table;
}
constexpr std::array<uint32_t, size_t{1} << kMaxLevel> kSpread = SpreadTable();

inline void SetBox(uint64_t* bits, int i, int j) {
  const uint32_t index =
      kSpread[static_cast<uint32_t>(i)] | (kSpread[static_cast<uint32_t>(j)] << 1);
  bits[index >> 6] |= uint64_t{1} << (index & 63);
}

// The 16 parent bits of one 64-bit word of children: bit k of the result is
// the OR of bits 4k .. 4k + 3 of w.
inline uint64_t ReduceWord(uint64_t w) {
  w |= w >> 1;
  w |= w >> 2;
  w &= 0x1111111111111111u;
  w = (w | (w >> 3)) & 0x0303030303030303u;
  w = (w | (w >> 6)) & 0x000F000F000F000Fu;
  w = (w | (w >> 12)) & 0x000000FF000000FFu;
  w = (w | (w >> 24)) & 0x000000000000FFFFu;
  return w;
}

// Words holding the 4^level bits of one level.
inline size_t WordsAtLevel(int level) {
  const size_t bits = size_t{1} << (2 * level);
  return bits < 64 ? 1 : bits / 64;
}

// ---------------------------------------------------------------------------
// Normalisation and traversal.

// The least and greatest of a non-empty v, and whether every value is
// finite, in one pass: the arrays of a window are megabytes, so each pass
// over them costs its memory traffic, and the finite check, the range and
// the grid coordinates were three. v - v is summed (0 while every value is
// finite, NaN from the first that is not); min and max run two lanes to an
// instruction where the CPU has SSE2, with no branch a value. The values are
// those std::minmax_element finds when all are finite (only a zero's sign
// may differ, and a zero of either sign gives the same grid).
struct AxisRange {
  double lo = 0, hi = 0;
  bool finite = false;
};

AxisRange ScanAxis(absl::Span<const double> v) {
  AxisRange out;
  size_t n = 0;
  double lo = v[0], hi = v[0], check = 0;
#if defined(__SSE2__)
  __m128d lo2 = _mm_set1_pd(v[0]), hi2 = lo2, check2 = _mm_setzero_pd();
  for (; n + 2 <= v.size(); n += 2) {
    const __m128d value = _mm_loadu_pd(v.data() + n);
    lo2 = _mm_min_pd(lo2, value);
    hi2 = _mm_max_pd(hi2, value);
    check2 = _mm_add_pd(check2, _mm_sub_pd(value, value));
  }
  double l[2], h[2], c[2];
  _mm_storeu_pd(l, lo2);
  _mm_storeu_pd(h, hi2);
  _mm_storeu_pd(c, check2);
  lo = std::min(l[0], l[1]);
  hi = std::max(h[0], h[1]);
  check = c[0] + c[1];
#endif
  for (; n < v.size(); ++n) {
    lo = v[n] < lo ? v[n] : lo;
    hi = v[n] > hi ? v[n] : hi;
    check += v[n] - v[n];
  }
  out.lo = lo;
  out.hi = hi;
  out.finite = check == 0;
  return out;
}

// Maps one axis onto [0, cells], cells = 2^j_max, so that grid coordinates are
// the normalised values times a power of two, with no further rounding.
class AxisMap {
 public:
  // REQUIRES: range.finite.
  AxisMap(const AxisRange& range, double cells) : cells_(cells) {
    const double lo = range.lo, hi = range.hi;
    min_ = lo;
    range_ = hi - lo;
    if (!std::isfinite(range_)) {
      // max - min overflowed: halving is exact and cannot overflow, and gives
      // the same quotient.
      halve_ = true;
      min_ = lo * 0.5;
      range_ = hi * 0.5 - lo * 0.5;
    }
    degenerate_ = !(range_ >= kMinRange);
  }

  double ToGrid(double v) const {
    if (degenerate_) return 0;
    const double shifted = halve_ ? v * 0.5 - min_ : v - min_;
    // Rounding is monotone, so the quotient is already in [0, 1]; the clamp
    // only documents it.
    return std::clamp(shifted / range_, 0.0, 1.0) * cells_;
  }

  // ToGrid of v[0 .. count) into out, bit for bit: the same operations, two
  // values to an instruction where the CPU has SSE2 (whose arithmetic is
  // IEEE's, as the scalar one is). The division is most of a sample's cost
  // in the count, and the scalar loop waits on each one in turn. The clamp
  // is max then min: for the quotients here, all in [+0, 1] (shifted is
  // never -0: v - min is +0 when they are equal), both are the identity, as
  // std::clamp is.
  void ToGridBlock(const double* v, size_t count, double* out) const {
    size_t k = 0;
#if defined(__SSE2__)
    if (!degenerate_) {
      const __m128d min = _mm_set1_pd(min_);
      const __m128d range = _mm_set1_pd(range_);
      const __m128d cells = _mm_set1_pd(cells_);
      const __m128d zero = _mm_setzero_pd();
      const __m128d one = _mm_set1_pd(1.0);
      const __m128d half = _mm_set1_pd(0.5);
      for (; k + 2 <= count; k += 2) {
        __m128d value = _mm_loadu_pd(v + k);
        if (halve_) value = _mm_mul_pd(value, half);
        const __m128d quotient = _mm_div_pd(_mm_sub_pd(value, min), range);
        const __m128d clamped = _mm_min_pd(_mm_max_pd(quotient, zero), one);
        _mm_storeu_pd(out + k, _mm_mul_pd(clamped, cells));
      }
    }
#endif
    for (; k < count; ++k) out[k] = ToGrid(v[k]);
  }

 private:
  double cells_;
  double min_ = 0;
  double range_ = 0;
  bool halve_ = false;
  bool degenerate_ = false;
};

// The box holding grid coordinate g in [0, n]: boxes are half open, and the
// value n falls in the last one.
inline int BoxOf(double g, int n) {
  const int i = static_cast<int>(g);
  return i < n ? i : n - 1;
}

// BoxOf of g[0 .. count) into out, bit for bit, two values to an instruction
// where the CPU has SSE2: cvttpd2dq truncates toward zero as the cast does
// (every g is in [0, n], n <= 4096, so none is out of range), and adding the
// comparison's -1 moves the value n into the last box. Found one at a time,
// each box's conversion and comparison sat in the walk's loop, ahead of its
// branches.
void BoxesOf(const double* g, size_t count, int n, int32_t* out) {
  size_t k = 0;
#if defined(__SSE2__)
  const __m128i last = _mm_set1_epi32(n - 1);
  for (; k + 2 <= count; k += 2) {
    const __m128i box = _mm_cvttpd_epi32(_mm_loadu_pd(g + k));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(out + k),
                     _mm_add_epi32(box, _mm_cmpgt_epi32(box, last)));
  }
#endif
  for (; k < count; ++k) out[k] = BoxOf(g[k], n);
}

// The walk of a segment from box (i, j) to the distinct box (i_end, j_end):
// mark(i, j) for every box of the n x n grid holding a point of the segment,
// the end's box included and the start's not (the caller marked it as the
// previous segment's end). A segment whose ends share a box stays in it,
// boxes being convex, and marks nothing new: the caller skips it.
//
// It steps box to box like Amanatides and Woo's, but decides which grid line
// comes next by order(line_x, line_y), the sign of the orientation of the
// grid corner (line_x, line_y) against the segment (OrientationSign), exact,
// instead of accumulating rounded crossing parameters. At a tie (the segment
// runs through a corner) the half-open rule decides: an axis moving up
// enters its new box at the corner itself, an axis moving down leaves its
// box only after it. So two axes moving the same way step together (the
// off-diagonal boxes hold no point of the segment), while mixed directions
// visit the box with the upward axis stepped first, which holds the corner.
template <typename Order, typename Mark>
inline void WalkSegment(int i, int j, int i_end, int j_end, Order order, Mark mark) {
  const int sx = i_end >= i ? 1 : -1;
  const int sy = j_end >= j ? 1 : -1;
  int steps_x = std::abs(i_end - i);
  int steps_y = std::abs(j_end - j);
  while (steps_x > 0 && steps_y > 0) {
    // The line left by the current box: its upper edge moving up, its lower
    // (closed) edge moving down.
    const int line_x = sx > 0 ? i + 1 : i;
    const int line_y = sy > 0 ? j + 1 : j;
    // t_x - t_y has the sign of sx * sy * orientation.
    const int o = sx * sy * order(line_x, line_y);
    if (o < 0) {
      i += sx;
      --steps_x;
    } else if (o > 0) {
      j += sy;
      --steps_y;
    } else if (sx == sy) {
      i += sx;
      j += sy;
      --steps_x;
      --steps_y;
    } else {
      if (sx > 0) {
        i += sx;
        --steps_x;
      } else {
        j += sy;
        --steps_y;
      }
      mark(i, j);
      if (sx > 0) {
        j += sy;
        --steps_y;
      } else {
        i += sx;
        --steps_x;
      }
    }
    mark(i, j);
  }
  for (; steps_x > 0; --steps_x) {
    i += sx;
    mark(i, j);
  }
  for (; steps_y > 0; --steps_y) {
    j += sy;
    mark(i, j);
  }
}

// WalkSegment for the segment from (x0, y0) to (x1, y1), in grid
// coordinates, which lie in the boxes (i, j) and (i_end, j_end).
template <typename Mark>
inline void TraceSegment(double x0, double y0, double x1, double y1, int i, int j, int i_end,
                         int j_end, Mark mark) {
  WalkSegment(
      i, j, i_end, j_end,
      [&](int line_x, int line_y) { return OrientationSign(x0, y0, x1, y1, line_x, line_y); },
      mark);
}

// The first non-finite value, named: one is enough to act on. Run only
// when ScanAxis found one.
absl::Status CheckFinite(absl::Span<const double> v, const char* axis) {
  for (size_t n = 0; n < v.size(); ++n) {
    if (!std::isfinite(v[n])) {
      return absl::InvalidArgumentError(
          absl::StrCat("box counting: ", axis, "[", n, "] = ", v[n], " is not finite"));
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateSamples(absl::Span<const double> x, absl::Span<const double> y,
                             BoxGeometry geometry) {
  if (x.size() != y.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("box counting: x has ", x.size(), " samples but y has ", y.size()));
  }
  size_t needed = 0;
  switch (geometry) {
    case BoxGeometry::kPolyline:
      needed = 2;
      break;
    case BoxGeometry::kPoints:
      needed = 1;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("box counting: unknown geometry ", static_cast<int>(geometry)));
  }
  if (x.size() < needed) {
    return absl::InvalidArgumentError(
        absl::StrCat("box counting: ", x.size(), " samples; ",
                     geometry == BoxGeometry::kPolyline ? "a polyline" : "a point set",
                     " needs at least ", needed));
  }
  return absl::OkStatus();
}

// Least-squares slope of ln(count) against ln(1/eps), and its R^2.
void FitDimension(BoxDimension& result) {
  const size_t levels = result.counts.size();
  std::vector<double> u(levels);
  std::vector<double> v(levels);
  double u_mean = 0;
  double v_mean = 0;
  for (size_t k = 0; k < levels; ++k) {
    // Both logarithms go through std::log of an exact value, so a count of
    // exactly 2^j gives v == u bit for bit and a slope of exactly 1.
    u[k] = std::log(std::ldexp(1.0, result.counts[k].j));
    v[k] = std::log(static_cast<double>(result.counts[k].count));
    u_mean += u[k];
    v_mean += v[k];
  }
  u_mean /= static_cast<double>(levels);
  v_mean /= static_cast<double>(levels);
  double suu = 0;
  double suv = 0;
  double svv = 0;
  for (size_t k = 0; k < levels; ++k) {
    const double du = u[k] - u_mean;
    const double dv = v[k] - v_mean;
    suu += du * du;
    suv += du * dv;
    svv += dv * dv;
  }
  result.dim = suv / suu;
  double residual = 0;
  if (svv != 0) {
    for (size_t k = 0; k < levels; ++k) {
      const double e = v[k] - (v_mean + result.dim * (u[k] - u_mean));
      residual += e * e;
    }
  }
  result.r2 = svv == 0 ? 1 : 1 - residual / svv;
  // The slope's standard error, sqrt(SS_res / (n - 2) / S_uu): defined from
  // three levels on.
  if (levels > 2) {
    result.stderr_dim = std::sqrt(residual / static_cast<double>(levels - 2) / suu);
  }
}

}  // namespace

absl::Status ValidateBoxCountOptions(const BoxCountOptions& options) {
  if (options.j_min < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("box counting: j_min = ", options.j_min, " must be at least 1"));
  }
  if (options.j_max > kMaxLevel) {
    return absl::InvalidArgumentError(
        absl::StrCat("box counting: j_max = ", options.j_max, " must be at most ", kMaxLevel));
  }
  if (options.j_min >= options.j_max) {
    return absl::InvalidArgumentError(absl::StrCat("box counting: j_min = ", options.j_min,
                                                   " must be below j_max = ", options.j_max,
                                                   " (the fit needs at least two levels)"));
  }
  return absl::OkStatus();
}

namespace {

// BoxCounter::Count with its scratch passed in; kBlockBoxes: the boxes of a
// block found by BoxesOf, else one sample at a time by BoxOf, the way the
// counter found them before (boxdim_internal::CountWithScalarBoxes). The same
// boxes either way, so the same bits.
template <bool kBlockBoxes>
absl::StatusOr<BoxDimension> CountInto(absl::Span<const double> x, absl::Span<const double> y,
                                       BoxGeometry geometry, const BoxCountOptions& options,
                                       std::vector<uint64_t>& bit_store,
                                       std::vector<double>& grid_store,
                                       std::vector<int32_t>& box_store) {
  if (absl::Status s = ValidateBoxCountOptions(options); !s.ok()) return s;
  if (absl::Status s = ValidateSamples(x, y, geometry); !s.ok()) return s;
  const AxisRange range_x = ScanAxis(x);
  const AxisRange range_y = ScanAxis(y);
  if (!range_x.finite || !range_y.finite) {
    if (absl::Status s = CheckFinite(x, "x"); !s.ok()) return s;
    return CheckFinite(y, "y");
  }

  const int finest = options.j_max;
  const int n = 1 << finest;
  size_t words = WordsAtLevel(finest);
  // assign() keeps the capacity, so a reused counter does not reallocate.
  bit_store.assign(words, 0);
  uint64_t* bits = bit_store.data();
  const auto mark = [bits](int i, int j) { SetBox(bits, i, j); };

  const AxisMap map_x(range_x, static_cast<double>(n));
  const AxisMap map_y(range_y, static_cast<double>(n));
  // Grid coordinates are made a block at a time (AxisMap::ToGridBlock).
  constexpr size_t kBlock = 2048;
  grid_store.resize(2 * kBlock);
  double* const gx = grid_store.data();
  double* const gy = gx + kBlock;
  box_store.resize(2 * kBlock);
  int32_t* const bx = box_store.data();
  int32_t* const by = bx + kBlock;
  double gx0 = 0, gy0 = 0;  // the polyline's previous sample
  int i0 = 0, j0 = 0;       // and its box, already marked
  for (size_t start = 0; start < x.size(); start += kBlock) {
    const size_t count = std::min(kBlock, x.size() - start);
    map_x.ToGridBlock(x.data() + start, count, gx);
    map_y.ToGridBlock(y.data() + start, count, gy);
    if (kBlockBoxes) {
      BoxesOf(gx, count, n, bx);
      BoxesOf(gy, count, n, by);
    }
    if (geometry == BoxGeometry::kPoints) {
      for (size_t k = 0; k < count; ++k) {
        SetBox(bits, kBlockBoxes ? bx[k] : BoxOf(gx[k], n), kBlockBoxes ? by[k] : BoxOf(gy[k], n));
      }
      continue;
    }
    size_t k = 0;
    if (start == 0) {
      gx0 = gx[0];
      gy0 = gy[0];
      i0 = kBlockBoxes ? bx[0] : BoxOf(gx0, n);
      j0 = kBlockBoxes ? by[0] : BoxOf(gy0, n);
      SetBox(bits, i0, j0);
      k = 1;
    }
    for (; k < count; ++k) {
      // A step that stays in its box marks nothing.
      const int i1 = kBlockBoxes ? bx[k] : BoxOf(gx[k], n);
      const int j1 = kBlockBoxes ? by[k] : BoxOf(gy[k], n);
      if (i1 != i0 || j1 != j0) {
        TraceSegment(gx0, gy0, gx[k], gy[k], i0, j0, i1, j1, mark);
        i0 = i1;
        j0 = j1;
      }
      gx0 = gx[k];
      gy0 = gy[k];
    }
  }

  BoxDimension result;
  result.counts.resize(options.j_max - options.j_min + 1);
  for (int level = finest;; --level) {
    int64_t count = 0;
    for (size_t w = 0; w < words; ++w) count += std::popcount(bits[w]);
    result.counts[level - options.j_min] = {level, std::ldexp(1.0, -level), count};
    if (level == options.j_min) break;
    // In place: coarse word k is written after fine words 4k .. 4k + 3 have
    // been read, and every fine word below 4k was read earlier.
    const size_t coarse_words = WordsAtLevel(level - 1);
    for (size_t k = 0; k < coarse_words; ++k) {
      uint64_t parent = 0;
      for (size_t c = 0; c < 4 && 4 * k + c < words; ++c) {
        parent |= ReduceWord(bits[4 * k + c]) << (16 * c);
      }
      bits[k] = parent;
    }
    words = coarse_words;
  }
  FitDimension(result);
  return result;
}

}  // namespace

absl::StatusOr<BoxDimension> BoxCounter::Count(absl::Span<const double> x,
                                               absl::Span<const double> y, BoxGeometry geometry,
                                               const BoxCountOptions& options) {
  return CountInto<true>(x, y, geometry, options, bits_, grid_, boxes_);
}

absl::StatusOr<BoxDimension> BoxCountingDimension(absl::Span<const double> x,
                                                  absl::Span<const double> y, BoxGeometry geometry,
                                                  const BoxCountOptions& options) {
  BoxCounter counter;
  return counter.Count(x, y, geometry, options);
}

namespace boxdim_internal {

absl::StatusOr<BoxDimension> CountWithScalarBoxes(absl::Span<const double> x,
                                                  absl::Span<const double> y, BoxGeometry geometry,
                                                  const BoxCountOptions& options) {
  std::vector<uint64_t> bit_store;
  std::vector<double> grid_store;
  std::vector<int32_t> box_store;
  return CountInto<false>(x, y, geometry, options, bit_store, grid_store, box_store);
}

}  // namespace boxdim_internal

}  // namespace clpsweep::engine
