// A message's bytes with its maps written in key order, so that two equal
// messages have equal bytes (protobuf's default order of map entries is
// unspecified): for comparing messages in tests and benchmarks.
#ifndef CLPSWEEP_PROTO_DETERMINISTIC_H_
#define CLPSWEEP_PROTO_DETERMINISTIC_H_

#include <string>

#include "google/protobuf/io/coded_stream.h"
#include "google/protobuf/io/zero_copy_stream_impl_lite.h"
#include "google/protobuf/message.h"

namespace clpsweep::wire {

inline std::string DeterministicBytes(const google::protobuf::Message& message) {
  std::string out;
  {
    google::protobuf::io::StringOutputStream stream(&out);
    google::protobuf::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    message.SerializeToCodedStream(&coded);
  }  // the stream flushes into `out` here
  return out;
}

}  // namespace clpsweep::wire

#endif  // CLPSWEEP_PROTO_DETERMINISTIC_H_
