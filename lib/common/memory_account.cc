#include "common/memory_account.h"

namespace blendseg {

memory_account_internal::Slot MemoryAccount::slots_[MemoryAccount::kSlots];

MemoryAccount::MemoryAccount(uint64_t limit_bytes) : limit_(limit_bytes) {
  // Slot 0 means "no account". A job starts rarely; a scan is cheap enough.
  for (uint32_t i = 1; i < kSlots; ++i) {
    bool expected = false;
    if (slots_[i].taken.compare_exchange_strong(expected, true, std::memory_order_acq_rel)) {
      // A new generation: frees of the previous holder's allocations no
      // longer reach this slot's count.
      const uint32_t generation = slots_[i].generation.fetch_add(1, std::memory_order_acq_rel) + 1;
      slots_[i].used.store(0, std::memory_order_relaxed);
      tag_ = AccountTag{i, generation};
      return;
    }
  }
}

MemoryAccount::~MemoryAccount() {
  if (tag_.slot == 0) return;
  memory_account_internal::Slot& slot = slots_[tag_.slot];
  // Bump the generation before handing the slot back, so that a late free
  // of this account's allocations credits nobody.
  slot.generation.fetch_add(1, std::memory_order_acq_rel);
  slot.used.store(0, std::memory_order_relaxed);
  slot.taken.store(false, std::memory_order_release);
}

uint64_t MemoryAccount::used() const {
  if (tag_.slot == 0) return 0;
  const int64_t used = slots_[tag_.slot].used.load(std::memory_order_relaxed);
  return used > 0 ? static_cast<uint64_t>(used) : 0;
}

uint64_t MemoryAccount::AccountedBytes() {
  uint64_t total = 0;
  for (uint32_t i = 1; i < kSlots; ++i) {
    if (!slots_[i].taken.load(std::memory_order_acquire)) continue;
    const int64_t used = slots_[i].used.load(std::memory_order_relaxed);
    if (used > 0) total += static_cast<uint64_t>(used);
  }
  return total;
}

}  // namespace blendseg
