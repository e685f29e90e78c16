// The fit tables of a sweep (the paper's Tables I-V) as Markdown and CSV.
#ifndef CLPSWEEP_CLIENT_FIT_TABLES_H_
#define CLPSWEEP_CLIENT_FIT_TABLES_H_

#include <string>
#include <vector>

#include "clpsweep/v1/clpsweep.pb.h"

namespace clpsweep::client {

// The rows of `kind`, one table row each, sorted by robot, robot index,
// resolver index, w0, r, joint and rho (the fit over all rho first); rows of
// other kinds are skipped. `kind` is "fractional" (Tables I-IV: robot, joint,
// rho, a, b, k, alpha, rms_db) or "dc_law" (Table V: robot, joint, rho, which
// is "all" for the fit over every rho, a, b, c, d, points); any other kind
// gives "".
//
// Markdown: a header row, a separator row and one row per fit, numbers to 4
// significant digits, "n/a" for a parameter the row lacks (a failed fit).
// Columns r (fractional only), resolver (index) and w0 are added when they
// differ between the rows, and an "error" column when some row has an error.
std::string FitTableMarkdown(const std::vector<v1::FitRow>& rows, const std::string& kind);

// CSV (RFC 4180): a header and one line per fit with every column, numbers
// in their shortest round-trip form, missing ones empty, rho "all" as above:
//   fractional: robot,joint,r,rho,a,b,k,alpha,rms_db,robot_index,resolver_index,w0,index,error
//   dc_law:     robot,joint,rho,a,b,c,d,rms_ln,points,robot_index,resolver_index,w0,error
std::string FitTableCsv(const std::vector<v1::FitRow>& rows, const std::string& kind);

}  // namespace clpsweep::client

#endif  // CLPSWEEP_CLIENT_FIT_TABLES_H_
