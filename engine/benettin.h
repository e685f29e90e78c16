// Benettin's method as a template over the map and its dimension, for
// engine/lyapunov.cc (any TangentSequence) and engine/tangent.cc (the arm's
// own steps, compiled with them for a known joint count). Internal to the
// engine: include it nowhere else.
//
// K > 0 is the map's dimension when compiled, kAnyJoints (-1) takes it from
// the map. Every K performs the same floating-point operations in the same
// order: the bounds only become constants.
#ifndef CLPSWEEP_ENGINE_BENETTIN_H_
#define CLPSWEEP_ENGINE_BENETTIN_H_

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <type_traits>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "engine/joint_values.h"
#include "engine/lyapunov.h"

namespace clpsweep::engine::benettin_internal {

// a . b over n entries in four interleaved partial sums, added in a fixed
// order (the same bits every time; four chains instead of one).
template <int N>
inline double Dot(const double* __restrict a, const double* __restrict b, int n) {
  if constexpr (N > 0) n = N;
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  int r = 0;
  for (; r + 4 <= n; r += 4) {
    s0 += a[r] * b[r];
    s1 += a[r + 1] * b[r + 1];
    s2 += a[r + 2] * b[r + 2];
    s3 += a[r + 3] * b[r + 3];
  }
  for (; r < n; ++r) s0 += a[r] * b[r];
  return (s0 + s1) + (s2 + s3);
}

// h_i = x_i . y, x_i = x + i n, i < count: four of them at a time, each a
// chain over r in order (the grouping interleaves independent chains).
template <int N>
inline void ColumnProjections(const double* __restrict x, int count, const double* __restrict y,
                              int n, double* __restrict h) {
  if constexpr (N > 0) n = N;
  int i = 0;
  for (; i + 4 <= count; i += 4) {
    const double* x0 = x + static_cast<size_t>(i) * n;
    const double *x1 = x0 + n, *x2 = x1 + n, *x3 = x2 + n;
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    for (int r = 0; r < n; ++r) {
      s0 += x0[r] * y[r];
      s1 += x1[r] * y[r];
      s2 += x2[r] * y[r];
      s3 += x3[r] * y[r];
    }
    h[i] = s0;
    h[i + 1] = s1;
    h[i + 2] = s2;
    h[i + 3] = s3;
  }
  for (; i < count; ++i) {
    const double* xi = x + static_cast<size_t>(i) * n;
    double s = 0;
    for (int r = 0; r < n; ++r) s += xi[r] * y[r];
    h[i] = s;
  }
}

// h_i = x_i . y for i < count, from the x_i's entries stored by rows
// (entry r of x_i at rows[r n + i]): each h_i the chain
// ((x_i[0] y[0] + x_i[1] y[1]) + ...) over r, as a dot product in order,
// the count of them side by side (contiguous, so they fill vector lanes).
template <int N>
inline void Projections(const double* __restrict rows, int count, const double* __restrict y, int n,
                        double* __restrict h) {
  if constexpr (N > 0) n = N;
  for (int i = 0; i < count; ++i) h[i] = 0;
  for (int r = 0; r < n; ++r) {
    const double* row = rows + static_cast<size_t>(r) * n;
    const double yr = y[r];
    for (int i = 0; i < count; ++i) h[i] += row[i] * yr;
  }
}

// y -= sum_i h_i x_i over n entries (x_i as above, apart from y): each entry
// summed in order of i in a register, four entries at a time.
template <int N>
inline void SubtractProjections(const double* __restrict h, const double* __restrict x, int count,
                                double* __restrict y, int n) {
  if constexpr (N > 0) n = N;
  int r = 0;
  for (; r + 4 <= n; r += 4) {
    double a0 = y[r], a1 = y[r + 1], a2 = y[r + 2], a3 = y[r + 3];
    for (int i = 0; i < count; ++i) {
      const double* xi = x + static_cast<size_t>(i) * n + r;
      a0 -= h[i] * xi[0];
      a1 -= h[i] * xi[1];
      a2 -= h[i] * xi[2];
      a3 -= h[i] * xi[3];
    }
    y[r] = a0;
    y[r + 1] = a1;
    y[r + 2] = a2;
    y[r + 3] = a3;
  }
  for (; r < n; ++r) {
    double acc = y[r];
    for (int i = 0; i < count; ++i) acc -= h[i] * x[static_cast<size_t>(i) * n + r];
    y[r] = acc;
  }
}

// Up to this dimension the columns' projections are taken from the columns
// themselves, four chains side by side; above it, from a copy by rows, all
// of them side by side (measured faster at 16, slower at 3). The same bits.
inline constexpr int kColumnProjectionsUpTo = 8;

// The spectrum along `map`, which has dimension(), steps(), Prepare(n) and
// ApplyColumns(const double* y, double* out) as TangentSequence does.
template <int K, class Map>
absl::StatusOr<LyapunovSpectrum> BenettinLoop(Map& map, const LyapunovOptions& o) {
  const int k = K > 0 ? K : map.dimension();
  const int64_t steps = map.steps();
  if (absl::Status s = ValidateLyapunovOptions(o, steps); !s.ok()) return s;
  // Y: the k tangent vectors, column-major; start from the identity.
  constexpr int kSquare = K > 0 ? K * K : kAnyJoints;
  JointValues<kSquare> y{}, next{};
  SizeTo<kSquare, double>(y, static_cast<size_t>(k) * k);
  SizeTo<kSquare, double>(next, static_cast<size_t>(k) * k);
  for (int j = 0; j < k; ++j) y[j * k + j] = 1;
  // The vectors now and after the step: swapped as pointers, not copied.
  double* cur = y.data();
  double* nxt = next.data();
  JointValues<K> total{};
  SizeTo<K, double>(total, k);
  std::vector<double> block_log(static_cast<size_t>(o.blocks) * k, 0.0);
  std::vector<int64_t> block_steps(o.blocks, 0);
  LyapunovSpectrum out;
  int64_t since = 0;  // steps since the last re-orthonormalisation
  int next_point = 0;
  int block = 0;  // the block of the last step taken

  // The R_jj since the last flush, multiplied up instead of a logarithm
  // each: product_j = mantissa_j 2^exponent_j exp(logs_j), the mantissa
  // kept within 2^+-600 by frexp (exact), a factor beyond 2^+-400 taken as
  // its logarithm. Flushed, as logarithms, into the block's and the total's
  // sums when the block ends, at each convergence point and at the end: the
  // same sums to rounding (a product of N factors is within N eps of exact).
  JointValues<K> mantissa{}, logs{};
  SizeTo<K, double>(mantissa, k, 1.0);
  SizeTo<K, double>(logs, k);
  JointValues<K, int64_t> exponent{};
  SizeTo<K, int64_t>(exponent, k, 0);
  auto flush = [&] {
    for (int j = 0; j < k; ++j) {
      const double sum =
          std::log(mantissa[j]) + static_cast<double>(exponent[j]) * std::numbers::ln2 + logs[j];
      total[j] += sum;
      block_log[static_cast<size_t>(block) * k + j] += sum;
      mantissa[j] = 1;
      exponent[j] = 0;
      logs[j] = 0;
    }
  };

  // Classical Gram-Schmidt, the projections of a column onto the columns
  // before it all at once (independent dot products, not a chain of them),
  // and again while the pass took more than half the column's squared norm:
  // one more pass restores the orthogonality the first loses when the
  // columns' norms differ by many decades ("twice is enough"); a column that
  // kept most of its norm (the self-motion directions) is orthogonal to
  // rounding after one. Multiplies R_jj in.
  JointValues<K> h{}, squares{}, inverse_squares{};
  SizeTo<K, double>(h, k);
  SizeTo<K, double>(squares, k);
  SizeTo<K, double>(inverse_squares, k);
  // The columns finished so far (orthogonalised, not yet scaled), by rows:
  // what the projections of the next column read, for the larger maps.
  constexpr bool kByRows = !(K > 0 && K <= kColumnProjectionsUpTo);
  JointValues<kByRows ? kSquare : 1> rows{};
  if constexpr (kByRows) SizeTo<kSquare, double>(rows, static_cast<size_t>(k) * k);
  auto reorthonormalize = [&](int64_t done) -> absl::Status {
    // The block of the last step taken, min(B - 1, floor((done - 1) B / N)).
    if (block + 1 < o.blocks && (done - 1) * o.blocks >= static_cast<int64_t>(block + 1) * steps) {
      flush();
      while (block + 1 < o.blocks &&
             (done - 1) * o.blocks >= static_cast<int64_t>(block + 1) * steps) {
        ++block;
      }
    }
    // The columns are orthogonalised unnormalised (a projection divides by
    // the squared norm of the column it projects onto) and scaled to unit
    // norm after: the square roots and the scaling, independent of each
    // other, stay off the chain from one column to the next.
    for (int j = 0; j < k; ++j) {
      double* col = cur + static_cast<size_t>(j) * k;
      double squared = Dot<K>(col, col, k);  // |col|^2, kept up to date
      for (int pass = 0; pass < 2 && j > 0; ++pass) {
        if constexpr (kByRows) {
          Projections<K>(rows.data(), j, col, k, h.data());
        } else {
          ColumnProjections<K>(cur, j, col, k, h.data());
        }
        for (int i = 0; i < j; ++i) h[i] *= inverse_squares[i];
        SubtractProjections<K>(h.data(), cur, j, col, k);
        const double after = Dot<K>(col, col, k);
        const bool kept_most = after > 0.5 * squared;
        squared = after;
        if (kept_most) break;
      }
      if (!(squared > 0) || !std::isfinite(squared)) {
        return absl::FailedPreconditionError(
            absl::StrCat("tangent vector ", j + 1, " collapsed (|R_jj| = ", std::sqrt(squared),
                         ") after ", done, " steps"));
      }
      squares[j] = squared;
      inverse_squares[j] = 1 / squared;
      if constexpr (kByRows) {
        for (int r = 0; r < k; ++r) rows[static_cast<size_t>(r) * k + j] = col[r];
      }
    }
    for (int j = 0; j < k; ++j) {
      const double norm = std::sqrt(squares[j]);
      if (norm > 0x1p-400 && norm < 0x1p400) {
        mantissa[j] *= norm;
        if (!(mantissa[j] > 0x1p-600 && mantissa[j] < 0x1p600)) {
          int e = 0;
          mantissa[j] = std::frexp(mantissa[j], &e);
          exponent[j] += e;
        }
      } else {
        logs[j] += std::log(norm);
      }
      const double inverse = 1 / norm;
      double* col = cur + static_cast<size_t>(j) * k;
      for (int r = 0; r < k; ++r) col[r] *= inverse;
    }
    block_steps[block] += since;
    since = 0;
    // The running estimates, at evenly spaced times.
    if (next_point < o.convergence_points &&
        done * o.convergence_points >= static_cast<int64_t>(next_point + 1) * steps) {
      flush();
    }
    while (next_point < o.convergence_points &&
           done * o.convergence_points >= static_cast<int64_t>(next_point + 1) * steps) {
      for (int j = 0; j < k; ++j) out.convergence.push_back(total[j] / static_cast<double>(done));
      out.convergence_steps.push_back(done);
      ++next_point;
    }
    return absl::OkStatus();
  };

  for (int64_t n = 0; n < steps; ++n) {
    if (!map.Prepare(n)) {
      return absl::FailedPreconditionError(
          absl::StrCat("the tangent map is undefined at step ", n));
    }
    map.ApplyColumns(cur, nxt);
    std::swap(cur, nxt);
    ++since;
    if (since == o.reorthonormalize_every || n + 1 == steps) {
      if (absl::Status s = reorthonormalize(n + 1); !s.ok()) return s;
    }
  }
  flush();
  out.exponents.resize(k);
  out.block_std.resize(k);
  for (int j = 0; j < k; ++j) {
    out.exponents[j] = total[j] / static_cast<double>(steps);
    double mean = 0;
    for (int b = 0; b < o.blocks; ++b) {
      mean += block_log[static_cast<size_t>(b) * k + j] / static_cast<double>(block_steps[b]);
    }
    mean /= o.blocks;
    double ss = 0;
    for (int b = 0; b < o.blocks; ++b) {
      const double d =
          block_log[static_cast<size_t>(b) * k + j] / static_cast<double>(block_steps[b]) - mean;
      ss += d * d;
    }
    out.block_std[j] = std::sqrt(ss / (o.blocks - 1));
  }
  out.kaplan_yorke = KaplanYorke(out.exponents);
  return out;
}

}  // namespace clpsweep::engine::benettin_internal

#endif  // CLPSWEEP_ENGINE_BENETTIN_H_
