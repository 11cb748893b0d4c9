// status_macros.h: early-return helpers for absl::Status / absl::StatusOr,
// modelled on Draco's DRACO_RETURN_IF_ERROR / DRACO_ASSIGN_OR_RETURN.
#ifndef BLENDSEG_COMMON_STATUS_MACROS_H_
#define BLENDSEG_COMMON_STATUS_MACROS_H_

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define BLENDSEG_CONCAT_INNER_(a, b) a##b
#define BLENDSEG_CONCAT_(a, b) BLENDSEG_CONCAT_INNER_(a, b)

// BLENDSEG_RETURN_IF_ERROR(expr) returns the status of `expr` from the
// enclosing function when it is not OK.
#define BLENDSEG_RETURN_IF_ERROR(expr)                  \
  do {                                                  \
    const absl::Status blendseg_status_ = (expr);       \
    if (!blendseg_status_.ok()) return blendseg_status_; \
  } while (false)

// BLENDSEG_ASSIGN_OR_RETURN(lhs, expr) evaluates the StatusOr `expr`; on
// error it returns the status, otherwise it moves the value into `lhs`
// (which may be a declaration: `BLENDSEG_ASSIGN_OR_RETURN(Mesh m, Read())`).
// It expands into several statements, so it cannot be the body of an
// unbraced if.
#define BLENDSEG_ASSIGN_OR_RETURN(lhs, expr) \
  BLENDSEG_ASSIGN_OR_RETURN_IMPL_(BLENDSEG_CONCAT_(blendseg_statusor_, __LINE__), lhs, expr)

#define BLENDSEG_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                    \
  if (!tmp.ok()) return tmp.status();                   \
  lhs = std::move(tmp).value()

#endif  // BLENDSEG_COMMON_STATUS_MACROS_H_
