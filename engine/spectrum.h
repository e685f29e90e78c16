// Amplitude spectrum of a joint velocity (docs/MODEL.md section 4, Figs. 9-10):
//   X(w_m) = (1/N) sum_{n=0}^{N-1} qd_n exp(-i w_m t_n),  t_n = n dt,
//   w_m = 2 pi m / (N dt),
// kept for the non-negative bins up to w/w0 = f_max. With this normalisation a
// sinusoid A sin(w_m t) at a bin frequency has |X(w_m)| = A / 2, and
// |X(0)| = |mean qd|, the drift term of the paper's (22).
//
// Thread safety: VelocitySpectrum keeps no state and may be called from many
// threads at once; the same input gives the same bits on every run and thread.
#ifndef CLPSWEEP_ENGINE_SPECTRUM_H_
#define CLPSWEEP_ENGINE_SPECTRUM_H_

#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace clpsweep::engine {

struct SpectrumOptions {
  // Highest frequency kept, in units of w/w0. Default 10 (docs/MODEL.md section 4).
  // Must be finite and > 0.
  double f_max = 10.0;
  // Bins per stored entry; 1 stores every bin. Must be >= 1.
  int decimation = 1;
};

// OK when f_max is finite and > 0 and decimation >= 1; otherwise
// InvalidArgument naming the field.
absl::Status ValidateSpectrumOptions(const SpectrumOptions& options);

struct Spectrum {
  // w/w0 of each entry, ascending. Undecimated, entry m is bin m:
  // ratio[m] = (2 pi m / (N dt)) / w0, for every m from 0 with ratio <= f_max
  // and m <= N/2 (the bins above N/2 mirror those below).
  std::vector<double> ratio;
  // |X| of each entry; the same length as ratio.
  std::vector<double> magnitude;
  // |X(0)| = |mean qd|, from bin 0 before any decimation.
  double dc = 0;
};

// The amplitude spectrum of qd, sampled at spacing dt (s), against w/w0 for
// w0 in rad/s.
//
// Decimation by g > 1: the kept bins are split into consecutive groups of g,
// the first starting at bin 0 (the last may be shorter), and each group gives
// one entry: magnitude = the largest |X| in the group, ratio = the ratio of the
// bin holding it (the lowest such bin if several tie). So a spectral line keeps
// its height and its frequency to within the group's width.
//
// REQUIRES nothing of the caller; every condition is checked: qd non-empty,
// at most INT_MAX samples, every value finite; dt and w0 finite and > 0;
// ValidateSpectrumOptions(options) OK. A violated condition gives
// InvalidArgument naming it.
absl::StatusOr<Spectrum> VelocitySpectrum(absl::Span<const double> qd, double dt, double w0,
                                          const SpectrumOptions& options);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_SPECTRUM_H_
