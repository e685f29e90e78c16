// Sweep files: the hand-written JSON form of a clpsweep.v1.SweepSpec that
// `clpsweep submit` reads, described key by key in docs/SWEEP-FORMAT.md.
//
// The parser is strict: an unknown key, a value of the wrong type, a float
// where an integer is needed or a malformed axis is an error, never ignored
// or guessed at. It only checks structure and types; whether the values make
// a runnable sweep (rho > 0, a reachable circle, a step > 0...) is for the
// coordinator, which validates every point of the grid.
#ifndef CLPSWEEP_CLIENT_SWEEP_FILE_H_
#define CLPSWEEP_CLIENT_SWEEP_FILE_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "nlohmann/json.hpp"

namespace clpsweep::client {

// Parses a sweep spec in the JSON format of docs/SWEEP-FORMAT.md (JSON, plus
// `//` and `/* */` comments). On error: InvalidArgument listing every problem
// found, in file order, each as "PATH: REASON" (e.g. "r.step: expected a
// number, got string \"0.5\"") joined with "; " (after 20, "and N more
// problems"); no partial result is ever returned.
//
// Fields are set only when the file gives them (an empty `resolvers`,
// `analyses` or unset `w0` included), so the coordinator applies its
// defaults to the rest.
absl::StatusOr<v1::SweepSpec> ParseSweepJson(absl::string_view text);

// Reads the file at `path` and parses it. ReadFile's errors (common/file.h:
// NotFound, PermissionDenied, ...) naming the path; InvalidArgument
// as ParseSweepJson, its message prefixed with "PATH: ".
absl::StatusOr<v1::SweepSpec> ReadSweepFile(const std::string& path);

// The spec in the same format, in its canonical spelling (every axis an
// object, enums by their short names, only the fields that are set), so
// that ParseSweepJson(SweepSpecToJson(spec).dump()) gives back `spec` for
// any spec that ParseSweepJson could have produced. For showing a stored
// sweep as a file a user can edit and submit again.
nlohmann::ordered_json SweepSpecToJson(const v1::SweepSpec& spec);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_SWEEP_FILE_H_
