// The sweep presets shipped in presets/ (one JSON spec per figure or table
// of the paper, each with a quick variant), compiled into the client so that
// `run --preset` works from any directory.
#ifndef CLPSWEEP_CLIENT_PRESETS_H_
#define CLPSWEEP_CLIENT_PRESETS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "clpsweep/v1/clpsweep.pb.h"

namespace clpsweep::client {

// The spec text of preset `name` (its quick variant when `quick`);
// NOT_FOUND listing the presets there are.
absl::StatusOr<std::string> PresetSpec(absl::string_view name, bool quick);

// fig3, fig4, doublet, noise, spectra, dclaw.
std::vector<std::string> PresetNames();

// The sweep a command runs: the spec file `spec_file`, or preset `preset`
// (its quick variant when `quick`). INVALID_ARGUMENT for both or neither,
// and for `quick` without a preset; the file's or the preset's errors.
absl::StatusOr<v1::SweepSpec> LoadSweepSpec(const std::string& spec_file, const std::string& preset,
                                            bool quick);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_PRESETS_H_
