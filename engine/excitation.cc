#include "engine/excitation.h"

#include <cmath>
#include <numbers>
#include <random>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"

namespace clpsweep::engine {

absl::Status ValidateExcitation(const ExcitationOptions& options) {
  auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  switch (options.kind) {
    case ExcitationKind::kNone:
      return absl::OkStatus();
    case ExcitationKind::kDoublet:
      if (!positive(options.amplitude)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "the doublet amplitude must be finite and > 0 m, got ", options.amplitude));
      }
      if (!std::isfinite(options.doublet_start) || options.doublet_start < 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            "the doublet start must be finite and >= 0 s, got ", options.doublet_start));
      }
      if (!positive(options.doublet_width)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "the doublet width must be finite and > 0 s, got ", options.doublet_width));
      }
      return absl::OkStatus();
    case ExcitationKind::kWhiteNoise:
      if (!positive(options.sigma)) {
        return absl::InvalidArgumentError(
            absl::StrCat("the noise sigma must be finite and > 0 m, got ", options.sigma));
      }
      return absl::OkStatus();
  }
  return absl::InvalidArgumentError("unknown excitation kind");
}

std::vector<double> ExcitationSignal(const ExcitationOptions& options, double dt, int64_t count) {
  std::vector<double> dx(count, 0.0);
  if (options.kind == ExcitationKind::kDoublet) {
    const int64_t a = std::llround(options.doublet_start / dt);
    const int64_t b = std::llround((options.doublet_start + options.doublet_width) / dt);
    const int64_t c = std::llround((options.doublet_start + 2 * options.doublet_width) / dt);
    for (int64_t n = a; n < c && n < count; ++n)
      dx[n] = n < b ? options.amplitude : -options.amplitude;
  } else if (options.kind == ExcitationKind::kWhiteNoise) {
    std::mt19937_64 bits(options.seed);
    // Uniform in (0, 1]: 53 random bits, shifted off zero so log() is finite.
    auto uniform = [&bits] { return (static_cast<double>(bits() >> 11) + 1.0) * 0x1.0p-53; };
    for (int64_t n = 0; n < count; n += 2) {
      const double radius = options.sigma * std::sqrt(-2.0 * std::log(uniform()));
      const double angle = 2.0 * std::numbers::pi * uniform();
      dx[n] = radius * std::cos(angle);
      if (n + 1 < count) dx[n + 1] = radius * std::sin(angle);
    }
  }
  return dx;
}

absl::string_view ExcitationKindName(ExcitationKind kind) {
  switch (kind) {
    case ExcitationKind::kNone:
      return "none";
    case ExcitationKind::kDoublet:
      return "doublet";
    case ExcitationKind::kWhiteNoise:
      return "noise";
  }
  return "unknown";
}

absl::StatusOr<ExcitationKind> ParseExcitationKind(absl::string_view name) {
  const std::string lower = absl::AsciiStrToLower(name);
  if (lower == "none") return ExcitationKind::kNone;
  if (lower == "doublet") return ExcitationKind::kDoublet;
  if (lower == "noise" || lower == "white_noise" || lower == "white-noise") {
    return ExcitationKind::kWhiteNoise;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown excitation '", name, "' (expected none, doublet or noise)"));
}

absl::string_view ChannelName(Channel channel) { return channel == Channel::kX ? "x" : "y"; }

absl::StatusOr<Channel> ParseChannel(absl::string_view name) {
  const std::string lower = absl::AsciiStrToLower(name);
  if (lower == "x") return Channel::kX;
  if (lower == "y") return Channel::kY;
  return absl::InvalidArgumentError(absl::StrCat("unknown channel '", name, "' (expected x or y)"));
}

}  // namespace clpsweep::engine
