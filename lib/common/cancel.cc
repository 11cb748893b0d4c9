#include "common/cancel.h"

#include <string>

#include "absl/strings/str_cat.h"

namespace blendseg {

absl::Status CancelToken::Check(std::string_view where) const {
  if (cancelled_.load(std::memory_order_relaxed)) {
    return absl::CancelledError(absl::StrCat("cancelled during ", std::string(where)));
  }
  if (Clock::now() >= deadline_) {
    return absl::DeadlineExceededError(absl::StrCat("deadline exceeded during ", std::string(where)));
  }
  if (memory_ != nullptr && memory_->exceeded()) {
    return absl::ResourceExhaustedError(absl::StrCat("memory limit of ", memory_->limit(),
                                                     " bytes reached during ", std::string(where)));
  }
  return absl::OkStatus();
}

}  // namespace blendseg
