#include "engine/version.h"

namespace clpsweep::engine {

// Bump the numeric suffix with every change to a produced number.
absl::string_view EngineVersion() { return "clpsweep-engine/5"; }

}  // namespace clpsweep::engine
