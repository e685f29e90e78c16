// A point's result as a person reads it: what `clpsweep point` prints
// unless --json is given.
#ifndef CLPSWEEP_CLIENT_POINT_TEXT_H_
#define CLPSWEEP_CLIENT_POINT_TEXT_H_

#include <string>

#include "nlohmann/json.hpp"

namespace clpsweep::client {

// A few lines from a point's JSON (client/result_json.h, with "index"):
//   point 4: 3R CLP, r = 1 m, rho = 0.1 m, w0 = 3 rad/s, 500 cycles
//   status OK, regime CHAOTIC after 700 transient cycles (not settled)
//   dim_L 2.53 (blocks 2.41 .. 2.66), lambda1 0.0123, lambda2 -0.0456
//   tracking error max 1.2e-09 m, manipulability 0.12 .. 0.34 (mean 0.2)
//   joint   dim_C  +-stderr     drift        DC
//       1   1.423    0.0123    0.0123   0.00456
// Numbers in 4 significant digits; `--json` has them whole. Fields a
// result lacks are shown as "-".
std::string PointText(const nlohmann::json& point);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_POINT_TEXT_H_
