// load_command.h: `blendseg load`, the load and fault test: many concurrent
// callers send the same Segment request to a running server, and the run
// checks that the server refuses what it cannot queue (RESOURCE_EXHAUSTED),
// that every result it does return equals a lone reference run, and that it
// still serves after calls were cancelled or timed out.
#ifndef BLENDSEG_CLIENT_LOAD_COMMAND_H_
#define BLENDSEG_CLIENT_LOAD_COMMAND_H_

#include <chrono>
#include <cstdint>
#include <map>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "blendseg/v1/blendseg.pb.h"
#include "client.h"

namespace blendseg::client {

struct LoadOptions {
  std::string input;  // mesh file, sent by every call
  // connection.timeout is the deadline of the reference run and of the
  // checks after the load; of the load calls too, unless `deadline` is set.
  ConnectionOptions connection;
  int clients = 1;              // concurrent callers, >= 1
  int requests_per_client = 1;  // calls each caller makes one after another, >= 1
  // Fault modes. deadline: per-call deadline of the load calls (expect
  // DEADLINE_EXCEEDED). cancel_after: each load call is cancelled this long
  // after it started (expect CANCELLED).
  std::optional<std::chrono::milliseconds> deadline;
  std::optional<std::chrono::milliseconds> cancel_after;
  int quantization_bits = 20;  // as for segment
  v1::SegmentOptions options;  // sent with every call
  // How long the Segment after the load may keep meeting RESOURCE_EXHAUSTED
  // (the server may still be winding down cancelled jobs) before the server
  // counts as not recovered.
  std::chrono::milliseconds recovery_limit{30'000};
};

// LatencyStats are nearest-rank percentiles of a set of call times, in ms;
// all 0 for no calls.
struct LatencyStats {
  size_t count = 0;
  double p50_ms = 0;
  double p90_ms = 0;
  double p99_ms = 0;
  double max_ms = 0;
};

// LatencyStatsOf computes the stats of `ms` (any order).
LatencyStats LatencyStatsOf(std::vector<double> ms);

struct LoadReport {
  std::string input;
  uint64_t faces = 0;
  uint64_t reference_patches = 0;
  double reference_ms = 0;  // the lone reference run

  int64_t total_calls = 0;                       // clients * requests_per_client
  std::map<absl::StatusCode, int64_t> by_code;   // every final status, OK included
  std::map<absl::StatusCode, std::string> first_message;  // one message per non-OK code
  int64_t accepted = 0;   // OK
  int64_t exhausted = 0;  // RESOURCE_EXHAUSTED
  // Codes the mode does not explain: anything but OK and RESOURCE_EXHAUSTED,
  // CANCELLED with cancel_after, DEADLINE_EXCEEDED with deadline.
  int64_t unexpected = 0;
  // Accepted results whose face_patch or patch classes differ from the
  // reference run's.
  int64_t mismatches = 0;
  std::string first_mismatch;  // what differed, for the first one

  LatencyStats accepted_latency;  // client time of the accepted calls
  LatencyStats refused_latency;   // client time of the RESOURCE_EXHAUSTED calls
  double wall_ms = 0;             // first call sent to last call finished
  double accepted_per_second = 0;
  double calls_per_second = 0;

  // After the load: health, then one Segment with connection.timeout that
  // must equal the reference (retried on RESOURCE_EXHAUSTED within
  // recovery_limit).
  absl::Status health_after;
  absl::Status segment_after;
  int segment_after_attempts = 0;

  // Passed: no mismatch, no unexpected code, and the server recovered.
  bool Passed() const {
    return mismatches == 0 && unexpected == 0 && health_after.ok() && segment_after.ok();
  }
};

// DescribeDifference compares the face_patch arrays and the (id, class)
// sequence of the patch lists of two results; "" when equal, else what
// differs first.
std::string DescribeDifference(const SegmentReply& reference, const SegmentReply& reply);

// RunLoad reads and encodes options.input, makes one reference call, then
// starts options.clients threads at once, each making requests_per_client
// calls, and finally checks health and one more Segment. `log` (may be null)
// gets a line per phase.
// Errors (the run did not take place): INVALID_ARGUMENT for bad options;
// those of ReadAndEncode; the reference call's status (prefixed
// "reference run"); RESOURCE_EXHAUSTED when the client threads cannot be
// started. Refused, failed or differing load calls are not errors: they are
// counted in the report (see LoadReport::Passed).
absl::StatusOr<LoadReport> RunLoad(const LoadOptions& options, std::ostream* log);

// PrintLoadReport writes the counts per status, the latency percentiles,
// throughput, the comparison with the reference and the recovery checks,
// ending with a PASS or FAIL line.
void PrintLoadReport(std::ostream& out, const LoadOptions& options, const LoadReport& report);

// WriteLoadJson saves the report as JSON ({"server", "input", "faces",
// "clients", "requests_per_client", "deadline_ms", "cancel_after_ms",
// "reference_ms", "total_calls", "status_counts": {CODE: n}, "accepted",
// "resource_exhausted", "unexpected", "mismatches", "accepted_latency_ms":
// {"count", "p50", "p90", "p99", "max"}, "refused_latency_ms": {...},
// "wall_ms", "accepted_per_second", "calls_per_second", "health_after",
// "segment_after", "segment_after_attempts", "passed"}; absent fault modes
// are null, the after-checks are "OK" or "CODE: message"). INTERNAL (with
// the path) if it cannot be written.
absl::Status WriteLoadJson(const std::string& path, const LoadOptions& options,
                           const LoadReport& report);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_LOAD_COMMAND_H_
