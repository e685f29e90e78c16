// The Fig. 4 companion: the largest Lyapunov exponent of the control loop
// against r, one curve per robot (client/plot.h's contract: the extension
// picks PNG or SVG, the picture appears whole or not at all, holes are
// never drawn as zeros).
#ifndef CLPSWEEP_CLIENT_LYAPUNOV_PLOT_H_
#define CLPSWEEP_CLIENT_LYAPUNOV_PLOT_H_

#include <string>

#include "absl/status/status.h"
#include "clpsweep/v1/clpsweep.pb.h"

namespace clpsweep::client::plot {

// lambda_1 (1/s) against the surfaces' x axis (r, m), one curve per series
// (robot), with bars of +- its spread over blocks where `lyap_max_std` has
// the series' twin (same label and x), each point's marker its regime (0
// PERIODIC filled circle, 1 UNSETTLED open circle, 2 CHAOTIC filled square)
// where `regime` has one, and a line at lambda_1 = 0, the border of chaos.
// Every surface must be over one axis; INVALID_ARGUMENT otherwise.
absl::Status LargestLyapunovExponent(const v1::Surface& lyap_max, const v1::Surface& lyap_max_std,
                                     const v1::Surface& regime, const std::string& out_path);

}  // namespace clpsweep::client::plot

#endif  // CLPSWEEP_CLIENT_LYAPUNOV_PLOT_H_
