// bench_command.h: `blendseg bench`, the project's benchmark: each input is
// segmented (and, with an edit operation, edited) several times through a
// running server, and the median times are tabulated.
#ifndef BLENDSEG_CLIENT_BENCH_COMMAND_H_
#define BLENDSEG_CLIENT_BENCH_COMMAND_H_

#include <cstdint>
#include <optional>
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
  int quantization_bits = 20;  // as for segment
  v1::SegmentOptions options;  // sent with every run
  // When set, every input is also edited `repeat` times after its segment
  // runs: this request's operation and edit_options on every blend (its
  // mesh, options and patch_ids are replaced). The mesh goes losslessly, as
  // `blendseg edit` sends it, since editing keeps the faces outside the edit
  // zone as sent.
  std::optional<v1::EditRequest> edit;
};

// BenchEditRow holds the edit measurements of one input.
struct BenchEditRow {
  std::string operation;        // e.g. "scale_radius 2 of every blend"
  uint64_t blends = 0;          // blends edited, of the last run
  uint64_t zone_faces_in = 0;   // of the last run
  uint64_t zone_faces_out = 0;
  uint64_t edited_faces = 0;    // faces of the edited mesh, of the last run
  double encode_ms = 0;         // client lossless Draco encoding (once per input)
  // Median server time of every stage of the job, in run order: phase
  // "decode", "input_segmentation" (the stages that find the blends),
  // "edit", "edited_segmentation" (the edited mesh's stages) or "encode",
  // with the stage key.
  struct StageTime {
    std::string phase;
    std::string stage;
    double median_ms = 0;
  };
  std::vector<StageTime> stages;
  // Median server time of each phase (the sum of its stages), in run order.
  std::vector<std::pair<std::string, double>> phase_median_ms;
  // Median of the edit stage alone: the time the edit adds on top of the
  // segmentation that finds the blends.
  double edit_stage_median_ms = 0;
  // Median time of each step inside the edit stage (EditStatistics):
  // trajectories, zone, move, remesh, check.
  std::vector<std::pair<std::string, double>> edit_step_median_ms;
  // Client end-to-end time of each edit call, and their median.
  std::vector<double> client_ms;
  double client_median_ms = 0;
  double faces_per_second = 0;             // input faces / client_median_ms
  double edit_stage_faces_per_second = 0;  // input faces / edit_stage_median_ms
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
  std::optional<BenchEditRow> edit;  // when BenchOptions::edit is set
};

// Median of `values` (mean of the two middle values for an even count; 0 for
// none).
double Median(std::vector<double> values);

// RunBench runs every input options.repeat times, in the order given, one
// request at a time, then (with options.edit) edits it options.repeat
// times. `log` (may be null) gets one line per run.
// Errors: INVALID_ARGUMENT for no inputs, repeat < 1 or an edit request
// without an operation; those of ReadAndEncode for an input; the server's
// status for a failed run (the message names the input and run).
absl::StatusOr<std::vector<BenchRow>> RunBench(const BenchOptions& options, std::ostream* log);

// PrintBenchTable writes one column per input and one row per measurement:
// faces, each server stage (median ms), server sum, client end-to-end
// (median ms), faces/second; then, for rows with edit measurements, a
// second table: the operation, edited blends, zone faces, each server phase
// of the edit job (the edit stage among them), server sum, client
// end-to-end of the edit call and faces/second of it and of the edit stage.
void PrintBenchTable(std::ostream& out, const std::vector<BenchRow>& rows, int repeat);

// WriteBenchJson saves the rows as JSON ({"server", "repeat", "inputs":
// [{"input", "faces", "vertices", "draco_bytes", "patches", "encode_ms",
// "stages_ms": {stage: median}, "client_ms": [...], "client_median_ms",
// "faces_per_second", and with an edit "edit": {"blends", "zone_faces_in",
// "zone_faces_out", "edited_faces", "encode_ms", "stages_ms": [{"phase",
// "stage", "ms"}], "phases_ms": {phase: median}, "edit_stage_ms",
// "client_ms": [...], "client_median_ms", "faces_per_second",
// "edit_stage_faces_per_second"}}], and with an edit "edit": {"type", its
// parameter} at the top). INTERNAL (with the path) if it cannot be written.
absl::Status WriteBenchJson(const std::string& path, const BenchOptions& options,
                            const std::vector<BenchRow>& rows);

}  // namespace blendseg::client

#endif  // BLENDSEG_CLIENT_BENCH_COMMAND_H_
