// The word a typo most likely meant, for "did you mean" hints: in sweep
// files (an unknown key) and on the command line (an unknown command).
#ifndef CLPSWEEP_CLIENT_CLOSEST_H_
#define CLPSWEEP_CLIENT_CLOSEST_H_

#include <string>

#include "absl/strings/string_view.h"
#include "absl/types/span.h"

namespace clpsweep::client {

// Optimal string alignment distance (edits, with adjacent transpositions
// counting one: "cylces" is one from "cycles"), ignoring ASCII case.
int EditDistance(absl::string_view a, absl::string_view b);

// The candidate a typo most likely meant, or "" when none is near: the
// closest within one edit (two for words of four letters or more), else the
// only candidate that contains the word ("lambda" -> "dls_lambda").
std::string Closest(absl::string_view word, absl::Span<const absl::string_view> candidates);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_CLOSEST_H_
