// Discrete Fourier transforms of real sequences, through FFTW.
//
// Thread safety: every function here may be called from many threads at once
// (plan creation, which FFTW does not allow concurrently, is serialised inside).
// Plans are made with FFTW_ESTIMATE, never measured, so the same input gives
// the same bits in every run and on every thread.
#ifndef CLPSWEEP_ENGINE_DFT_H_
#define CLPSWEEP_ENGINE_DFT_H_

#include <complex>
#include <vector>

#include "absl/types/span.h"

namespace clpsweep::engine {

// The non-negative half of the DFT of x, unnormalised:
//   out[m] = sum_{n=0}^{N-1} x[n] exp(-2 pi i m n / N),  m = 0 .. N/2,
// so out.size() == N/2 + 1. The other half is the complex conjugate mirror.
// Only bins m = 0 .. min(max_bins, N/2) are returned: callers that need the
// low bins of a long record (the spectra keep w/w0 <= 10 of a million
// samples) do not hold the whole half spectrum. The bins returned are the
// same bits whatever max_bins.
// REQUIRES: !x.empty().
std::vector<std::complex<double>> RealDft(absl::Span<const double> x,
                                          size_t max_bins = static_cast<size_t>(-1));

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_DFT_H_
