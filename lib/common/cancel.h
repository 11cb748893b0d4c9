// cancel.h: a cancellation token that long-running loops poll.
//
// The server sets it when the client cancels or its deadline passes, and
// gives it the job's memory account, whose refused charge stops the job at
// the next check too; every stage calls Check() inside its long loops and
// returns the status it gives.
#ifndef BLENDSEG_COMMON_CANCEL_H_
#define BLENDSEG_COMMON_CANCEL_H_

#include <atomic>
#include <chrono>
#include <string_view>

#include "absl/status/status.h"
#include "common/memory_account.h"

namespace blendseg {

class CancelToken {
 public:
  using Clock = std::chrono::steady_clock;

  CancelToken() = default;
  CancelToken(const CancelToken&) = delete;
  CancelToken& operator=(const CancelToken&) = delete;

  // Cancel marks the token cancelled; thread-safe, idempotent.
  void Cancel() { cancelled_.store(true, std::memory_order_relaxed); }

  // SetDeadline makes the token report DEADLINE_EXCEEDED once `deadline`
  // has passed. Call before the job starts (not thread-safe against Check).
  void SetDeadline(Clock::time_point deadline) { deadline_ = deadline; }

  // SetMemoryAccount makes the token report RESOURCE_EXHAUSTED once
  // `account` (which must outlive the checks; null = none) refused a
  // charge. Call before the job starts (not thread-safe against Check).
  void SetMemoryAccount(const MemoryAccount* account) { memory_ = account; }

  // IsCancelled is true once Cancel() was called, the deadline passed or the
  // memory account was exceeded.
  bool IsCancelled() const {
    return cancelled_.load(std::memory_order_relaxed) || Clock::now() >= deadline_ ||
           (memory_ != nullptr && memory_->exceeded());
  }

  // Check returns OK, or CANCELLED / DEADLINE_EXCEEDED / RESOURCE_EXHAUSTED
  // (the memory account's limit) naming `where` the job stopped.
  absl::Status Check(std::string_view where) const;

 private:
  std::atomic<bool> cancelled_{false};
  Clock::time_point deadline_ = Clock::time_point::max();
  const MemoryAccount* memory_ = nullptr;
};

// CheckCancelled is Check() on a token that may be null (no cancellation).
inline absl::Status CheckCancelled(const CancelToken* token, std::string_view where) {
  return token == nullptr ? absl::OkStatus() : token->Check(where);
}

}  // namespace blendseg

#endif  // BLENDSEG_COMMON_CANCEL_H_
