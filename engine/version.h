// The engine's version, which keys the service's result cache.
#ifndef CLPSWEEP_ENGINE_VERSION_H_
#define CLPSWEEP_ENGINE_VERSION_H_

#include "absl/strings/string_view.h"

namespace clpsweep::engine {

// Changes whenever the numbers the engine produces change, for any input:
// a point cached under one version is never served to another. The test
// engine/point_test.cc pins a fingerprint of a reference point's results to
// this string, so a numeric change that forgets to bump it fails the tests.
absl::string_view EngineVersion();

}  // namespace clpsweep::engine

#endif  // CLPSWEEP_ENGINE_VERSION_H_
