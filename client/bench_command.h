// bench_command.h: `blendseg bench`, the project's benchmark: each input is
// segmented several times through a running server, and the median times are
// tabulated.
#ifndef BLENDSEG_CLIENT_BENCH_COMMAND_H_
#define BLENDSEG_CLIENT_BENCH_COMMAND_H_

#include <cstdint>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "blendseg/v1/blendseg.pb.h"
#include "client.h"

namespace blendseg::client {

struct BenchOptions {
  std::vector<std::string> inputs;  // mesh files, at least one
  ConnectionOptions connection;
  int repeat = 3;              // runs per input, >= 1
  int quantization_bits = 16;  // as for segment
  v1::SegmentOptions options;  // sent with every run
};

// BenchRow holds the measurements of one input.
struct BenchRow {
  std::string input;
  uint64_t faces = 0;
  uint64_t vertices = 0;
  uint64_t draco_bytes = 0;
  uint64_t patches = 0;  // of the last run
  double encode_ms = 0;  // client Draco encoding (done once per input)
  // Median server time per stage over the runs, in stage order.
  std::vector<std::pair<std::string, double>> stage_median_ms;
  // Client end-to-end time of each run (request sent to result reassembled).
  std::vector<double> client_ms;
  double client_median_ms = 0;
  double faces_per_second = 0;  // faces / client_median_ms
};

// Median of `values` (mean of the two middle values for an even count; 0 for
// none).
double Median(std::vector<double> values);

// RunBench runs every input options.repeat times, in the order given, one
// request at a time. `log` (may be null) gets one line per run.
// Errors: INVALID_ARGUMENT for no inputs or repeat < 1; those of
// ReadAndEncode for an input; the server's status for a failed run (the
// message names the input and run).
absl::StatusOr<std::vector<BenchRow>> RunBench(const BenchOptions& options, std::ostream* log);

// PrintBenchTable writes one column per input and one row per measurement:
// faces, each server stage (median ms), server sum, client end-to-end
// (median ms), faces/second.
void PrintBenchTable(std::ostream& out, const std::vector<BenchRow>& rows, int repeat);

// WriteBenchJson saves the rows as JSON ({"server", "repeat", "inputs":
// [{"input", "faces", "vertices", "draco_bytes", "patches", "encode_ms",
// "stages_ms": {stage: median}, "client_ms": [...], "client_median_ms",
// "faces_per_second"}]}). INTERNAL (with the path) if it cannot be written.
absl::Status WriteBenchJson(const std::string& path, const BenchOptions& options,
                            const std::vector<BenchRow>& rows);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_BENCH_COMMAND_H_
