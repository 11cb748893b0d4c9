// fuzz_check.h: invariant checks inside fuzz targets. A violated invariant
// aborts, so libFuzzer records the input as a crash and the replay test fails.
#ifndef BLENDSEG_TESTS_FUZZ_FUZZ_CHECK_H_
#define BLENDSEG_TESTS_FUZZ_FUZZ_CHECK_H_

#include <cstdio>
#include <cstdlib>
#include <string>

#include "absl/status/status.h"

#define BLENDSEG_FUZZ_CHECK(condition, what)                                          \
  do {                                                                                \
    if (!(condition)) {                                                               \
      std::fprintf(stderr, "%s:%d: fuzz invariant failed: %s (%s)\n", __FILE__, __LINE__, \
                   #condition, std::string(what).c_str());                            \
      std::abort();                                                                   \
    }                                                                                 \
  } while (0)

namespace blendseg::fuzz {

// StatusText is "<what>: <status>" for the message of a failed check.
inline std::string StatusText(const char* what, const absl::Status& status) {
  return std::string(what) + ": " + status.ToString();
}

}  // namespace blendseg::fuzz

#endif  // BLENDSEG_TESTS_FUZZ_FUZZ_CHECK_H_
