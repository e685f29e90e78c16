// The pure formatters of the commands that talk to a coordinator: a sweep's
// status, its export as CSV or JSON, a surface and the fit table as text,
// CSV or JSON. No connection, no I/O: what they return is what is printed.
#ifndef CLPSWEEP_CLIENT_FORMATS_H_
#define CLPSWEEP_CLIENT_FORMATS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/queries.h"
#include "clpsweep/v1/clpsweep.pb.h"
#include "nlohmann/json.hpp"

namespace clpsweep::client {

// "DONE", "RUNNING", ... (the enum's name without its prefix).
std::string StateName(v1::SweepState state);

// Whether a sweep in `state` has ended (done, cancelled or failed).
bool Final(v1::SweepState state);

// A sweep's status as a JSON object, the proto's field names as keys.
nlohmann::json StatusJson(const v1::SweepStatus& s);

// One row per point; the axis columns, status, then the metrics with one
// column per joint up to the largest robot of the sweep.
std::string ExportCsv(const std::vector<ExportedPoint>& points);

// Every point as a JSON array of the points' scalar results, in order.
absl::StatusOr<std::string> ExportJson(const v1::SweepSpec& spec,
                                       const std::vector<ExportedPoint>& points);

// A surface as a text table, CSV or JSON (`format`: table, csv, json).
std::string FormatSurface(const v1::Surface& surface, const std::string& format);

// The fit rows as a text table, CSV or JSON (`format`: table, csv, json).
std::string FormatFitTable(const std::vector<v1::FitRow>& rows, const std::string& format);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_FORMATS_H_
