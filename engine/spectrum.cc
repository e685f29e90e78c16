#include "engine/spectrum.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstddef>
#include <limits>
#include <numbers>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/types/span.h"
#include "engine/dft.h"

namespace clpsweep::engine {

absl::Status ValidateSpectrumOptions(const SpectrumOptions& options) {
  if (!std::isfinite(options.f_max) || options.f_max <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("spectrum: f_max = ", options.f_max, " must be finite and > 0"));
  }
  if (options.decimation < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("spectrum: decimation = ", options.decimation, " must be at least 1"));
  }
  return absl::OkStatus();
}

absl::StatusOr<Spectrum> VelocitySpectrum(absl::Span<const double> qd, double dt, double w0,
                                          const SpectrumOptions& options) {
  if (absl::Status s = ValidateSpectrumOptions(options); !s.ok()) return s;
  if (qd.empty()) return absl::InvalidArgumentError("spectrum: no samples");
  // RealDft indexes with int.
  if (qd.size() > static_cast<size_t>(std::numeric_limits<int>::max())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "spectrum: ", qd.size(), " samples is more than ", std::numeric_limits<int>::max()));
  }
  if (!std::isfinite(dt) || dt <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("spectrum: dt = ", dt, " must be finite and > 0"));
  }
  if (!std::isfinite(w0) || w0 <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("spectrum: w0 = ", w0, " must be finite and > 0"));
  }
  for (size_t n = 0; n < qd.size(); ++n) {
    if (!std::isfinite(qd[n])) {
      return absl::InvalidArgumentError(
          absl::StrCat("spectrum: qd[", n, "] = ", qd[n], " is not finite"));
    }
  }

  const double count = static_cast<double>(qd.size());
  const double record_s = count * dt;
  // Two bins past the last one kept, so that the f_max test below still
  // sees where the kept range ends.
  const double last_kept = options.f_max * w0 * record_s / (2 * std::numbers::pi);
  const size_t max_bins =
      last_kept < static_cast<double>(qd.size()) ? static_cast<size_t>(last_kept) + 2 : qd.size();
  const std::vector<std::complex<double>> half = RealDft(qd, max_bins);
  // One formula for the test against f_max and the stored value, so a stored
  // ratio is never above f_max.
  const auto bin_ratio = [record_s, w0](size_t m) {
    return (2 * std::numbers::pi * static_cast<double>(m)) / record_s / w0;
  };
  // bin_ratio is non-decreasing in m (each operation is monotone under
  // rounding), so the first bin past f_max ends the kept range.
  size_t kept = 0;
  while (kept < half.size() && bin_ratio(kept) <= options.f_max) ++kept;

  Spectrum spectrum;
  spectrum.dc = std::abs(half[0]) / count;
  const size_t group = static_cast<size_t>(options.decimation);
  const size_t entries = (kept + group - 1) / group;
  spectrum.ratio.reserve(entries);
  spectrum.magnitude.reserve(entries);
  for (size_t first = 0; first < kept; first += group) {
    const size_t last = std::min(first + group, kept);
    size_t best = first;
    double best_magnitude = std::abs(half[first]) / count;
    for (size_t m = first + 1; m < last; ++m) {
      const double magnitude = std::abs(half[m]) / count;
      // Strictly greater: a tie keeps the lowest bin.
      if (magnitude > best_magnitude) {
        best = m;
        best_magnitude = magnitude;
      }
    }
    spectrum.ratio.push_back(bin_ratio(best));
    spectrum.magnitude.push_back(best_magnitude);
  }
  return spectrum;
}

}  // namespace clpsweep::engine
