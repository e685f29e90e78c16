// The Lyapunov spectrum of a discrete map along an orbit, by Benettin's
// method: k tangent vectors are carried by the tangent maps DF_n and
// re-orthonormalised by a QR decomposition every m steps; the exponents are
// the mean logarithms of the diagonal of R, the rates at which nearby orbits
// separate (> 0) or approach (< 0) along the spectrum's directions.
//
// For the arm, the map is one resolver step q_(n+1) = F(q_n, t_n) along the
// analysis window (engine/tangent.h gives DF exactly), so the spectrum is
// that of the control loop itself, not an estimate from data. CLP closes
// the loop on the tip each step, so the two task-space directions contract
// almost completely every step (their exponents are near the logarithm of
// the tracking error's relative size, about -8 a step): the spectrum spans
// many decades, and the default m = 1 keeps every direction resolved
// (docs/MODEL.md section 4b).
//
// Thread safety: the functions keep no state; a TangentSequence belongs to
// one caller. The same inputs give the same bits.
#ifndef CLPSWEEP_ENGINE_LYAPUNOV_H_
#define CLPSWEEP_ENGINE_LYAPUNOV_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace clpsweep::engine {

// The tangent maps DF_n, n = 0 .. steps() - 1, along one orbit of a map of
// dimension dimension().
class TangentSequence {
 public:
  virtual ~TangentSequence() = default;
  virtual int dimension() const = 0;
  virtual int64_t steps() const = 0;
  // Moves to step n (asked for in order, from 0, each once); false when
  // DF_n is undefined there.
  virtual bool Prepare(int64_t n) = 0;
  // out = DF_n v for the step Prepare last moved to. v and out apart.
  virtual void Apply(absl::Span<const double> v, absl::Span<double> out) = 0;
  // Apply to each of the dimension()-vectors y holds end to end (column-major),
  // into out alike: one call a step instead of one a vector. y and out apart.
  virtual void ApplyColumns(absl::Span<const double> y, absl::Span<double> out) {
    const size_t k = static_cast<size_t>(dimension());
    for (size_t at = 0; at < y.size(); at += k) Apply(y.subspan(at, k), out.subspan(at, k));
  }
};

struct LyapunovOptions {
  // m: steps between re-orthonormalisations, >= 1.
  int reorthonormalize_every = 1;
  // The window's equal blocks whose estimates give the spread, >= 2.
  int blocks = 10;
  // Times the running estimates are kept at, evenly spaced, >= 1.
  int convergence_points = 100;
};

// InvalidArgument unless every option is in range and `steps` holds at
// least one re-orthonormalisation a block.
absl::Status ValidateLyapunovOptions(const LyapunovOptions& options, int64_t steps);

struct LyapunovSpectrum {
  // Per step (ln a step), in the order of the QR's columns: for an orbit
  // long enough, descending. exponents.size() = the map's dimension.
  std::vector<double> exponents;
  // The sample standard deviation of each exponent's estimate over the
  // blocks of the orbit (each block's mean of ln |R_ii| a step): the spread
  // a shorter window would show.
  std::vector<double> block_std;
  // The Kaplan-Yorke dimension j + (lambda_1 + ... + lambda_j) /
  // |lambda_(j+1)|, j the largest with a partial sum >= 0 (0 when
  // lambda_1 < 0; the dimension when every partial sum is >= 0), of the
  // exponents sorted descending.
  double kaplan_yorke = 0;
  // The running estimate of every exponent (per step) at the
  // convergence_points times (or fewer), row t: exponents 0 .. k-1 after
  // convergence_steps[t] steps.
  std::vector<double> convergence;
  std::vector<int64_t> convergence_steps;
};

// The spectrum along the sequence. FailedPrecondition when a DF_n is
// undefined or a tangent vector collapses (a diagonal of R that is 0 or
// not finite); InvalidArgument for invalid options.
absl::StatusOr<LyapunovSpectrum> Benettin(TangentSequence& map, const LyapunovOptions& options);

// The Kaplan-Yorke dimension of exponents in any order.
double KaplanYorke(std::vector<double> exponents);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_LYAPUNOV_H_
