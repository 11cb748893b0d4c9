// status_matchers.h: gMock matchers for absl::Status and absl::StatusOr, after
// absl/status/status_matchers.h (too new for Debian's Abseil). There is
// deliberately no NotOk(): negative tests assert the exact code.
#ifndef BLENDSEG_TESTS_TESTING_STATUS_MATCHERS_H_
#define BLENDSEG_TESTS_TESTING_STATUS_MATCHERS_H_

#include <ostream>

#include <gmock/gmock.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace blendseg::testing {

inline const absl::Status& GetStatus(const absl::Status& status) { return status; }
template <typename T>
const absl::Status& GetStatus(const absl::StatusOr<T>& status_or) {
  return status_or.status();
}

MATCHER(IsOk, "is OK") {
  const absl::Status& status = GetStatus(arg);
  if (!status.ok()) *result_listener << "status is " << status;
  return status.ok();
}

MATCHER_P(IsOkAndHolds, value_matcher, "is OK and holds a value that matches") {
  if (!arg.ok()) {
    *result_listener << "status is " << arg.status();
    return false;
  }
  return ::testing::ExplainMatchResult(value_matcher, *arg, result_listener);
}

MATCHER_P2(StatusIs, code, message_matcher, "has the given code and message") {
  const absl::Status& status = GetStatus(arg);
  if (status.code() != code) {
    *result_listener << "status is " << status;
    return false;
  }
  return ::testing::ExplainMatchResult(message_matcher, std::string(status.message()),
                                       result_listener);
}

}  // namespace blendseg::testing

#endif  // BLENDSEG_TESTS_TESTING_STATUS_MATCHERS_H_
