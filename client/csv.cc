#include "client/csv.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/file.h"

namespace clpsweep::client {
namespace {

bool ParseDouble(absl::string_view field, double* value) {
  field = absl::StripAsciiWhitespace(field);
  if (field.empty()) return false;
  if (field.front() == '+') field.remove_prefix(1);
  const char* end = field.data() + field.size();
  auto [ptr, ec] = std::from_chars(field.data(), end, *value);
  return ec == std::errc() && ptr == end;
}

// A line as a refusal quotes it: its first 40 bytes (never cut inside a
// UTF-8 character) with control characters as \xHH, so that a refusal is
// one short line whatever the file holds.
std::string Excerpt(absl::string_view line) {
  constexpr size_t kMaxBytes = 40;
  size_t n = std::min(line.size(), kMaxBytes);
  while (n > 0 && n < line.size() && (static_cast<unsigned char>(line[n]) & 0xC0) == 0x80) --n;
  std::string out;
  for (char c : line.substr(0, n)) {
    const unsigned char u = static_cast<unsigned char>(c);
    if (u < 0x20 || u == 0x7f) {
      absl::StrAppend(&out, "\\x", absl::Hex(u, absl::kZeroPad2));
    } else {
      out.push_back(c);
    }
  }
  if (n < line.size()) out += "...";
  return out;
}

}  // namespace

absl::StatusOr<XyData> ParseXyCsv(absl::string_view text) {
  XyData data;
  bool first = true;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (absl::StripAsciiWhitespace(line).empty()) continue;
    std::vector<absl::string_view> fields = absl::StrSplit(line, ',');
    double x = 0, y = 0;
    const bool numeric_first = ParseDouble(fields[0], &x);
    if (first && !numeric_first) {  // a header line
      first = false;
      continue;
    }
    first = false;
    if (fields.size() != 2) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number, ": expected 2 fields, got ", fields.size()));
    }
    if (!numeric_first || !ParseDouble(fields[1], &y)) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number, ": not a number in '", Excerpt(line), "'"));
    }
    if (!std::isfinite(x) || !std::isfinite(y)) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number, ": non-finite value in '", Excerpt(line), "'"));
    }
    data.x.push_back(x);
    data.y.push_back(y);
  }
  if (data.x.empty()) return absl::InvalidArgumentError("no data rows");
  return data;
}

absl::StatusOr<XyData> ReadXyCsv(const std::string& path) {
  absl::StatusOr<std::string> text = ReadFile(path);
  if (!text.ok()) return text.status();
  absl::StatusOr<XyData> data = ParseXyCsv(*text);
  if (!data.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", data.status().message()));
  }
  return data;
}

std::string CsvField(absl::string_view text) {
  if (text.find_first_of(",\"\n\r") == absl::string_view::npos) return std::string(text);
  std::string out = "\"";
  for (char c : text) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

std::string CsvRow(const std::vector<std::string>& fields) {
  std::string out;
  for (size_t i = 0; i < fields.size(); ++i) {
    if (i > 0) out += ',';
    out += CsvField(fields[i]);
  }
  return out + "\n";
}

}  // namespace clpsweep::client
