// Whether a result a worker sends can be the result of the point it names:
// the one place that compares a result with its PointSpec, so that a field
// added to PointResult gets its check here.
#ifndef CLPSWEEP_SERVER_RESULT_CHECK_H_
#define CLPSWEEP_SERVER_RESULT_CHECK_H_

#include "absl/status/status.h"
#include "engine/point.h"

namespace clpsweep::server {

// OK when `result` has the shape engine::RunPoint(spec) gives, whatever its
// numbers: for OK, one joint per joint of the arm, q0 of that length (spec.q0
// itself when given), each analysis the spec asks for present and no other,
// with the array lengths the point implies (box counts j_min..j_max, the
// phase plane's decimated length, a spectrum no longer than the bins up to
// f_max, at most `bands` response bands; LYAPUNOV's k exponents, spreads,
// convergence rows and the point's scales); for SINGULAR and DIVERGED no
// joints and q0 of the arm's length; for FAILED no joints; an error exactly
// when the status is not OK. InvalidArgument naming the first mismatch
// otherwise (a hole in a surface stored as data is worse than a refusal).
absl::Status CheckResultFitsPoint(const engine::PointSpec& spec, const engine::PointResult& result);

}  // namespace clpsweep::server

#endif  // CLPSWEEP_SERVER_RESULT_CHECK_H_
