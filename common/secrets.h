// Bearer tokens, read from files or the environment (TLS material is read
// with ReadFile, common/file.h).
#ifndef CLPSWEEP_COMMON_SECRETS_H_
#define CLPSWEEP_COMMON_SECRETS_H_

#include <string>

#include "absl/status/statusor.h"

namespace clpsweep {

// The token from `file` when non-empty (surrounding whitespace stripped),
// else from the environment variable `env`. NOT_FOUND when neither gives
// one, naming both; INVALID_ARGUMENT for a token shorter than 16 characters
// or holding whitespace or control characters.
absl::StatusOr<std::string> ReadToken(const std::string& file, const char* env);

// A fresh random token (32 bytes from the system's CSPRNG, hex).
std::string RandomToken();

// Compares in time independent of where the strings differ.
bool TokensEqual(const std::string& a, const std::string& b);

}  // namespace clpsweep

#endif  // CLPSWEEP_COMMON_SECRETS_H_
