// Fuzzes the two-column CSV reader (client/csv.h, `clpsweep analyze boxdim
// --input`) with any bytes: no crash, no undefined behaviour; what it
// accepts is two columns of finite numbers, and a refusal is one bounded line.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/strings/string_view.h"
#include "client/csv.h"

namespace {

[[noreturn]] void Fail(const std::string& what) {
  std::fprintf(stderr, "fuzz_csv: %s\n", what.c_str());
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  const absl::StatusOr<clpsweep::client::XyData> xy = clpsweep::client::ParseXyCsv(text);
  if (!xy.ok()) {
    const absl::string_view message = xy.status().message();
    if (message.size() > 256) Fail("a refusal of " + std::to_string(message.size()) + " bytes");
    if (message.find('\n') != absl::string_view::npos) Fail("a refusal of more than one line");
    return 0;
  }
  if (xy->x.empty() || xy->x.size() != xy->y.size()) Fail("columns of unequal or no length");
  for (size_t i = 0; i < xy->x.size(); ++i) {
    if (!std::isfinite(xy->x[i]) || !std::isfinite(xy->y[i])) Fail("a non-finite value accepted");
  }
  return 0;
}
