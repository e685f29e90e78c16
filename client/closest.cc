#include "client/closest.h"

#include <algorithm>
#include <string>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"

namespace clpsweep::client {

int EditDistance(absl::string_view a_in, absl::string_view b_in) {
  const std::string a = absl::AsciiStrToLower(a_in), b = absl::AsciiStrToLower(b_in);
  std::vector<std::vector<int>> d(a.size() + 1, std::vector<int>(b.size() + 1));
  for (size_t i = 0; i <= a.size(); ++i) d[i][0] = static_cast<int>(i);
  for (size_t j = 0; j <= b.size(); ++j) d[0][j] = static_cast<int>(j);
  for (size_t i = 1; i <= a.size(); ++i) {
    for (size_t j = 1; j <= b.size(); ++j) {
      const int cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1]) {
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
      }
    }
  }
  return d[a.size()][b.size()];
}

std::string Closest(absl::string_view word, absl::Span<const absl::string_view> candidates) {
  if (word.empty()) return "";
  const int limit = word.size() >= 4 ? 2 : 1;
  int best = limit + 1;
  std::string best_name;
  for (absl::string_view c : candidates) {
    const int d = EditDistance(word, c);
    if (d < best) {
      best = d;
      best_name = std::string(c);
    }
  }
  if (!best_name.empty() || word.size() < 4) return best_name;
  std::string only;
  for (absl::string_view c : candidates) {
    if (absl::StrContains(absl::AsciiStrToLower(c), absl::AsciiStrToLower(word))) {
      if (!only.empty()) return "";
      only = std::string(c);
    }
  }
  return only;
}

}  // namespace clpsweep::client
