// Excitation signals of the frequency-response experiments (docs/MODEL.md section 5).
#ifndef CLPSWEEP_ENGINE_EXCITATION_H_
#define CLPSWEEP_ENGINE_EXCITATION_H_

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace clpsweep::engine {

enum class ExcitationKind { kNone, kDoublet, kWhiteNoise };

// The task-space channel of x_ref that the signal is added to.
enum class Channel { kX, kY };

struct ExcitationOptions {
  ExcitationKind kind = ExcitationKind::kNone;
  Channel channel = Channel::kX;
  // Doublet: +amplitude on [start, start + width), -amplitude on
  // [start + width, start + 2 width); m and s.
  double amplitude = 0.01;
  double doublet_start = 0.9;
  double doublet_width = 0.1;
  // White noise: i.i.d. N(0, sigma^2) per sample, m, from this seed.
  double sigma = 0.001;
  uint64_t seed = 1;
};

// InvalidArgument when an amplitude, sigma or time is not finite or not
// positive (the doublet start may be 0).
absl::Status ValidateExcitation(const ExcitationOptions& options);

// dx_n for n = 0 .. count - 1 at t_n = n dt (m); all zeros for kNone. The
// doublet's edges fall on samples round(t / dt). The noise comes from a
// 64-bit Mersenne Twister and a Box-Muller transform written out here, so it
// is the same sequence with every standard library.
// REQUIRES: ValidateExcitation(options).ok(), dt > 0, count >= 0.
std::vector<double> ExcitationSignal(const ExcitationOptions& options, double dt, int64_t count);

absl::string_view ExcitationKindName(ExcitationKind kind);  // "none", "doublet", "noise"
absl::StatusOr<ExcitationKind> ParseExcitationKind(absl::string_view name);
absl::string_view ChannelName(Channel channel);  // "x", "y"
absl::StatusOr<Channel> ParseChannel(absl::string_view name);

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_EXCITATION_H_
