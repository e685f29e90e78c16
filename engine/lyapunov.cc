#include "engine/lyapunov.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "absl/strings/str_cat.h"

namespace clpsweep::engine {

absl::Status ValidateLyapunovOptions(const LyapunovOptions& o, int64_t steps) {
  if (o.reorthonormalize_every < 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the steps between re-orthonormalisations must be >= 1, got ", o.reorthonormalize_every));
  }
  if (o.blocks < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("the Lyapunov blocks must be >= 2, got ", o.blocks));
  }
  if (o.convergence_points < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("the convergence points must be >= 1, got ", o.convergence_points));
  }
  if (steps < static_cast<int64_t>(o.reorthonormalize_every) * o.blocks) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the window of ", steps, " steps is too short for one re-orthonormalisation every ",
        o.reorthonormalize_every, " steps in each of ", o.blocks, " blocks"));
  }
  return absl::OkStatus();
}

double KaplanYorke(std::vector<double> exponents) {
  std::sort(exponents.begin(), exponents.end(), std::greater<double>());
  double sum = 0;
  for (size_t j = 0; j < exponents.size(); ++j) {
    if (sum + exponents[j] < 0) {
      // j exponents have a non-negative sum; the next one does not.
      return static_cast<double>(j) + sum / std::abs(exponents[j]);
    }
    sum += exponents[j];
  }
  return static_cast<double>(exponents.size());
}

absl::StatusOr<LyapunovSpectrum> Benettin(TangentSequence& map, const LyapunovOptions& o) {
  const int k = map.dimension();
  const int64_t steps = map.steps();
  if (absl::Status s = ValidateLyapunovOptions(o, steps); !s.ok()) return s;
  // Y: the k tangent vectors, column-major; start from the identity.
  std::vector<double> y(static_cast<size_t>(k) * k, 0.0), next(y.size());
  for (int j = 0; j < k; ++j) y[j * k + j] = 1;
  std::vector<double> total(k, 0.0);
  std::vector<double> block_log(static_cast<size_t>(o.blocks) * k, 0.0);
  std::vector<int64_t> block_steps(o.blocks, 0);
  LyapunovSpectrum out;
  int64_t since = 0;  // steps since the last re-orthonormalisation
  int next_point = 0;

  // Modified Gram-Schmidt, twice for each column (the second pass restores
  // the orthogonality the first loses when the columns' norms differ by many
  // decades); adds ln R_jj.
  auto reorthonormalize = [&](int64_t done) -> absl::Status {
    const int block = static_cast<int>(std::min<int64_t>(
        o.blocks - 1, (done - 1) * o.blocks / steps));  // the block of the last step taken
    for (int j = 0; j < k; ++j) {
      double* col = y.data() + static_cast<size_t>(j) * k;
      for (int pass = 0; pass < 2; ++pass) {
        for (int i = 0; i < j; ++i) {
          const double* qi = y.data() + static_cast<size_t>(i) * k;
          double dot = 0;
          for (int r = 0; r < k; ++r) dot += qi[r] * col[r];
          for (int r = 0; r < k; ++r) col[r] -= dot * qi[r];
        }
      }
      double norm = 0;
      for (int r = 0; r < k; ++r) norm += col[r] * col[r];
      norm = std::sqrt(norm);
      if (!(norm > 0) || !std::isfinite(norm)) {
        return absl::FailedPreconditionError(absl::StrCat(
            "tangent vector ", j + 1, " collapsed (|R_jj| = ", norm, ") after ", done, " steps"));
      }
      const double log_norm = std::log(norm);
      total[j] += log_norm;
      block_log[static_cast<size_t>(block) * k + j] += log_norm;
      for (int r = 0; r < k; ++r) col[r] /= norm;
    }
    block_steps[block] += since;
    since = 0;
    // The running estimates, at evenly spaced times.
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
    for (int j = 0; j < k; ++j) {
      map.Apply(absl::MakeConstSpan(y.data() + static_cast<size_t>(j) * k, k),
                absl::MakeSpan(next.data() + static_cast<size_t>(j) * k, k));
    }
    y.swap(next);
    ++since;
    if (since == o.reorthonormalize_every || n + 1 == steps) {
      if (absl::Status s = reorthonormalize(n + 1); !s.ok()) return s;
    }
  }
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

}  // namespace clpsweep::engine
