#include "engine/freqresp.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "engine/dft.h"

namespace clpsweep::engine {
namespace {

// Running sums of one band. The real and imaginary parts are kept apart and
// multiplied out by hand so that the numerator and the denominator round the
// same way: with dq = c dx for a power of two c, G is c exactly.
struct BandSums {
  int64_t bin_sum = 0;  // sum of m, exact
  int bins = 0;
  double cross_re = 0;  // sum Re(conj(DX) DQ)
  double cross_im = 0;  // sum Im(conj(DX) DQ)
  double power = 0;     // sum |DX|^2
  double power_q = 0;   // sum |DQ|^2
};

void Flush(const BandSums& sums, double lo, ResponseEstimatorKind kind,
           std::vector<ResponseBand>& out) {
  if (sums.bins == 0 || sums.power == 0) return;
  const std::complex<double> g =
      kind == ResponseEstimatorKind::kH1
          ? std::complex<double>(sums.cross_re / sums.power, sums.cross_im / sums.power)
          : std::complex<double>(std::sqrt(sums.power_q / sums.power), 0.0);
  if (!std::isfinite(g.real()) || !std::isfinite(g.imag())) return;
  const double mean_bin = static_cast<double>(sums.bin_sum) / sums.bins;
  out.push_back(ResponseBand{.w = lo * mean_bin, .g = g, .bins = sums.bins});
}

bool AllFinite(absl::Span<const double> x) {
  return std::all_of(x.begin(), x.end(), [](double v) { return std::isfinite(v); });
}

}  // namespace

absl::string_view ResponseEstimatorName(ResponseEstimatorKind kind) {
  switch (kind) {
    case ResponseEstimatorKind::kH1:
      return "H1";
    case ResponseEstimatorKind::kPowerRatio:
      return "POWER_RATIO";
  }
  return "UNKNOWN";
}

absl::StatusOr<ResponseEstimatorKind> ParseResponseEstimator(absl::string_view name) {
  const std::string upper = absl::AsciiStrToUpper(name);
  if (upper == "H1") return ResponseEstimatorKind::kH1;
  if (upper == "POWER_RATIO") return ResponseEstimatorKind::kPowerRatio;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown response estimator '", name, "' (expected H1 or POWER_RATIO)"));
}

absl::Status ValidateResponseOptions(const ResponseOptions& options) {
  if (options.bands < 1) {
    return absl::InvalidArgumentError("response bands must be >= 1");
  }
  if (!std::isfinite(options.w_max) || options.w_max <= 0) {
    return absl::InvalidArgumentError("response w_max must be finite and > 0");
  }
  if (!std::isfinite(options.w_min) || options.w_min < 0 || options.w_min >= options.w_max) {
    return absl::InvalidArgumentError(
        absl::StrCat("response w_min must be finite, >= 0 and below w_max, got ", options.w_min));
  }
  if (options.estimator != ResponseEstimatorKind::kH1 &&
      options.estimator != ResponseEstimatorKind::kPowerRatio) {
    return absl::InvalidArgumentError("unknown response estimator");
  }
  return absl::OkStatus();
}

absl::StatusOr<ResponseEstimator> ResponseEstimator::Create(absl::Span<const double> dx, double dt,
                                                            const ResponseOptions& options) {
  if (absl::Status status = ValidateResponseOptions(options); !status.ok()) return status;
  if (dx.size() < 4) {
    return absl::InvalidArgumentError("a frequency response needs at least 4 samples");
  }
  if (!std::isfinite(dt) || dt <= 0) {
    return absl::InvalidArgumentError("dt must be finite and > 0");
  }
  if (!AllFinite(dx)) {
    return absl::InvalidArgumentError("excitation and response must be finite");
  }
  const int64_t n = static_cast<int64_t>(dx.size());
  const double lo = 2 * std::numbers::pi / (static_cast<double>(n) * dt);
  if (!(options.w_max > lo)) {
    return absl::InvalidArgumentError(
        "w_max must exceed the lowest nonzero bin frequency 2 pi / (N dt)");
  }
  ResponseEstimator estimator;
  estimator.samples_ = dx.size();
  estimator.lo_ = lo;
  estimator.first_bin_ = std::max<int64_t>(1, static_cast<int64_t>(std::ceil(options.w_min / lo)));
  estimator.options_ = options;
  // Only the bins up to w_max are used.
  estimator.max_bins_ =
      static_cast<size_t>(std::min(static_cast<double>(n / 2), std::floor(options.w_max / lo) + 1));
  estimator.spectrum_x_ = RealDft(dx, estimator.max_bins_);
  return estimator;
}

absl::StatusOr<std::vector<ResponseBand>> ResponseEstimator::Estimate(
    absl::Span<const double> dq) const {
  if (dq.size() != samples_) {
    return absl::InvalidArgumentError("excitation and response differ in length");
  }
  if (!AllFinite(dq)) {
    return absl::InvalidArgumentError("excitation and response must be finite");
  }
  const std::vector<std::complex<double>>& spectrum_x = spectrum_x_;
  const std::vector<std::complex<double>> spectrum_q = RealDft(dq, max_bins_);
  const double lo = lo_;
  const int bands = options_.bands;
  // The lower edge's offset from bin 1 in ln units (0 without w_min).
  const double lower_edge = options_.w_min > 0 ? options_.w_min : lo;
  const double log_offset = options_.w_min > 0 ? std::log(lower_edge / lo) : 0.0;
  const double log_ratio = std::log(options_.w_max / lower_edge);
  const ResponseEstimatorKind kind = options_.estimator;

  std::vector<ResponseBand> out;
  BandSums sums;
  int current_band = -1;
  // Bins arrive in increasing m and the band index never decreases with m, so
  // one pass with one band's sums at a time suffices: no per-band storage,
  // whatever options.bands is.
  const int64_t last = static_cast<int64_t>(spectrum_x.size()) - 1;
  for (int64_t m = first_bin_; m <= last && lo * static_cast<double>(m) <= options_.w_max; ++m) {
    const double position = bands * ((std::log(static_cast<double>(m)) - log_offset) / log_ratio);
    const int band = std::clamp(static_cast<int>(std::floor(position)), 0, bands - 1);
    if (band != current_band) {
      Flush(sums, lo, kind, out);
      sums = BandSums{};
      current_band = band;
    }
    const double xr = spectrum_x[m].real();
    const double xi = spectrum_x[m].imag();
    const double qr = spectrum_q[m].real();
    const double qi = spectrum_q[m].imag();
    sums.bin_sum += m;
    ++sums.bins;
    sums.cross_re += xr * qr + xi * qi;
    sums.cross_im += xr * qi - xi * qr;
    sums.power += xr * xr + xi * xi;
    sums.power_q += qr * qr + qi * qi;
  }
  Flush(sums, lo, kind, out);
  return out;
}

absl::StatusOr<std::vector<ResponseBand>> EstimateResponse(absl::Span<const double> dx,
                                                           absl::Span<const double> dq, double dt,
                                                           const ResponseOptions& options) {
  if (absl::Status status = ValidateResponseOptions(options); !status.ok()) return status;
  if (dx.size() != dq.size()) {
    return absl::InvalidArgumentError("excitation and response differ in length");
  }
  absl::StatusOr<ResponseEstimator> estimator = ResponseEstimator::Create(dx, dt, options);
  if (!estimator.ok()) return estimator.status();
  return estimator->Estimate(dq);
}

}  // namespace clpsweep::engine
