// Fuzzes the sweep-file parser (client/sweep_file.h) with any bytes: no
// crash, no undefined behaviour, a refusal of bounded size, and what it
// accepts writes back (SweepSpecToJson) as a file that parses to the same
// message, as sweep_file.h promises.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/strings/string_view.h"
#include "client/sweep_file.h"
#include "google/protobuf/util/message_differencer.h"

namespace {

[[noreturn]] void Fail(const std::string& what) {
  std::fprintf(stderr, "fuzz_sweep_file: %s\n", what.c_str());
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const absl::string_view text(reinterpret_cast<const char*>(data), size);
  const absl::StatusOr<clpsweep::v1::SweepSpec> spec = clpsweep::client::ParseSweepJson(text);
  if (!spec.ok()) {
    // At most 20 problems are listed, each naming its path and a cut
    // excerpt of the value.
    if (spec.status().message().size() > 64 * 1024) {
      Fail("a refusal of " + std::to_string(spec.status().message().size()) + " bytes");
    }
    return 0;
  }
  const std::string written = clpsweep::client::SweepSpecToJson(*spec).dump();
  const absl::StatusOr<clpsweep::v1::SweepSpec> again = clpsweep::client::ParseSweepJson(written);
  if (!again.ok()) Fail("the spec written back does not parse: " + std::string(again.status().message()));
  if (!google::protobuf::util::MessageDifferencer::Equals(*spec, *again)) {
    Fail("the spec written back parses to another message: " + written);
  }
  return 0;
}
