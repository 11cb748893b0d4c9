// memory_account.h: the bytes a job has allocated, against a limit.
//
// A MemoryAccount counts the bytes allocated while it is the calling
// thread's current account (ScopedMemoryAccount) and refuses a charge that
// would take it past its limit. lib/ never counts anything itself: the
// counting is done by a replaced global operator new/delete
// (server/allocation_tracking.cc, linked into blendseg-server only); lib
// only passes the current account on to the threads that work for the job
// (ParallelFor and the direct tbb::parallel_for uses install the caller's
// account in the worker for each body call). Without that replacement every
// account stays at 0 and nothing is refused.
//
// An allocation may be freed on another thread, after its account is gone:
// the allocator records the account's slot and generation (AccountTag) in
// the allocation, and CreditTag credits the slot only while that
// generation still holds it. The slot table is a fixed process-wide array:
// the one piece of global state an allocator cannot do without.
#ifndef BLENDSEG_COMMON_MEMORY_ACCOUNT_H_
#define BLENDSEG_COMMON_MEMORY_ACCOUNT_H_

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <utility>

namespace blendseg {
namespace memory_account_internal {

// One slot of the process-wide table: the bytes its current generation's
// account holds. A cache line each, so that concurrent jobs do not share.
struct alignas(64) Slot {
  std::atomic<int64_t> used{0};
  std::atomic<uint32_t> generation{0};
  std::atomic<bool> taken{false};
};

}  // namespace memory_account_internal

// AccountTag names an account's slot and the generation that holds it; slot
// 0 is no account.
struct AccountTag {
  uint32_t slot = 0;
  uint32_t generation = 0;
};

class MemoryAccount {
 public:
  // Slots in the process-wide table (more than blendseg-server's 4096
  // workers). An account made when every slot is taken counts nothing.
  static constexpr uint32_t kSlots = 4100;

  // `limit_bytes` 0 = no limit (bytes are still counted).
  explicit MemoryAccount(uint64_t limit_bytes = 0);
  ~MemoryAccount();
  MemoryAccount(const MemoryAccount&) = delete;
  MemoryAccount& operator=(const MemoryAccount&) = delete;

  // TryCharge adds `bytes` unless that takes the account past its limit;
  // then it sets exceeded() and returns false (nothing added).
  // Thread-safe.
  bool TryCharge(uint64_t bytes) {
    if (tag_.slot == 0) return true;
    std::atomic<int64_t>& used = SlotOf(tag_.slot).used;
    const int64_t now = used.fetch_add(static_cast<int64_t>(bytes), std::memory_order_relaxed) +
                        static_cast<int64_t>(bytes);
    const uint64_t limit = limit_.load(std::memory_order_relaxed);
    if (limit > 0 && now > static_cast<int64_t>(limit)) {
      used.fetch_sub(static_cast<int64_t>(bytes), std::memory_order_relaxed);
      exceeded_.store(true, std::memory_order_relaxed);
      return false;
    }
    // Racy but monotone enough for a figure in the log.
    if (now > peak_.load(std::memory_order_relaxed)) peak_.store(now, std::memory_order_relaxed);
    return true;
  }

  // CreditTag gives back `bytes` charged under `tag`, on any thread, also
  // after the account is gone (then nothing happens).
  static void CreditTag(AccountTag tag, uint64_t bytes) {
    if (tag.slot == 0 || tag.slot >= kSlots) return;
    memory_account_internal::Slot& slot = SlotOf(tag.slot);
    if (slot.generation.load(std::memory_order_relaxed) != tag.generation) return;
    slot.used.fetch_sub(static_cast<int64_t>(bytes), std::memory_order_relaxed);
  }

  AccountTag tag() const { return tag_; }
  // The limit may change while the job runs (a reservation that grows).
  void set_limit(uint64_t limit_bytes) { limit_.store(limit_bytes, std::memory_order_relaxed); }
  uint64_t limit() const { return limit_.load(std::memory_order_relaxed); }
  // Bytes allocated under the account and not yet freed.
  uint64_t used() const;
  // The most used() has been.
  uint64_t peak() const {
    const int64_t peak = peak_.load(std::memory_order_relaxed);
    return peak > 0 ? static_cast<uint64_t>(peak) : 0;
  }
  // True once a charge was refused.
  bool exceeded() const { return exceeded_.load(std::memory_order_relaxed); }

  // AccountedBytes is the sum of used() over every live account.
  static uint64_t AccountedBytes();

 private:
  static memory_account_internal::Slot& SlotOf(uint32_t slot) { return slots_[slot]; }
  static memory_account_internal::Slot slots_[kSlots];

  AccountTag tag_;
  std::atomic<uint64_t> limit_;
  std::atomic<int64_t> peak_{0};
  std::atomic<bool> exceeded_{false};
};

// CurrentMemoryAccount is the calling thread's account, or null.
inline MemoryAccount*& CurrentMemoryAccountRef() {
  static thread_local MemoryAccount* current = nullptr;
  return current;
}
inline MemoryAccount* CurrentMemoryAccount() { return CurrentMemoryAccountRef(); }

// ScopedMemoryAccount makes `account` (may be null: none) the calling
// thread's current account until it is destroyed, then restores the
// previous one.
class ScopedMemoryAccount {
 public:
  explicit ScopedMemoryAccount(MemoryAccount* account)
      : previous_(std::exchange(CurrentMemoryAccountRef(), account)) {}
  ~ScopedMemoryAccount() { CurrentMemoryAccountRef() = previous_; }
  ScopedMemoryAccount(const ScopedMemoryAccount&) = delete;
  ScopedMemoryAccount& operator=(const ScopedMemoryAccount&) = delete;

 private:
  MemoryAccount* previous_;
};

// WithCallersAccount wraps a parallel loop body so that each call runs
// under the account of the thread that made the wrapper (the job's), on
// whichever TBB thread runs it.
template <typename Body>
auto WithCallersAccount(const Body& body) {
  return [&body, account = CurrentMemoryAccount()](auto&&... args) {
    ScopedMemoryAccount scope(account);
    body(std::forward<decltype(args)>(args)...);
  };
}

}  // namespace blendseg

#endif  // BLENDSEG_COMMON_MEMORY_ACCOUNT_H_
