// The frequency-response estimate of docs/MODEL.md section 5, shared by the doublet and
// the white-noise experiments: an H1 estimator averaged over log-spaced
// frequency bands of one whole-record DFT.
//
// Averaging over neighbouring bins of a single DFT, rather than over segments
// (Welch), keeps the record's full length for resolution, so the lowest bands
// reach down to 2 pi / T_record, where the drift that the fits of (21) look for
// lives.
//
// Thread safety: the functions here keep no state and may run concurrently,
// inside OpenMP regions included; they neither throw nor log. The same inputs
// give the same bits on every call.
#ifndef CLPSWEEP_ENGINE_FREQRESP_H_
#define CLPSWEEP_ENGINE_FREQRESP_H_

#include <complex>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace clpsweep::engine {

// How G is estimated in a band (docs/MODEL.md sections 5 and 3c).
enum class ResponseEstimatorKind {
  // G = sum conj(DX) DQ / sum |DX|^2: the part of dq linear in dx, with its
  // phase; what is uncorrelated with dx averages out.
  kH1,
  // |G| = sqrt(sum |DQ|^2 / sum |DX|^2), real and >= 0: the power ratio,
  // which counts every part of dq (uncorrelated ones too), with no phase.
  kPowerRatio,
};
absl::string_view ResponseEstimatorName(ResponseEstimatorKind kind);  // "H1", "POWER_RATIO"
absl::StatusOr<ResponseEstimatorKind> ParseResponseEstimator(absl::string_view name);  // any case

struct ResponseOptions {
  // Number of log-spaced bands between the lower edge and w_max.
  int bands = 200;
  // Upper end of the analysed range, rad/s. Bins above the Nyquist frequency
  // pi / dt do not exist, so bands beyond it come out empty (and are skipped).
  double w_max = 100.0;
  ResponseEstimatorKind estimator = ResponseEstimatorKind::kH1;
  // Lower edge of the bands, rad/s; bins below it are not used. 0: the
  // lowest nonzero bin, 2 pi / (N dt).
  double w_min = 0.0;
};

// InvalidArgument unless bands >= 1, w_max is finite and > 0, and w_min is
// finite, >= 0 and below w_max.
absl::Status ValidateResponseOptions(const ResponseOptions& options);

// One band of the estimate.
struct ResponseBand {
  // The mean of the frequencies of the band's bins, rad/s.
  double w = 0;
  // G over the band's bins by the estimator: H1's complex ratio, or the
  // power ratio's magnitude (imaginary part 0); the unit is that of dq per
  // unit of dx (rad/m in the experiments).
  std::complex<double> g;
  // How many DFT bins the band averages (>= 1).
  int bins = 0;
};

// Estimates the response of dq to dx.
//
// dx: the excitation samples; dq: the response (perturbed minus nominal joint
// angle); both of length N, sampled every dt seconds from the same instant.
// DX and DQ are the DFTs over the whole record, bin m at
// w_m = 2 pi m / (N dt), m = 1 .. N/2 (the DC bin is never used).
//
// Band assignment, with lo = 2 pi / (N dt), the lower edge e_0 = w_min (lo
// when w_min is 0), ratio = w_max / e_0 and B = options.bands: the band edges
// are e_j = e_0 * ratio^(j / B), j = 0 .. B, i.e. logspace(e_0, w_max,
// B + 1). Because w_m / lo = m exactly, bin m is assigned through its index
// alone:
//   bin m is used iff e_0 <= w_m = lo * m <= w_max, and then it belongs to
//   band b = min(B - 1, floor(B * (ln(m) - ln(e_0 / lo)) / ln(ratio))),
// which is e_b <= w_m < e_{b+1} for every band but the last, which is closed
// at w_max (a bin lying exactly on an interior edge may fall either side, the
// same way every time). With w_min = 0, bin 1 always lands in band 0.
//
// A band is skipped (absent from the result) when it holds no bins, when
// sum |DX|^2 over its bins is 0 (the excitation has no energy there), or when
// G is not finite (possible only through overflow for inputs near DBL_MAX).
// The bands that remain are returned in increasing w, each w within
// [lo, w_max]. Low bands narrower than the bin spacing hold one bin each, and
// the empty ones between them are skipped, so the result may have fewer than
// B entries (and is empty if dx is all zeros).
//
// InvalidArgument when the options are invalid, dx and dq differ in length,
// N < 4, dt is not finite and > 0, any sample is not finite, or
// w_max <= lo (the range holds no band).
absl::StatusOr<std::vector<ResponseBand>> EstimateResponse(absl::Span<const double> dx,
                                                           absl::Span<const double> dq, double dt,
                                                           const ResponseOptions& options);

// EstimateResponse for one excitation and several responses (a point's
// joints): dx's transform is made once, in Create, which validates dx, dt
// and the options as EstimateResponse does; Estimate gives, bit for bit,
// what EstimateResponse(dx, dq, dt, options) would.
class ResponseEstimator {
 public:
  static absl::StatusOr<ResponseEstimator> Create(absl::Span<const double> dx, double dt,
                                                  const ResponseOptions& options);
  // InvalidArgument when dq differs from dx in length or is not finite.
  absl::StatusOr<std::vector<ResponseBand>> Estimate(absl::Span<const double> dq) const;

 private:
  ResponseEstimator() = default;

  size_t samples_ = 0;
  double lo_ = 0;          // 2 pi / (N dt)
  int64_t first_bin_ = 1;  // the lowest bin at or above w_min
  size_t max_bins_ = 0;
  ResponseOptions options_;
  std::vector<std::complex<double>> spectrum_x_;  // DX, bins 0 .. max_bins_
};

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_FREQRESP_H_
