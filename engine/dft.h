// Discrete Fourier transforms of real sequences, through FFTW.
//
// Thread safety: every function here may be called from many threads at once
// (plan creation, which FFTW does not allow concurrently, is serialised inside).
// Plans are made with FFTW_ESTIMATE, never measured, and the choice of method
// below is a function of the length and the bins asked for alone, so the same
// call gives the same bits in every run and on every thread.
#ifndef CLPSWEEP_ENGINE_DFT_H_
#define CLPSWEEP_ENGINE_DFT_H_

#include <complex>
#include <cstdint>
#include <vector>

#include "absl/types/span.h"

namespace clpsweep::engine {

// The non-negative half of the DFT of x, unnormalised:
//   out[m] = sum_{n=0}^{N-1} x[n] exp(-2 pi i m n / N),  m = 0 .. N/2,
// so out.size() == N/2 + 1. The other half is the complex conjugate mirror.
// Only bins m = 0 .. min(max_bins, N/2) are returned: callers that need the
// low bins of a long record (the spectra keep w/w0 <= 10 of a million
// samples) do not hold the whole half spectrum.
//
// Method. FFTW's real transform of length N, unless N has a prime factor
// above kChirpZPrimeAbove and few bins are asked for: FFTW then takes its
// prime-size paths (Rader's algorithm), 2.5-10 times slower than for a
// smooth length near N (the default record's N = 2 * 3 * 174533: 22 ms
// against 5 ms). Those bins come from Bluestein's chirp-z transform instead,
// exact but for rounding, through FFTs of a 7-smooth length just above N/2
// + 2 bins (an even N) or N + bins (an odd one). The two agree to within
// rounding (dft_test); their bits differ, so which one a call takes is part
// of its result.
// REQUIRES: !x.empty(), x.size() <= INT_MAX.
std::vector<std::complex<double>> RealDft(absl::Span<const double> x,
                                          size_t max_bins = static_cast<size_t>(-1));

namespace dft_internal {

// Lengths from which the chirp-z transform is considered, and the prime
// factor above which it is taken (when at most a quarter of the transformed
// sequence's bins are asked for). Set on the record lengths of 500 to 3,000
// cycles at the defaults: those with a prime factor above 1,000 take 0.4-0.6
// of FFTW's time by the chirp-z transform (BM_KeptBins); for 1,500 cycles'
// (largest factor 79) the transforms it would need cost 1.5 times FFTW's.
inline constexpr int64_t kChirpZMinLength = 4096;
inline constexpr int64_t kChirpZPrimeAbove = 1000;

// True when RealDft computes `bins` bins (m = 0 .. bins-1) of a length-n
// record by the chirp-z transform.
bool UsesChirpZ(int64_t n, int64_t bins);

// Bins 0 .. min(bins, N/2 + 1) - 1 by FFTW's real transform alone: the
// reference the chirp-z transform is tested against.
std::vector<std::complex<double>> RealDftByFftw(absl::Span<const double> x, size_t bins);

}  // namespace dft_internal

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_DFT_H_
