// allocation_tracking.cc: the global operator new and delete, replaced so
// that every C++ allocation is charged to the allocating thread's
// MemoryAccount (lib/common/memory_account.h) and refused with
// std::bad_alloc when it would take the account past its limit. Linked
// into blendseg-server and the server tests only (an object library: no
// symbol of it is referenced by name, the linker must not drop it).
//
// Each block carries a 16-byte header in front of what the caller gets:
// the requested size and the account's tag (slot + generation), so that a
// free on any thread, also after the job ended, credits the right account
// or none. Aligned blocks put the header right before the aligned pointer
// and find their malloc'ed base again from the alignment, which every
// aligned delete is given. The cost per allocation is a thread-local read
// and, under an account, one relaxed atomic add (measured: see
// server/memory_guard.h).
//
// Memory that C code (gRPC core, Draco's C-style buffers, TBB's own
// allocator) gets from malloc is not counted: the accounts see what the
// pipeline's C++ containers hold, which is nearly all of a job's memory.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <new>

#include "common/memory_account.h"

namespace {

using blendseg::AccountTag;
using blendseg::CurrentMemoryAccount;
using blendseg::MemoryAccount;

struct Header {
  uint64_t size;
  AccountTag tag;
};
static_assert(sizeof(Header) == 16, "the header keeps malloc's 16-byte alignment");

constexpr size_t kHeader = sizeof(Header);

// Charge charges `size` to the current account and returns its tag, or
// fails (false) when the account refuses it.
inline bool Charge(size_t size, AccountTag* tag) {
  MemoryAccount* account = CurrentMemoryAccount();
  if (account == nullptr) return true;
  if (!account->TryCharge(size)) return false;
  *tag = account->tag();
  return true;
}

// Allocate returns `size` bytes aligned to `alignment` (a power of two, at
// least 16), or null when the account refuses them or malloc fails.
void* Allocate(size_t size, size_t alignment) {
  if (size == 0) size = 1;
  AccountTag tag;
  if (!Charge(size, &tag)) return nullptr;
  const size_t offset = alignment > kHeader ? alignment : kHeader;
  void* base = nullptr;
  if (size > SIZE_MAX - offset) {
    base = nullptr;
  } else if (alignment > kHeader) {
    if (posix_memalign(&base, alignment, offset + size) != 0) base = nullptr;
  } else {
    base = std::malloc(offset + size);
  }
  if (base == nullptr) {
    MemoryAccount::CreditTag(tag, size);
    return nullptr;
  }
  char* user = static_cast<char*>(base) + offset;
  Header* header = reinterpret_cast<Header*>(user - kHeader);
  header->size = size;
  header->tag = tag;
  return user;
}

void Deallocate(void* ptr, size_t alignment) {
  if (ptr == nullptr) return;
  char* user = static_cast<char*>(ptr);
  const Header* header = reinterpret_cast<const Header*>(user - kHeader);
  MemoryAccount::CreditTag(header->tag, header->size);
  const size_t offset = alignment > kHeader ? alignment : kHeader;
  std::free(user - offset);
}

// The throwing forms: call the new-handler, as the standard ones do, until
// it gives up (by default there is none: throw at once).
void* AllocateOrThrow(size_t size, size_t alignment) {
  for (;;) {
    if (void* p = Allocate(size, alignment)) return p;
    std::new_handler handler = std::get_new_handler();
    if (handler == nullptr) throw std::bad_alloc();
    handler();
  }
}

size_t Alignment(std::align_val_t alignment) { return static_cast<size_t>(alignment); }

}  // namespace

void* operator new(size_t size) { return AllocateOrThrow(size, kHeader); }
void* operator new[](size_t size) { return AllocateOrThrow(size, kHeader); }
void* operator new(size_t size, const std::nothrow_t&) noexcept { return Allocate(size, kHeader); }
void* operator new[](size_t size, const std::nothrow_t&) noexcept {
  return Allocate(size, kHeader);
}
void* operator new(size_t size, std::align_val_t alignment) {
  return AllocateOrThrow(size, Alignment(alignment));
}
void* operator new[](size_t size, std::align_val_t alignment) {
  return AllocateOrThrow(size, Alignment(alignment));
}
void* operator new(size_t size, std::align_val_t alignment, const std::nothrow_t&) noexcept {
  return Allocate(size, Alignment(alignment));
}
void* operator new[](size_t size, std::align_val_t alignment, const std::nothrow_t&) noexcept {
  return Allocate(size, Alignment(alignment));
}

void operator delete(void* ptr) noexcept { Deallocate(ptr, kHeader); }
void operator delete[](void* ptr) noexcept { Deallocate(ptr, kHeader); }
void operator delete(void* ptr, size_t) noexcept { Deallocate(ptr, kHeader); }
void operator delete[](void* ptr, size_t) noexcept { Deallocate(ptr, kHeader); }
void operator delete(void* ptr, const std::nothrow_t&) noexcept { Deallocate(ptr, kHeader); }
void operator delete[](void* ptr, const std::nothrow_t&) noexcept { Deallocate(ptr, kHeader); }
void operator delete(void* ptr, std::align_val_t alignment) noexcept {
  Deallocate(ptr, Alignment(alignment));
}
void operator delete[](void* ptr, std::align_val_t alignment) noexcept {
  Deallocate(ptr, Alignment(alignment));
}
void operator delete(void* ptr, size_t, std::align_val_t alignment) noexcept {
  Deallocate(ptr, Alignment(alignment));
}
void operator delete[](void* ptr, size_t, std::align_val_t alignment) noexcept {
  Deallocate(ptr, Alignment(alignment));
}
void operator delete(void* ptr, std::align_val_t alignment, const std::nothrow_t&) noexcept {
  Deallocate(ptr, Alignment(alignment));
}
void operator delete[](void* ptr, std::align_val_t alignment, const std::nothrow_t&) noexcept {
  Deallocate(ptr, Alignment(alignment));
}
