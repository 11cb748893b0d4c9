// MemoryAccount (lib/common/memory_account.h) charged by the replaced
// operator new/delete of server/allocation_tracking.cc, which this binary
// links as blendseg-server does: charges and credits, the limit (bad_alloc,
// the exceeded flag, CancelToken's RESOURCE_EXHAUSTED), frees on another
// thread after the account is gone, aligned and nothrow forms, and
// ParallelFor's TBB threads charging the caller's account.
#include <atomic>
#include <cstdint>
#include <memory>
#include <new>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/cancel.h"
#include "common/memory_account.h"
#include "common/parallel.h"
#include "common/stage.h"
#include "testing/status_matchers.h"

namespace blendseg {
namespace {

using ::blendseg::testing::IsOk;
using ::blendseg::testing::StatusIs;
using ::testing::HasSubstr;

constexpr uint64_t kMiB = uint64_t{1} << 20;

TEST(MemoryAccountTest, ChargesWhatTheThreadAllocatesUnderItAndCreditsTheFrees) {
  MemoryAccount account;
  ASSERT_NE(account.tag().slot, 0u);
  std::unique_ptr<char[]> outside(new char[kMiB]);  // before the scope: not charged
  {
    ScopedMemoryAccount scope(&account);
    std::vector<char> block(3 * kMiB);
    EXPECT_GE(account.used(), 3 * kMiB);
    EXPECT_LT(account.used(), 3 * kMiB + 4096);
    outside.reset();  // charged to nobody: credits nobody
    EXPECT_GE(account.used(), 3 * kMiB);
  }
  EXPECT_LT(account.used(), 4096u);
  EXPECT_GE(account.peak(), 3 * kMiB);
  EXPECT_FALSE(account.exceeded());
  EXPECT_EQ(CurrentMemoryAccount(), nullptr);
}

TEST(MemoryAccountTest, AnAllocationPastTheLimitThrowsAndStopsTheTokenAtItsNextCheck) {
  MemoryAccount account(8 * kMiB);
  CancelToken token;
  token.SetMemoryAccount(&account);
  ScopedMemoryAccount scope(&account);
  std::vector<char> kept(6 * kMiB);
  EXPECT_THAT(token.Check("curvature"), IsOk());
  EXPECT_THROW({ std::vector<char> more(4 * kMiB); }, std::bad_alloc);
  EXPECT_TRUE(account.exceeded());
  EXPECT_LE(account.used(), 8 * kMiB);
  EXPECT_TRUE(token.IsCancelled());
  EXPECT_THAT(token.Check("curvature"),
              StatusIs(absl::StatusCode::kResourceExhausted, HasSubstr("during curvature")));
  // nothrow new returns null instead; what fits still fits.
  EXPECT_EQ(new (std::nothrow) char[4 * kMiB], nullptr);
  std::vector<char> small(kMiB);
  EXPECT_GE(account.used(), 7 * kMiB);
}

TEST(MemoryAccountTest, AlignedAllocationsAreChargedAndFreed) {
  struct alignas(256) Aligned {
    char bytes[1000];
  };
  MemoryAccount account;
  {
    ScopedMemoryAccount scope(&account);
    std::vector<std::unique_ptr<Aligned>> blocks;
    for (int i = 0; i < 64; ++i) {
      blocks.push_back(std::make_unique<Aligned>());
      EXPECT_EQ(reinterpret_cast<uintptr_t>(blocks.back().get()) % 256, 0u);
    }
    EXPECT_GE(account.used(), 64u * sizeof(Aligned));
  }
  EXPECT_LT(account.used(), 4096u);
}

TEST(MemoryAccountTest, AFreeOnAnotherThreadAfterTheAccountIsGoneCreditsNobody) {
  std::unique_ptr<std::vector<char>> survivor;
  AccountTag old_tag;
  {
    MemoryAccount account;
    old_tag = account.tag();
    ScopedMemoryAccount scope(&account);
    survivor = std::make_unique<std::vector<char>>(2 * kMiB);
  }
  // The slot is free again; the next account may well get it.
  MemoryAccount next;
  std::thread([&] { survivor.reset(); }).join();
  EXPECT_EQ(next.used(), 0u);
  if (next.tag().slot == old_tag.slot) EXPECT_NE(next.tag().generation, old_tag.generation);
}

TEST(MemoryAccountTest, ParallelForChargesTheCallersAccountOnEveryThread) {
  MemoryAccount account;
  std::atomic<int> threads_seen{0};
  std::vector<std::unique_ptr<char[]>> blocks(64);
  {
    ScopedMemoryAccount scope(&account);
    RunContext context;
    ASSERT_THAT(ParallelFor(static_cast<int64_t>(blocks.size()), context, Stage::kCurvature,
                            [&](int64_t begin, int64_t end) {
                              if (CurrentMemoryAccount() == &account) threads_seen.fetch_add(1);
                              for (int64_t i = begin; i < end; ++i) {
                                blocks[i].reset(new char[kMiB]);
                              }
                            }),
                IsOk());
  }
  EXPECT_GT(threads_seen.load(), 0);
  EXPECT_GE(account.used(), 64 * kMiB);
  blocks.clear();
  EXPECT_LT(account.used(), 4096u);
}

TEST(MemoryAccountTest, AccountedBytesSumsTheLiveAccounts) {
  const uint64_t before = MemoryAccount::AccountedBytes();
  MemoryAccount a;
  MemoryAccount b;
  std::vector<char> in_a, in_b;
  {
    ScopedMemoryAccount scope(&a);
    in_a.resize(2 * kMiB);
  }
  {
    ScopedMemoryAccount scope(&b);
    in_b.resize(3 * kMiB);
  }
  EXPECT_GE(MemoryAccount::AccountedBytes(), before + 5 * kMiB);
}

}  // namespace
}  // namespace blendseg
