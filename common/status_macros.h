// Status propagation for functions that return absl::Status or
// absl::StatusOr<T> (Debian's abseil ships no public macros for this).
//
//   CLPSWEEP_RETURN_IF_ERROR(store->Exec("BEGIN"));
//   CLPSWEEP_ASSIGN_OR_RETURN(Statement s, db.Prepare(sql));
//
// The first returns the status of `expr` when it is not OK. The second
// evaluates `expr` (a StatusOr), returns its status when it is not OK, and
// otherwise moves its value into `lhs`, which may declare a variable. Each
// evaluates `expr` exactly once.
#ifndef CLPSWEEP_COMMON_STATUS_MACROS_H_
#define CLPSWEEP_COMMON_STATUS_MACROS_H_

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define CLPSWEEP_RETURN_IF_ERROR(expr)                                      \
  do {                                                                      \
    if (::absl::Status clpsweep_status_ = (expr); !clpsweep_status_.ok()) { \
      return clpsweep_status_;                                              \
    }                                                                       \
  } while (0)

#define CLPSWEEP_STATUS_CONCAT_INNER_(a, b) a##b
#define CLPSWEEP_STATUS_CONCAT_(a, b) CLPSWEEP_STATUS_CONCAT_INNER_(a, b)
#define CLPSWEEP_ASSIGN_OR_RETURN(lhs, expr) \
  CLPSWEEP_ASSIGN_OR_RETURN_IMPL_(CLPSWEEP_STATUS_CONCAT_(clpsweep_statusor_, __LINE__), lhs, expr)
#define CLPSWEEP_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                    \
  if (!tmp.ok()) return tmp.status();                   \
  lhs = *std::move(tmp)

#endif  // CLPSWEEP_COMMON_STATUS_MACROS_H_
