// parallel.h: a data-parallel loop for the pipeline's per-face stages.
#ifndef BLENDSEG_COMMON_PARALLEL_H_
#define BLENDSEG_COMMON_PARALLEL_H_

#include <cstdint>
#include <functional>

#include "absl/status/status.h"
#include "common/stage.h"

namespace blendseg {

// ParallelFor calls body(begin, end) on disjoint ranges covering [0, n),
// spread over TBB's worker threads. The range is processed in `rounds`
// consecutive slices; between slices the CALLING thread checks cancellation
// and reports progress for `stage` (so the progress callback keeps running
// on the job's own thread, as RunContext promises). `body` must be safe to
// call concurrently on disjoint ranges. Returns CANCELLED /
// DEADLINE_EXCEEDED from context.cancel, else OK.
absl::Status ParallelFor(int64_t n, const RunContext& context, Stage stage,
                         const std::function<void(int64_t begin, int64_t end)>& body,
                         int rounds = 20);

}  // namespace blendseg

#endif  // BLENDSEG_COMMON_PARALLEL_H_
