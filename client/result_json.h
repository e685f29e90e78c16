// JSON views of engine results, for `clpsweep simulate --json` and friends.
#ifndef CLPSWEEP_CLIENT_RESULT_JSON_H_
#define CLPSWEEP_CLIENT_RESULT_JSON_H_

#include "engine/boxdim.h"
#include "engine/point.h"
#include "nlohmann/json.hpp"

namespace clpsweep::client {

// The point's metrics: status, error, dim_c / dc / drift per joint (arrays
// of k numbers, null where not computed), dim_l with lambda1 and lambda2,
// tracking_error_max, mu_min / mu_mean / mu_max, per-joint box counts and
// fits. With `full`, the spectra, phase planes and response bands too.
// Numbers print so that they read back to the same double.
nlohmann::json PointResultToJson(const engine::PointSpec& spec, const engine::PointResult& result,
                                 bool full);

// LYAPUNOV: the exponents per step, per second and per cycle, the block
// spread per second, Kaplan-Yorke, m and the blocks; with `full`, the
// convergence curve per second. Inside PointResultToJson as "lyapunov".
nlohmann::json LyapunovToJson(const engine::PointSpec& spec,
                              const engine::LyapunovResult& lyapunov, bool full);

// dim_c, r2 and the (j, eps, count) list.
nlohmann::json BoxDimensionToJson(const engine::BoxDimension& dim);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_RESULT_JSON_H_
