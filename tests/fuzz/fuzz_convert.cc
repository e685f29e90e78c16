// Fuzzes the wire-to-domain converters (proto/convert.h) as the coordinator
// meets them, and what they feed: byte 0 picks the message, the rest is its
// wire encoding.
//   0: a SweepSpec, through SweepFromProto and, when accepted, the engine's
//      expansion (ExpandSweep; ExpandSweepAtR at r values taken from it)
//      under small limits, as SubmitSweep and ExtendSweep run them;
//   1: a PointResult, through PointResultFromProto and, when accepted, back
//      to the wire and in again: the same bits (Fingerprint);
//   2: a CompleteJobRequest, each result as in 1, as CompleteJob meets them;
//   3: a SweepSpec and PointCoordinates (the rest split at byte 1's
//      length), through PointSpecFromProto, as a worker and `clpsweep point`
//      meet them.
// No crash and no undefined behaviour; every refusal is INVALID_ARGUMENT,
// bounded in size.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "engine/fingerprint.h"
#include "google/protobuf/stubs/logging.h"
#include "engine/sweep.h"
#include "proto/convert.h"

namespace {

namespace v1 = clpsweep::v1;
namespace engine = clpsweep::engine;
namespace wire = clpsweep::wire;

[[noreturn]] void Fail(const std::string& what) {
  std::fprintf(stderr, "fuzz_convert: %s\n", what.c_str());
  std::abort();
}

// Inputs with bytes that are not UTF-8 in string fields are common here;
// protobuf's complaint about each is noise.
const bool kProtobufQuiet = [] {
  google::protobuf::SetLogHandler(nullptr);
  return true;
}();

void CheckRefusal(const absl::Status& status, const char* what) {
  if (status.ok()) return;
  if (status.code() != absl::StatusCode::kInvalidArgument) {
    Fail(std::string(what) + " refused with " + status.ToString());
  }
  if (status.message().size() > 64 * 1024) {
    Fail(std::string(what) + " refused with a message of " +
         std::to_string(status.message().size()) + " bytes");
  }
}

void Sweep(const v1::SweepSpec& spec) {
  const absl::StatusOr<engine::SweepSpec> sweep = wire::SweepFromProto(spec);
  CheckRefusal(sweep.status(), "SweepFromProto");
  if (!sweep.ok()) return;
  engine::SweepLimits limits;
  limits.max_points = 512;
  const absl::StatusOr<std::vector<engine::SweepPoint>> points =
      engine::ExpandSweep(*sweep, limits);
  CheckRefusal(points.status(), "ExpandSweep");
  std::vector<double> r(spec.r().values().begin(), spec.r().values().end());
  if (r.size() > 8) r.resize(8);
  for (double& v : r) v += 0.125;
  std::vector<int> robots;
  for (int i = 0; i < spec.robots_size() && i < 3; ++i) robots.push_back(spec.robots_size() - 1 - i);
  CheckRefusal(engine::ExpandSweepAtR(*sweep, robots, r, 1000, limits).status(), "ExpandSweepAtR");
}

void Result(const v1::PointResult& in) {
  const absl::StatusOr<engine::PointResult> result = wire::PointResultFromProto(in);
  CheckRefusal(result.status(), "PointResultFromProto");
  if (!result.ok()) return;
  v1::PointResult out;
  wire::PointResultToProto(*result, &out);
  const absl::StatusOr<engine::PointResult> again = wire::PointResultFromProto(out);
  if (!again.ok()) Fail("a result written back is refused: " + again.status().ToString());
  if (engine::Fingerprint(*again) != engine::Fingerprint(*result)) {
    Fail("a result written back reads as other bits");
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const char* bytes = reinterpret_cast<const char*>(data) + 1;
  const int length = static_cast<int>(size - 1);
  switch (data[0] % 4) {
    case 0: {
      v1::SweepSpec spec;
      if (spec.ParseFromArray(bytes, length)) Sweep(spec);
      break;
    }
    case 1: {
      v1::PointResult result;
      if (result.ParseFromArray(bytes, length)) Result(result);
      break;
    }
    case 2: {
      v1::CompleteJobRequest request;
      if (!request.ParseFromArray(bytes, length)) break;
      for (const v1::PointResult& result : request.results()) Result(result);
      break;
    }
    case 3: {
      if (length < 1) break;
      const int split = std::min(static_cast<int>(static_cast<uint8_t>(bytes[0])), length - 1);
      v1::SweepSpec spec;
      v1::PointCoordinates at;
      if (!spec.ParseFromArray(bytes + 1, split) ||
          !at.ParseFromArray(bytes + 1 + split, length - 1 - split)) {
        break;
      }
      const absl::StatusOr<engine::PointSpec> point = wire::PointSpecFromProto(spec, at);
      CheckRefusal(point.status(), "PointSpecFromProto");
      if (point.ok()) engine::ValidatePointSpec(*point).IgnoreError();
      break;
    }
  }
  return 0;
}
