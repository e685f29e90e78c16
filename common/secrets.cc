#include "common/secrets.h"

#include <openssl/crypto.h>
#include <openssl/rand.h>

#include <cstdlib>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/file.h"

namespace clpsweep {

absl::StatusOr<std::string> ReadToken(const std::string& file, const char* env) {
  std::string token;
  std::string source;
  if (!file.empty()) {
    absl::StatusOr<std::string> contents = ReadFile(file);
    if (!contents.ok()) return contents.status();
    token = std::string(absl::StripAsciiWhitespace(*contents));
    source = file;
  } else if (const char* value = std::getenv(env); value != nullptr && *value != '\0') {
    token = std::string(absl::StripAsciiWhitespace(value));
    source = absl::StrCat("$", env);
  } else {
    return absl::NotFoundError(absl::StrCat("no token: give a token file or set ", env));
  }
  if (token.size() < 16) {
    return absl::InvalidArgumentError(
        absl::StrCat("the token from ", source, " is shorter than 16 characters"));
  }
  for (char c : token) {
    if (static_cast<unsigned char>(c) <= ' ' || c == 0x7f) {
      return absl::InvalidArgumentError(
          absl::StrCat("the token from ", source, " holds whitespace or control characters"));
    }
  }
  return token;
}

std::string RandomToken() {
  unsigned char bytes[32];
  RAND_bytes(bytes, sizeof bytes);
  std::string hex;
  for (unsigned char b : bytes) absl::StrAppendFormat(&hex, "%02x", b);
  return hex;
}

bool TokensEqual(const std::string& a, const std::string& b) {
  return a.size() == b.size() && CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

}  // namespace clpsweep
