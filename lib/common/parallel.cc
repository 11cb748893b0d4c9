#include "common/parallel.h"

#include <algorithm>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "common/memory_account.h"

namespace blendseg {

absl::Status ParallelFor(int64_t n, const RunContext& context, Stage stage,
                         const std::function<void(int64_t begin, int64_t end)>& body,
                         int rounds) {
  rounds = std::max(1, rounds);
  const int64_t slice = std::max<int64_t>(1, (n + rounds - 1) / rounds);
  // TBB's threads allocate for the job: charge them to the job's account.
  MemoryAccount* const account = CurrentMemoryAccount();
  for (int64_t start = 0; start < n; start += slice) {
    if (absl::Status status = context.Check(stage); !status.ok()) return status;
    if (start > 0) context.Report(stage, static_cast<double>(start) / static_cast<double>(n));
    const int64_t stop = std::min(n, start + slice);
    tbb::parallel_for(tbb::blocked_range<int64_t>(start, stop, 256),
                      [&body, account](const tbb::blocked_range<int64_t>& r) {
                        ScopedMemoryAccount scope(account);
                        body(r.begin(), r.end());
                      });
  }
  return context.Check(stage);
}

}  // namespace blendseg
