// The sweep presets shipped in presets/ (one JSON spec per figure or table
// of the paper, each with a quick variant), compiled into the client so that
// `run --preset` works from any directory.
#ifndef CLPSWEEP_CLIENT_PRESETS_H_
#define CLPSWEEP_CLIENT_PRESETS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace clpsweep::client {

// The spec text of preset `name` (its quick variant when `quick`);
// NOT_FOUND listing the presets there are.
absl::StatusOr<std::string> PresetSpec(absl::string_view name, bool quick);

// fig3, fig4, doublet, noise, spectra, dclaw.
std::vector<std::string> PresetNames();

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_PRESETS_H_
